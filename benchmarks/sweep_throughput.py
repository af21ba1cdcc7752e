"""Sweep throughput on this machine: trials per hour with K = 1 and K = 2 worker processes.

    python benchmarks/sweep_throughput.py [--config sweeps/reward_weights.toml] [--trials-per-worker 2]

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
    parser.add_argument("--trials-per-worker", type=int, default=2)
    args = parser.parse_args()
    base = SweepConfig.from_file(args.config)
    rows = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            trials = workers * args.trials_per_worker
            config = dataclasses.replace(base, study_name=f"k{workers}", trials=trials, workers=workers, pruner={"kind": "none"}, storage=None)
            start = time.perf_counter()
            run_sweep(config, os.path.join(tmp, "sweep"))
            rows.append((workers, trials, time.perf_counter() - start))
            print(f"K={workers}: {trials} trials in {rows[-1][2]:.0f} s", flush=True)
    steps = base.training.get("num_timesteps", "preset default")
    print(f"date {datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, {args.config}: preset {base.preset}, "
          f"{steps} steps per trial")
    print("| workers | trials | wall (s) | trials per hour |\n|---|---|---|---|")
    for workers, trials, wall in rows:
        print(f"| {workers} | {trials} | {wall:.0f} | {3600 * trials / wall:.1f} |")


if __name__ == "__main__":
    main()
