"""What PPO did to its start: every checkpoint of a run scored on held-out drives, as a curve.

    python benchmarks/learning_curve.py runs/nmpc_teacher [--no-bank]
    python benchmarks/learning_curve.py runs/apg2 --replot     # the PNG again from learning_curve.json

Each checkpoint of the run (step 0 is the warm start's clone where there is one) is exported and run by the
NumPy MCA, supervisor off, on the 15 validation drives and the 45 robustness-bank drives (those of ``validate`` and
``evaluate``, whatever the run's seed; ``--no-bank``:
validation only): mean perception score (``metrics.perception``; zero motion 1), mean J, drives leaving the
envelope. Writes ``RUN/learning_curve.json`` and ``RUN/learning_curve.png`` (the scores against training
steps, the selected checkpoint marked), and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

import numpy as np

from jaxmca import export, run_folder
from jaxmca.files import write_json
from jaxmca.reference.datasets import VALIDATION_NAMES
from jaxmca.shaped_mca import load_mca
from jaxmca.validation.evaluate import drives, evaluate


def checkpoint_scores(run_dir: str, bank: bool = True) -> list[dict]:
    """Per checkpoint (ascending steps): its step and, per set, the mean perception score, mean J and exits."""
    config = run_folder.read_config(run_dir)
    logs = drives(config.data_dir, 0, config.preprocessing, bank=bank)  # the drives of ``validate`` and ``evaluate``, whatever the run's seed
    sets = {"validation": [log for log in logs if log.name.removesuffix(".csv") in VALIDATION_NAMES]}
    if bank:
        sets["bank"] = [log for log in logs if log.name.startswith("bank/")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for step in run_folder.checkpoint_steps(run_dir):
            path = export.export_run(run_dir, step=step, out=os.path.join(tmp, f"{step}.npz"))
            mca = load_mca(path)
            row = {"step": step}
            for name, set_logs in sets.items():
                scores = evaluate(mca, set_logs)
                row[name] = {"perception": float(np.mean([s["perceived_error"] for s in scores])),
                             "J": float(np.mean([s["J"] for s in scores])),
                             "exits": int(sum(s["envelope_exits"] > 0 for s in scores))}
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def plot(rows: list[dict], selected_step, path: str, algorithm: str = "ppo") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    steps = [r["step"] for r in rows]
    for name in [k for k in rows[0] if k != "step"]:
        ax.plot(steps, [r[name]["perception"] for r in rows], marker="o", label=f"{name} ({len(rows)} checkpoints)")
    if selected_step is not None:
        ax.axvline(selected_step, color="grey", linestyle=":", label=f"selected (step {selected_step})")
    ax.set_xlabel(f"{algorithm.upper()} environment steps (0: the start, a warm start's clone or a start policy)")
    ax.set_ylabel("mean perception score (zero motion 1)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run")
    parser.add_argument("--no-bank", action="store_true", help="validation drives only")
    parser.add_argument("--replot", action="store_true", help="only draw RUN/learning_curve.png again from RUN/learning_curve.json")
    args = parser.parse_args(argv)
    if not run_folder.checkpoint_steps(args.run):
        print(f"error: {args.run}: no checkpoints", file=sys.stderr)
        return 2
    algorithm = run_folder.read_config(args.run).ppo.algo
    if args.replot:
        with open(os.path.join(args.run, "learning_curve.json")) as f:
            saved = json.load(f)
        rows, selected = saved["checkpoints"], saved["selected_step"]
    else:
        rows = checkpoint_scores(args.run, bank=not args.no_bank)
        best = run_folder.read_best(args.run)
        selected = None if best is None else best.get("step")
        write_json(os.path.join(args.run, "learning_curve.json"), {"checkpoints": rows, "selected_step": selected})
    plot(rows, selected, os.path.join(args.run, "learning_curve.png"), algorithm)
    names = [k for k in rows[0] if k != "step"]
    print("| step | " + " | ".join(f"{n} perception | {n} J | {n} exits" for n in names) + " |")
    print("|---|" + "---|---|---|" * len(names))
    for r in rows:
        print(f"| {r['step']:,} | " + " | ".join(f"{r[n]['perception']:.3f} | {r[n]['J']:.3f} | {r[n]['exits']}" for n in names) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
