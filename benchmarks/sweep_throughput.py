"""Sweep throughput on this machine: trials per hour with K = 1 and K = 2 worker processes.

    python benchmarks/sweep_throughput.py [--preset smoke] [--trials 4]

Runs the same sweep (fresh SQLite study, no pruning) once per K and reports wall time and trials/hour.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import tempfile
import time

from jaxmca.sweep import SweepConfig, run_sweep


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args()
    rows = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            config = SweepConfig(study_name=f"k{workers}", trials=args.trials, workers=workers, preset=args.preset, prune=False)
            start = time.perf_counter()
            run_sweep(config, os.path.join(tmp, "sweep"))
            rows.append((workers, time.perf_counter() - start))
    print(f"date {datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, preset {args.preset}, {args.trials} trials")
    print("| workers | wall (s) | trials per hour |\n|---|---|---|")
    for workers, wall in rows:
        print(f"| {workers} | {wall:.0f} | {3600 * args.trials / wall:.0f} |")


if __name__ == "__main__":
    main()
