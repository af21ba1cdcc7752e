"""Evaluate a deployed policy (``.npz``) on the validation drives and the real comma2k19 drive.

    python -m jaxmca.evaluate policies/kr500.npz [--data data/generated] [--bank] [--supervisor] [--out results/]

Runs the NumPy MCA (the deployment path) through each drive from rest and prints a Markdown table of
the objective J per drive, next to the zero-motion MCA (the platform held at the neutral pose, so the
driver feels (0, 0, 9.81) and no rotation), the perception score (``metrics.perception``: 1 is holding
still's), its largest false cue, the f_x, f_y amplitude, the largest tilt, the steps outside the cockpit
envelope and those the supervisor took. ``--bank`` adds the robustness bank's 45 drives. With --out, writes
``evaluation.json`` and one PNG per drive (felt against reference cues).
"""

from __future__ import annotations

import argparse
import dataclasses
import os

from jaxmca import envelope, metrics, tools
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.deploy import PolicyFileError, Supervisor, run_loop
from jaxmca.files import write_json
from jaxmca.reference.cuelog import CueLog
from jaxmca.reference.datasets import load_split, real_drive, simulate_split
from jaxmca.reference.plots import plot_cues
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.shaped_mca import load_mca


def drives(data_dir: str | None, seed: int = 0, preprocessing: ReferencePreprocessing = ReferencePreprocessing(), bank: bool = False) -> list[CueLog]:
    """The validation drives (generated in memory without a folder) and the real drive, pre-processed;
    with ``bank``, the robustness bank's drives after them (named ``bank/<drive>``)."""
    splits = ["validation"] + (["bank"] if bank else [])
    logs = {}
    for split in splits:
        if data_dir is None or not os.path.isdir(os.path.join(data_dir, split)):
            logs[split] = [preprocessing.apply(log) for log in simulate_split(split, seed)]
        else:
            logs[split] = load_split(data_dir, split, preprocessing)
    named = [dataclasses.replace(log, name=f"bank/{log.name}") for log in logs.get("bank", [])]
    return logs["validation"] + [real_drive(preprocessing)] + named


def evaluate(mca, logs: list[CueLog], out_dir: str | None = None, progress: bool = False) -> list[dict]:
    """J of the MCA and of zero motion per drive (each run from rest); with ``out_dir``, a PNG per drive."""
    from tqdm import tqdm

    rows = []
    for log in tqdm(logs, desc="drives", disable=not progress, leave=False):
        ref = log.cues
        report = run_loop(mca, ref[:, :3], ref[:, 3:])
        felt = report.felt
        row = {"drive": log.name, "variant": mca.policy.variant} | metrics.cue_scores(ref, felt) | {
            "J_zero_motion": float(metrics.objective(ref, zero_motion(ref))), "supervised_steps": int(report.supervised.sum())} | envelope.run_check(
            mca.robot, report.q_rad, felt)
        rows.append(row)
        if out_dir is not None:
            plot_cues(CueLog(log.time_s, felt[:, :3], felt[:, 3:], name="MCA"), os.path.join(out_dir, log.name.replace("/", "_").replace(".csv", ".png")),
                      reference=log)
    return rows


VARIANT_LABELS = {"pure": "policy", "residual": "residual policy on the feedback washout", "shaped": "policy shaping the perception-tuned washout"}
"""How the tables name each ``Policy.variant``."""


def table(rows: list[dict]) -> str:
    variant = rows[0]["variant"] if rows else "pure"
    lines = [f"| drive | J ({VARIANT_LABELS[variant]}) | J (zero motion) | better | "
             "perception score (zero motion 1) | largest false cue | f_x / f_y amplitude | largest tilt (deg) | steps outside the envelope | "
             "steps the supervisor took |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['drive']} | {r['J']:.3f} | {r['J_zero_motion']:.3f} | {'yes' if r['J'] < r['J_zero_motion'] else 'no'} | "
                     f"{r['perceived_error']:.3f} | {max(r['false_cues']):.2f} | {r['amplitude'][0]:.2f} / {r['amplitude'][1]:.2f} | "
                     f"{r['tilt_max_deg']:.1f} | {r['envelope_exits']} | {r['supervised_steps']} |")
    better = sum(r["J"] < r["J_zero_motion"] for r in rows)
    felt = sum(r["perceived_error"] < 1.0 for r in rows)
    lines.append(f"\nBetter than zero motion on {better} of {len(rows)} drives on J, on {felt} on the perception score (mean "
                 f"{sum(r['perceived_error'] for r in rows) / max(len(rows), 1):.3f}); the cockpit left its envelope on "
                 f"{sum(r['envelope_exits'] > 0 for r in rows)}.")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.evaluate"))
    parser.add_argument("policy")
    parser.add_argument("--data", default=None, help="folder written by `python -m jaxmca.reference generate` (default: generate)")
    parser.add_argument("--out", default=None, help="folder for evaluation.json and plots")
    parser.add_argument("--supervisor", action="store_true", help="with the supervisor (jaxmca.deploy.supervisor); default off: the policy alone")
    parser.add_argument("--bank", action="store_true", help="also the robustness bank's 45 drives (from --data/bank, else generated)")
    args = parser.parse_args(argv)
    try:
        mca = load_mca(args.policy)
    except PolicyFileError as e:
        parser.error(str(e))
    if args.supervisor:
        mca.supervisor = Supervisor(mca.robot, mca.config)
    rows = evaluate(mca, drives(args.data, preprocessing=mca.preprocessing, bank=args.bank), args.out, progress=True)
    print(table(rows))
    if args.out is not None:
        write_json(os.path.join(args.out, "evaluation.json"), rows)
    return 0
