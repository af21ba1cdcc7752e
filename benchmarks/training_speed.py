"""PPO training throughput per preset on this machine (Brax's own `training/sps`, environment steps/s).

    python benchmarks/training_speed.py [--presets default paper] [--updates 4]

Each preset trains for a few updates on the generated training split (no evaluation rollouts); the
figure is the median of Brax's per-epoch steps/s after the first (compiling) epoch.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform

import numpy as np


def measure(preset_name: str, updates: int) -> float:
    from jaxmca import ppo
    from jaxmca.env import MotionCueingEnv
    from jaxmca.reference.datasets import split_arrays

    config = ppo.preset(preset_name, num_evals=updates + 1)
    train_refs, _ = split_arrays(None, 0)
    env = MotionCueingEnv(train_refs, window_steps=config.window_steps)
    sps = []
    steps = config.transitions_per_update * (updates + 1)
    ppo.train(env, config, steps, 0, lambda step, m: sps.append(float(m.get("training/sps", np.nan))), lambda *a: None)
    return float(np.nanmedian(sps[1:])) if len(sps) > 1 else float("nan")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["default", "paper"])
    parser.add_argument("--updates", type=int, default=4)
    args = parser.parse_args()
    results = {name: measure(name, args.updates) for name in args.presets}
    print(f"date {datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores")
    print("| preset | training steps/s |\n|---|---|")
    for name, sps in results.items():
        print(f"| {name} | {sps:,.0f} |")


if __name__ == "__main__":
    main()
