"""A training recipe over several seeds: how good, how safe and how fast each seed's policy is.

    python benchmarks/policy_quality.py --seeds 0,1,2,3,4 --out runs/quality -- --preset robust --set 'warm_start="feedback_washout"'

Everything after ``--`` goes to ``python -m jaxmca.train`` (the recipe; ``--seed``, ``--out`` and
``--no-progress`` are added per seed). Each seed trains into ``OUT/seed<N>`` (a seed whose run folder
already has ``summary.json`` is not trained again, so the job can be resumed seed by seed across
sessions; a folder some other recipe started is refused), then ``python -m jaxmca.evaluate OUT/seed<N>/policy.npz --bank`` scores its policy with the
supervisor OFF on the 15 validation drives, the comma2k19 minute and the 45 robustness-bank drives.

Per seed (``OUT/quality.json``, ``OUT/quality.md``, rewritten after every seed): validation mean J
(zero motion's beside it), validation and bank mean perception score (``metrics.perception``; zero
motion 1) and the largest false cue, drives better than zero motion, the worst J / zero-motion ratio over all
61 drives, drives on which the cockpit left its envelope, the validation drives on which it is better than
the tuned washout of ``reports/validation/report.json``, and the training time to the chosen checkpoint
and in all.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

from jaxmca import run_folder
from jaxmca.reference.datasets import VALIDATION_NAMES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CW_REPORT = os.path.join(ROOT, "reports", "validation", "report.json")
"""The validate report whose tuned washout ('cw') each seed is compared with, drive by drive."""


def seed_figures(run_dir: str) -> dict:
    """The figures of one seed's finished run folder and its evaluation."""
    with open(os.path.join(run_dir, "summary.json")) as f:
        summary = json.load(f)
    with open(os.path.join(run_dir, "evaluation", "evaluation.json")) as f:
        rows = json.load(f)
    validation = [r for r in rows if r["drive"] in {name + ".csv" for name in VALIDATION_NAMES}]
    ratios = [r["J"] / r["J_zero_motion"] for r in rows]
    bank = [r for r in rows if r["drive"].startswith("bank/")]
    return {
        "validation_mean_J": float(np.mean([r["J"] for r in validation])),
        "validation_mean_J_zero_motion": float(np.mean([r["J_zero_motion"] for r in validation])),
        "validation_mean_perceived_error": float(np.mean([r["perceived_error"] for r in validation])),
        "bank_mean_perceived_error": float(np.mean([r["perceived_error"] for r in bank])) if bank else None,
        "largest_false_cue": float(max(max(r["false_cues"]) for r in rows)),
        "drives": len(rows),
        "better_than_zero_motion": int(sum(r["J"] < r["J_zero_motion"] for r in rows)),
        "worst_ratio_to_zero_motion": float(max(ratios)),
        "worst_drive": rows[int(np.argmax(ratios))]["drive"],
        "drives_leaving_envelope": int(sum(r["envelope_exits"] > 0 for r in rows)),
        "best_step": summary["step"],
        **training_seconds(run_dir, summary["step"], summary["wall_s"]),
        "better_than_tuned_washout": wins_over_washout(validation),
    }


def wins_over_washout(validation_rows: list[dict], report_path: str = CW_REPORT) -> int | None:
    """On how many validation drives the policy's J is below the tuned washout's in a validate report
    (None without the report)."""
    if not os.path.exists(report_path):
        return None
    with open(report_path) as f:
        cw = {r["drive"]: r["mca"]["cw"]["J"] for r in json.load(f)["rows"] if "cw" in r["mca"]}
    return int(sum(r["J"] < cw[r["drive"]] for r in validation_rows if r["drive"] in cw))


def training_seconds(run_dir: str, best_step: int, summary_wall_s: float) -> dict:
    """Seconds of training to the chosen checkpoint and in all, from the run's evaluations (metrics.jsonl).
    A run resumed before ``jaxmca.training`` kept its clock across a resume restarted it at 0: where
    ``wall_s`` drops, the time before it is added (the killed run's time after its last checkpoint is lost)."""
    offset, previous, to_best, last = 0.0, 0.0, None, 0.0
    for record in run_folder.read_records(run_dir, run_folder.METRICS):
        if record["wall_s"] < previous:
            offset += previous
        previous = record["wall_s"]
        last = offset + record["wall_s"]
        if record["step"] == best_step:
            to_best = last
    return {"seconds_to_best": to_best, "seconds_total": max(offset + summary_wall_s, last)}


