"""The selection drives' perception score against training steps, for several runs (seeds of a recipe), one PNG.

    python benchmarks/seed_curves.py runs/apg_shaped_s0 runs/apg_shaped_s1 --out reports/learning_curves/apg_shaped_seeds.png
    python benchmarks/seed_curves.py runs/apg_shaped_s0 runs/apg_shaped_s1 --held-out --out reports/learning_curves/x.png

Reads each run's ``metrics.jsonl`` (what ``jaxmca.train`` scored at every checkpoint: the run's test drive and every
``bank_every``-th bank drive, the deterministic policy from rest; step 0 is the run's start), so it costs no
rollout; ``benchmarks/learning_curve.py`` scores checkpoints on the held-out validation drives instead. Marks the
selected checkpoint (``best.json``) and checkpoints whose selection drives left the envelope. ``--held-out``: one
panel of the 15 validation drives instead, from each run's ``learning_curve.json`` (``benchmarks/learning_curve.py
RUN``, which scores every checkpoint through the deployed NumPy MCA).
"""

from __future__ import annotations

import argparse
import json
import os

from jaxmca import run_folder


def held_out_records(run: str) -> list[dict] | None:
    """A run's ``learning_curve.json`` checkpoints as records: step, validation perception score, envelope exits."""
    path = os.path.join(run, "learning_curve.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return [{"step": r["step"], "validation": r["validation"]["perception"], "envelope_exits": r["validation"]["exits"]}
                for r in json.load(f)["checkpoints"]]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--held-out", action="store_true", help="the validation drives of each run's learning_curve.json instead")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("validation", "the 15 validation drives, NumPy MCA"),) if args.held_out else \
        (("test_perceived_error", "the run's test drive"), ("bank_perceived_error", "every third bank drive"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels) + 1, 4), sharex=True, squeeze=False)
    axes = axes[0]
    for run in args.runs:
        records = held_out_records(run) if args.held_out else run_folder.read_records(run, run_folder.METRICS)
        if not records:
            parser.error(f"{run}: no {'learning_curve.json' if args.held_out else run_folder.METRICS}")
        best = (run_folder.read_best(run) or {}).get("step")
        seed = run_folder.read_config(run).seed
        for ax, (key, _) in zip(axes, panels):
            steps = [r["step"] for r in records]
            line, = ax.plot(steps, [r[key] for r in records], marker=".", label=f"seed {seed} ({os.path.basename(run.rstrip('/'))})")
            out = [r for r in records if r["envelope_exits"]]
            ax.plot([r["step"] for r in out], [r[key] for r in out], "x", color=line.get_color())
            ax.plot([r["step"] for r in records if r["step"] == best], [r[key] for r in records if r["step"] == best], "o", mfc="none",
                    ms=10, color=line.get_color())
    for ax, (_, title) in zip(axes, panels):
        ax.set_title(f"{title} (o: selected, x: a drive left the envelope)", fontsize=9)
        ax.set_xlabel("training steps (0: the start)")
        ax.set_ylabel("mean perception score (zero motion 1)")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
