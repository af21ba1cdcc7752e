"""Compute time per 12 ms step of every MCA, in one run on one machine: the README's timing table.

    python benchmarks/mca_timing.py --out reports/timing      # writes reports/timing/timing.json

Each MCA steps through the same generated validation drives open loop (``run_loop``), its supervisor on, as
``python -m jaxmca.validate`` runs them: the shipped policy and the J-tuned classical washout, each with the
compiled step and with the NumPy step (the perception-tuned washout costs what the J-tuned one does), and the
envelope NMPC in ``hold`` mode (real-time iteration, CasADi). The first 50 steps of each drive are left out
(caches, the NMPC's first solves). ``scripts/report_tables.py --write`` puts the table into README.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform as pyplatform

import numpy as np

from jaxmca.baselines import nmpc, tune_nmpc, tune_washout
from jaxmca.baselines.washout import WashoutMCA
from jaxmca.deploy import NumpyMCA, Supervisor, run_loop
from jaxmca.files import write_json
from jaxmca.policies import SHIPPED_POLICY
from jaxmca.reference.datasets import simulate_split

MCAS = {"drl_compiled": "DRL (shipped policy), compiled step", "drl_numpy": "DRL (shipped policy), NumPy step",
        "cw_compiled": "classical washout (J-tuned), compiled step", "cw_numpy": "classical washout (J-tuned), NumPy step",
        "nmpc": "NMPC, envelope, present reference only (RTI)"}


def make(name: str, robot, config):
    if name.startswith("drl"):
        return NumpyMCA.load(SHIPPED_POLICY, backend=name.split("_")[1])
    if name.startswith("cw"):
        return WashoutMCA(tune_washout.load_tuned(tune_washout.TUNED), robot, config, backend=name.split("_")[1])
    return nmpc.NMPCMCA(robot, config, tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", type=int, default=2, help="validation drives to step through (from the first)")
    parser.add_argument("--out", default=None, help="folder for timing.json (default: print only)")
    args = parser.parse_args(argv)
    drl = NumpyMCA.load(SHIPPED_POLICY)
    assert drl.backend == "compiled", "the compiled step did not load"
    drives = [drl.preprocessing.apply(log) for log in simulate_split("validation")[: args.drives]]
    rows = {}
    for name, label in MCAS.items():
        mca = make(name, drl.robot, drl.config)
        mca.supervisor = Supervisor(drl.robot, drl.config)
        times = np.concatenate([run_loop(mca, log.cues[:, :3], log.cues[:, 3:]).step_ms[50:] for log in drives])
        rows[name] = {"label": label, "mean": float(times.mean()), "median": float(np.median(times)), "p99": float(np.percentile(times, 99)),
                      "max": float(times.max()), "steps": int(times.size)}
        print(f"| {label} | {times.mean():.3f} | {np.median(times):.3f} | {np.percentile(times, 99):.3f} | {times.max():.2f} |", flush=True)
    record = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
              "machine": f"{pyplatform.machine()}, {os.cpu_count()} cores, Python {pyplatform.python_version()}",
              "drives": [log.name for log in drives], "supervisor": True, "ms": rows}
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        write_json(os.path.join(args.out, "timing.json"), record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
