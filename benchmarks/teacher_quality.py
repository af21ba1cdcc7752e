"""The feedback washout (the warm start's teacher) against zero motion on every set of drives.

    python benchmarks/teacher_quality.py [--teacher FILE ...] [--float32] [--out teacher_quality.json]

Through the training env's platform model (``step_jerk``, float64 unless ``--float32``), from rest, per
set: the teacher's mean J, zero motion's, the drives on which the teacher is not better than zero
motion, the drives on which the cockpit leaves its envelope, the worst J / |zero-motion J| ratio and the
fraction of steps on which the joint limiter acts, the mean f_x, f_y RMSE as a fraction of zero motion's
the mean PCC per channel, and the mean perception score (``metrics.perception``; zero motion 1) with the
largest false cue (threshold units). Sets: the training drives (the teacher is tuned on
them), the test drive, the 15 validation drives, the 45 bank drives, the nine drives of
``../shared/data/foreign`` and the comma2k19 minute (the last four are never tuned on); then each teacher
against the tuned classical washout per validation drive, from ``--cw-report`` (a validate report).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def evaluation_sets(foreign_dir: str) -> dict:
    """Every set of drives the benchmarks score on, by name: a list of arrays (N, T, 6) each (drives of
    one length): the generated training, test and validation drives (seed 0), the bank, the foreign drives
    (if ``foreign_dir`` exists) and the comma2k19 minute, pre-processed."""
    from jaxmca.reference.datasets import _stacked, bank_array, real_drive, simulate_split, split_arrays
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.validation.validate import load_drives

    prep = ReferencePreprocessing()
    train, test = split_arrays(None, 0)
    sets = {"train": [train], "test": [test], "validation": [_stacked([prep.apply(log) for log in simulate_split("validation", 0)])],
            "bank": [bank_array(None, 0)]}
    if os.path.isdir(foreign_dir):
        sets["foreign"] = [log.cues[None] for log in load_drives([foreign_dir], prep)]
    sets["comma2k19"] = [real_drive(prep).cues[None]]
    return sets


def against_cw(validation_j, report_path: str, label: str = "teacher") -> dict:
    """Print and return an MCA's (``label``) J per validation drive (in ``VALIDATION_NAMES`` order) beside
    the tuned washout's from a validate report, and on how many drives the MCA is better."""
    import numpy as np

    from jaxmca.reference.datasets import VALIDATION_NAMES

    with open(report_path) as f:
        cw = {r["drive"]: r["mca"]["cw"]["J"] for r in json.load(f)["rows"] if "cw" in r["mca"]}
    pairs = [(name, float(j), cw[name + ".csv"]) for name, j in zip(VALIDATION_NAMES, validation_j) if name + ".csv" in cw]
    print(f"\nvalidation drives against the tuned washout ({os.path.relpath(report_path)})\n| drive | J {label} | J tuned washout |\n|---|---|---|")
    for name, j, j_cw in pairs:
        print(f"| {name} | {j:.3f} | {j_cw:.3f} |")
    wins = sum(j < j_cw for _, j, j_cw in pairs)
    print(f"better on {wins} of {len(pairs)}")
    return {"wins": int(wins), "drives": len(pairs), "mean_J_cw": float(np.mean([c for _, _, c in pairs]))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teacher", nargs="+", default=[None], help="teacher files (default: the shipped one)")
    parser.add_argument("--float32", action="store_true", help="the platform in float32 (the old training env)")
    parser.add_argument("--foreign", default=os.path.join(ROOT, "..", "shared", "data", "foreign"))
    parser.add_argument("--out", default=None, help="write the figures as JSON")
    parser.add_argument("--cw-report", default=os.path.join(ROOT, "reports", "validation", "report.json"),
                        help="a validate report with the tuned washout ('cw') on the validation drives: each teacher against it per drive")
    args = parser.parse_args(argv)
    import jax

    if not args.float32:
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from tqdm import tqdm

    from jaxmca import metrics, warm_start
    from jaxmca.baselines.zero_motion import zero_motion
    from jaxmca.env import MotionCueingEnv
    from jaxmca.reference.datasets import split_arrays

    train, _ = split_arrays(None, 0)
    sets = evaluation_sets(args.foreign)
    env = MotionCueingEnv(train, window_steps=1000)
    results = {}
    for path in args.teacher:
        teacher = warm_start.load_teacher(path or warm_start.TEACHER)
        rows = {}
        for name, arrays in tqdm(sets.items(), desc=os.path.basename(path or warm_start.TEACHER), leave=False):
            j, j0, exited, limited, rmse, rmse0, pcc, felt, false_cues = [], [], [], [], [], [], [], [], []
            for refs in arrays:
                scores = warm_start.teacher_scores(env, jnp.asarray(refs))(teacher)
                j, exited, limited, rmse, pcc = j + list(scores["J"]), exited + list(scores["exits"]), limited + list(scores["limited"]), \
                    rmse + list(scores["rmse"]), pcc + list(scores["pcc"])
                felt, false_cues = felt + list(scores["perceived_error"]), false_cues + list(scores["false_cues"])
                j0 += [float(metrics.objective(r, zero_motion(r))) for r in np.asarray(refs)]
                rmse0 += [metrics.objective_terms(r, zero_motion(r))[0] for r in np.asarray(refs)]
            j, j0 = np.array(j), np.array(j0)
            if name == "validation":
                per_drive_j = j
            rows[name] = {"drives": len(j), "J": float(j.mean()), "zero_motion_J": float(j0.mean()), "not_better": int(np.sum(j >= j0)),
                          "envelope_exits": int(np.sum(exited)), "worst_ratio": float(np.max(j / np.abs(j0))),
                          "limited_fraction": float(np.mean(limited)),
                          "rmse_f_xy_ratio": float(np.mean(np.array(rmse)[:, :2]) / np.mean(np.array(rmse0)[:, :2])),
                          "pcc": np.mean(pcc, axis=0).round(3).tolist(), "perceived_error": float(np.mean(felt)),
                          "false_cues_max": float(np.max(false_cues))}
        results[path or warm_start.TEACHER] = rows
        print(f"\n{path or warm_start.TEACHER} ({'float32' if args.float32 else 'float64'})")
        print("| set | drives | J | zero motion J | not better | envelope exits | worst ratio | limited | f_x, f_y RMSE / zero motion's | "
              "PCC f_x f_y f_z w_x w_y w_z | perception score | largest false cue |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for name, r in rows.items():
            print(f"| {name} | {r['drives']} | {r['J']:.3f} | {r['zero_motion_J']:.3f} | {r['not_better']} | {r['envelope_exits']} | "
                  f"{r['worst_ratio']:.3f} | {r['limited_fraction']:.3f} | {r['rmse_f_xy_ratio']:.3f} | {' '.join(f'{v:.2f}' for v in r['pcc'])} | "
                  f"{r['perceived_error']:.3f} | {r['false_cues_max']:.2f} |")
        if os.path.exists(args.cw_report):
            rows["against_cw"] = against_cw(per_drive_j, args.cw_report)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
