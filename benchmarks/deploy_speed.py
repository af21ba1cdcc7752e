"""NumPy MCA step time (policy forward pass + platform model), per network size.

    python benchmarks/deploy_speed.py

Networks of the default (2 x 64) and paper (2 x 1024) presets with random weights (the time does not
depend on the values), stepped through a generated validation drive one 12 ms step at a time: open
loop, and closed loop with the last command reported back as the measured joints (as from a platform
that tracks perfectly: the resync and the command-stream limiter are then part of every step).
"""

from __future__ import annotations

import datetime
import os
import platform as pyplatform
import time

import numpy as np

from jaxmca import cueing, ppo
from jaxmca.deploy import NumpyMCA, Policy
from jaxmca.platform import PlatformConfig
from jaxmca.reference.datasets import simulate_split
from jaxmca.robot import kr500


def random_mca(hidden, rng) -> NumpyMCA:
    sizes = [cueing.OBSERVATION_SIZE, *hidden, 6]
    layers = [(rng.normal(size=(a, b)) * 0.01 / np.sqrt(a), np.zeros(b)) for a, b in zip(sizes[:-1], sizes[1:])]
    return NumpyMCA(Policy(layers, "tanh", "mean", np.zeros(sizes[0]), np.ones(sizes[0]), kr500(), PlatformConfig()))


def main():
    rng = np.random.default_rng(0)
    ref = simulate_split("validation")[0].cues
    print(f"date {datetime.date.today()}, {pyplatform.machine()}, {os.cpu_count()} cores")
    print("| policy net | loop | median (ms) | p99 (ms) |\n|---|---|---|---|")
    for name in ("default", "paper"):
        mca = random_mca(ppo.preset(name).policy_hidden, rng)
        hidden = "x".join(map(str, ppo.preset(name).policy_hidden))
        for closed in (False, True):
            mca.reset()
            times = []
            for f, w in zip(ref[:, :3], ref[:, 3:]):
                measured = mca.command_q_rad.copy() if closed else None
                t0 = time.perf_counter()
                mca.step(f, w, measured_q=measured)
                times.append(time.perf_counter() - t0)
            t = np.array(times[50:]) * 1e3
            print(f"| {name} ({hidden}) | {'closed' if closed else 'open'} | {np.median(t):.3f} | {np.percentile(t, 99):.3f} |")

if __name__ == "__main__":
    main()
