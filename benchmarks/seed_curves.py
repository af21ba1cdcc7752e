"""The selection drives' perception score against training steps, for several runs (seeds of a recipe), one PNG.

    python benchmarks/seed_curves.py runs/apg_shaped_s0 runs/apg_shaped_s1 --out reports/learning_curves/apg_shaped_seeds.png

Reads each run's ``metrics.jsonl`` (what ``jaxmca.train`` scored at every checkpoint: the run's test drive and every
``bank_every``-th bank drive, the deterministic policy from rest; step 0 is the run's start), so it costs no
rollout; ``benchmarks/learning_curve.py`` scores checkpoints on the held-out validation drives instead. Marks the
selected checkpoint (``best.json``) and checkpoints whose selection drives left the envelope.
"""

from __future__ import annotations

import argparse
import os

from jaxmca import run_folder


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--out", required=True, help="PNG to write")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    for run in args.runs:
        records = run_folder.read_records(run, run_folder.METRICS)
        if not records:
            parser.error(f"{run}: no {run_folder.METRICS}")
        best = (run_folder.read_best(run) or {}).get("step")
        seed = run_folder.read_config(run).seed
        for ax, key in zip(axes, ("test_perceived_error", "bank_perceived_error")):
            steps = [r["step"] for r in records]
            line, = ax.plot(steps, [r[key] for r in records], marker=".", label=f"seed {seed} ({os.path.basename(run.rstrip('/'))})")
            out = [r for r in records if r["envelope_exits"]]
            ax.plot([r["step"] for r in out], [r[key] for r in out], "x", color=line.get_color())
            ax.plot([r["step"] for r in records if r["step"] == best], [r[key] for r in records if r["step"] == best], "o", mfc="none",
                    ms=10, color=line.get_color())
    for ax, title in zip(axes, ("the run's test drive", "every third bank drive")):
        ax.set_title(f"{title} (o: selected, x: a drive left the envelope)", fontsize=9)
        ax.set_xlabel("training steps (0: the start)")
        ax.set_ylabel("mean perception score (zero motion 1)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
