"""Reference-data generation speed: the 84-minute training set from the vehicle model.

    python benchmarks/vehicle_speed.py

Times, on this machine: the driver targets (NumPy), the first vmapped simulation of the training
split (includes XLA compilation), a second one (compiled), and a whole ``generate`` (all three splits,
CSVs written) into a temporary folder. Prints Markdown rows for BENCHMARKS.md.
"""

from __future__ import annotations

import datetime
import os
import platform
import tempfile
import time

from jaxmca.constants import DT_S
from jaxmca.reference import datasets, scenarios


def main():
    start = time.perf_counter()
    for spec, seed in zip(datasets.SPLITS["train"], datasets.drive_seeds("train")):
        scenarios.drive(seed, spec.duration_s, spec.kinds, ranges=spec.ranges)
    targets_s = time.perf_counter() - start
    runs = []
    for _ in range(2):
        start = time.perf_counter()
        logs = datasets.simulate_split("train", seed=0)
        runs.append(time.perf_counter() - start)
    minutes = sum(len(log) for log in logs) * DT_S / 60
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        datasets.generate(os.path.join(tmp, "gen"), seed=0)
        generate_s = time.perf_counter() - start
    print(f"date {datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores")
    print("| what | wall time (s) |\n|---|---|")
    print(f"| driver targets for the training split ({minutes:.0f} min, NumPy) | {targets_s:.2f} |")
    print(f"| training split, first simulation (targets + XLA compile + run) | {runs[0]:.2f} |")
    print(f"| training split, again (compiled) | {runs[1]:.2f} |")
    print(f"| `generate`: train + test + validation, CSVs written | {generate_s:.2f} |")


if __name__ == "__main__":
    main()
