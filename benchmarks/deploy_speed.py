"""The deployed MCA's step time, compiled against NumPy in the same run.

    python benchmarks/deploy_speed.py                  # the shipped policy, supervisor on and off
    python benchmarks/deploy_speed.py --nets            # also random networks of the default and paper sizes

Steps ``NumpyMCA.step`` (observation, policy network, platform model, supervisor, command limiter) through a
generated validation drive, one 12 ms step at a time, open loop and closed loop (the last command reported
back as the measured joints, as from a platform that tracks perfectly: the resync is part of every step),
with the backends interleaved drive by drive so that a drift in the machine's speed hits both alike. Prints
median and p99 per backend and the NumPy / compiled ratio of the medians. The first 50 steps are left out.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform as pyplatform
import time

import numpy as np

from jaxmca import cueing, ppo
from jaxmca.deploy import NumpyMCA, Policy, Supervisor, policy_file
from jaxmca.platform import PlatformConfig
from jaxmca.policies import SHIPPED_POLICY
from jaxmca.reference.datasets import simulate_split
from jaxmca.robot import kr500


def random_policy(hidden, rng) -> Policy:
    from jaxmca.export import with_compiled_step  # generating the C needs JAX

    sizes = [cueing.OBSERVATION_SIZE, *hidden, 6]
    layers = [(rng.normal(size=(a, b)) * 0.01 / np.sqrt(a), np.zeros(b)) for a, b in zip(sizes[:-1], sizes[1:])]
    return with_compiled_step(Policy(layers, "tanh", "mean", np.zeros(sizes[0]), np.ones(sizes[0]), kr500(), PlatformConfig()))


def step_times_ms(mca, cues, closed: bool) -> np.ndarray:
    mca.reset()
    times = []
    for f, w in zip(cues[:, :3], cues[:, 3:]):
        measured = mca.command_q_rad.copy() if closed else None
        t0 = time.perf_counter()
        mca.step(f, w, measured_q=measured)
        times.append(time.perf_counter() - t0)
    return np.array(times[50:]) * 1e3


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--nets", action="store_true", help="also random networks of the default and paper presets")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved runs of each backend through the drive")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    cues = simulate_split("validation")[0].cues
    policies = [("shipped", policy_file.read(SHIPPED_POLICY))]
    if args.nets:
        policies += [(f"{name} ({'x'.join(map(str, ppo.preset(name).policy_hidden))}, random)", random_policy(ppo.preset(name).policy_hidden, rng))
                     for name in ("default", "paper")]
    print(f"date {datetime.date.today()}, {pyplatform.machine()}, {os.cpu_count()} cores, {len(cues)} steps per drive, {args.repeats} runs each")
    print("| policy | supervisor | loop | compiled median (ms) | compiled p99 (ms) | NumPy median (ms) | NumPy p99 (ms) | NumPy / compiled |")
    print("|---|---|---|---|---|---|---|---|")
    for name, policy in policies:
        for supervised in (True, False):
            mcas = {b: NumpyMCA(policy, backend=b) for b in ("compiled", "numpy")}
            assert mcas["compiled"].backend == "compiled", "the compiled step did not load"
            for mca in mcas.values():
                mca.supervisor = Supervisor(mca.robot, mca.config) if supervised else None
            for closed in (False, True):
                times = {b: [] for b in mcas}
                for _ in range(args.repeats):
                    for b, mca in mcas.items():
                        times[b].append(step_times_ms(mca, cues, closed))
                t = {b: np.concatenate(v) for b, v in times.items()}
                c, n = t["compiled"], t["numpy"]
                print(f"| {name} | {'on' if supervised else 'off'} | {'closed' if closed else 'open'} | {np.median(c):.4f} | {np.percentile(c, 99):.4f} "
                      f"| {np.median(n):.3f} | {np.percentile(n, 99):.3f} | {np.median(n) / np.median(c):.1f} |", flush=True)


if __name__ == "__main__":
    main()