def check_same_recipe(run_dir: str, train_args: list[str]) -> None:
    """A run folder is resumed or reused only if ``jaxmca.train`` started it with these arguments (its
    provenance.json's command) and with the PPO config, reward weights and warm-start teacher that these
    arguments resolve to today (a preset or teacher changed since under the same command is another
    recipe); ``SystemExit`` naming the folder and what differs otherwise."""
    from jaxmca import train

    expected = " ".join(["python -m jaxmca.train", *train_args])
    try:
        with open(os.path.join(run_dir, "provenance.json")) as f:
            command = json.load(f)["command"]
    except (OSError, json.JSONDecodeError, KeyError) as e:
        raise SystemExit(f"{run_dir}: a run folder without a readable provenance.json ({type(e).__name__}); "
                         "move it away or choose another --out") from None
    if command != expected:
        raise SystemExit(f"{run_dir}: trained with another recipe ({command!r}, not {expected!r}); move it away or choose another --out")
    _, ppo_config, weights, platform_config = train.parse_args(train_args)
    try:
        config = run_folder.read_config(run_dir)
    except run_folder.RunFolderError as e:
        raise SystemExit(f"{e}; move the folder away or choose another --out") from None
    differing = [f for f in ppo_config.to_dict() if config.ppo.to_dict()[f] != ppo_config.to_dict()[f]]
    differing += ["reward_weights"] * (config.reward_weights != weights) + ["platform"] * (config.platform != platform_config)
    warm_start = run_folder.read_json(run_dir, run_folder.WARM_START)
    if ppo_config.warm_start == "nmpc" and warm_start is not None:
        from jaxmca.baselines.tune_nmpc import load_tuned

        differing += ["the warm start's NMPC"] * (warm_start["teacher_settings"] != load_tuned().to_dict())
    elif ppo_config.warm_start is not None and warm_start is not None:
        from jaxmca.warm_start import TEACHER_FILES, load_teacher

        differing += ["the warm start's teacher"] * (warm_start["teacher_params"] != load_teacher(TEACHER_FILES[ppo_config.warm_start]).to_dict())
    if differing:
        raise SystemExit(f"{run_dir}: trained by this command with another recipe (differs in {', '.join(differing)}); "
                         "move it away or choose another --out")


def table(figures: dict) -> str:
    lines = ["| seed | validation mean J (zero motion) | perception score validation / bank (zero motion 1) | largest false cue | "
             "better than zero motion | worst J / zero motion (drive) | drives leaving the envelope | "
             "better than the tuned washout (of 15) | best step | s to best / total |", "|---|---|---|---|---|---|---|---|---|---|"]
    for seed, f in figures.items():
        to_best = "?" if f["seconds_to_best"] is None else f"{f['seconds_to_best']:.0f}"
        bank = "?" if f.get("bank_mean_perceived_error") is None else f"{f['bank_mean_perceived_error']:.3f}"
        lines.append(f"| {seed} | {f['validation_mean_J']:.3f} ({f['validation_mean_J_zero_motion']:.3f}) | "
                     f"{f.get('validation_mean_perceived_error', float('nan')):.3f} / {bank} | {f.get('largest_false_cue', float('nan')):.2f} | "
                     f"{f['better_than_zero_motion']} of {f['drives']} | "
                     f"{f['worst_ratio_to_zero_motion']:.2f} ({f['worst_drive']}) | {f['drives_leaving_envelope']} | "
                     f"{'?' if f.get('better_than_tuned_washout') is None else f['better_than_tuned_washout']} | {f['best_step']} | "
                     f"{to_best} / {f['seconds_total']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    recipe = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[: argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated training seeds (default 0,1,2,3,4)")
    parser.add_argument("--out", required=True, help="folder for the seeds' run folders and the tables")
    args = parser.parse_args(own)
    if any(a in ("--seed", "--out") for a in recipe):
        parser.error("the recipe after -- must not set --seed or --out (this script sets them per seed)")
    os.makedirs(args.out, exist_ok=True)
    figures = {}
    for seed in [int(s) for s in args.seeds.split(",")]:
        run_dir = os.path.join(args.out, f"seed{seed}")
        train = [*recipe, "--seed", str(seed), "--out", run_dir, "--no-progress"]
        started = os.path.exists(os.path.join(run_dir, "config.json"))
        if started:
            check_same_recipe(run_dir, train)
        if not os.path.exists(os.path.join(run_dir, "summary.json")):
            subprocess.run([sys.executable, "-m", "jaxmca.train", *train, *(["--resume"] if started else [])], cwd=ROOT, check=True)
        if not os.path.exists(os.path.join(run_dir, "evaluation", "evaluation.json")):
            subprocess.run([sys.executable, "-m", "jaxmca.evaluate", os.path.join(run_dir, "policy.npz"), "--bank", "--out",
                            os.path.join(run_dir, "evaluation")], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        figures[seed] = seed_figures(run_dir)
        with open(os.path.join(args.out, "quality.json"), "w") as f:
            json.dump({"recipe": recipe, "seeds": figures}, f, indent=1)
        with open(os.path.join(args.out, "quality.md"), "w") as f:
            f.write(f"Recipe: `python -m jaxmca.train {' '.join(recipe)}`\n\n" + table(figures))
        print(table({seed: figures[seed]}), flush=True)
    print(table(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
