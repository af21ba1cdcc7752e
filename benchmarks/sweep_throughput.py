"""Sweep throughput on this machine: trials per hour with K = 1 and K = 2 worker processes.

    python benchmarks/sweep_throughput.py [--config sweeps/reward_weights.toml] [--trials 4]

Runs the config's sweep (its per-trial preset and budget, a fresh SQLite study, pruning off so every
trial does the same work) once per K and reports wall time and trials per hour.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import tempfile
import time

from jaxmca.sweep import SweepConfig, run_sweep


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="sweeps/reward_weights.toml")
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args()
    base = SweepConfig.from_file(args.config)
    rows = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            config = dataclasses.replace(base, study_name=f"k{workers}", trials=args.trials, workers=workers, pruner={"kind": "none"}, storage=None)
            start = time.perf_counter()
            run_sweep(config, os.path.join(tmp, "sweep"))
            rows.append((workers, time.perf_counter() - start))
            print(f"K={workers}: {rows[-1][1]:.0f} s", flush=True)
    steps = base.training.get("num_timesteps", "preset default")
    print(f"date {datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, {args.config}: preset {base.preset}, "
          f"{steps} steps per trial, {args.trials} trials")
    print("| workers | wall (s) | trials per hour |\n|---|---|---|")
    for workers, wall in rows:
        print(f"| {workers} | {wall:.0f} | {3600 * args.trials / wall:.1f} |")


if __name__ == "__main__":
    main()
