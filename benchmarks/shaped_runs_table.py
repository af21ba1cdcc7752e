"""One Markdown row per shaped-washout training run, from what its run folder holds, and the means over them.

    python -m jaxmca.export runs/gt20_s1 --step 0 --out runs/start/policy.npz        # the start (a zero network)
    python benchmarks/shaped_washout_eval.py runs/start/policy.npz --out runs/start/heldout.json
    python benchmarks/shaped_runs_table.py runs/gt20_s0 runs/gt20_s1 --start runs/start/heldout.json

Each run needs ``best.json`` (``jaxmca.train``: the selected step and its selection score), ``policy.npz`` (its
export) and ``heldout.json`` (``benchmarks/shaped_washout_eval.py`` of that file: the JAX rollout of every
validation, comma2k19, bank and foreign drive). Columns: the selected step, the selection score, each set's mean
perception score with its worst drive in brackets and the drives that leave the envelope, what learning pays (the
start's mean minus the run's on validation and on the bank, with ``--start``: the ``heldout.json`` of the start's
export), validation J, and the learnt washout's ``tilt_max_rad`` over the start's (``--start``'s policy file).
``--by-kind SET``: a second table, each run's mean perception score per kind of drive of that set (the drive's name
without its number: ``braking_acceleration_0`` is a ``braking_acceleration``), the start first.
"""

from __future__ import annotations

import argparse
import json
import os
import re

import numpy as np

from jaxmca import run_folder
from jaxmca.deploy import policy_file

SETS = ("validation", "comma2k19", "bank", "foreign")


def read_heldout(path: str) -> dict:
    """A ``shaped_washout_eval`` JSON; ``SystemExit`` naming the file when it is missing or lacks a set."""
    if not os.path.exists(path):
        raise SystemExit(f"{path}: missing (python benchmarks/shaped_washout_eval.py POLICY --out {path})")
    with open(path) as f:
        heldout = json.load(f)
    missing = [s for s in SETS if s not in heldout]
    if missing:
        raise SystemExit(f"{path}: no {', '.join(missing)}")
    return heldout


def run_row(run: str, start: dict | None, start_tilt_rad: float | None) -> dict:
    """The figures of one run folder (see the module's docstring)."""
    best = run_folder.read_best(run)
    if best is None:
        raise SystemExit(f"{run}: no {run_folder.BEST} (has the run finished?)")
    heldout = read_heldout(os.path.join(run, "heldout.json"))
    row = {"run": os.path.basename(run.rstrip("/")), "step": best["step"], "selection": best["selection"]}
    for s in SETS:
        scores = heldout[s]["shaped"]["perception"]
        row[s] = float(np.mean(scores))
        row[s + "_worst"] = float(np.max(scores))
        row[s + "_exits"] = heldout[s]["shaped"]["exit_drives"]
    row["validation_J"] = float(np.mean(heldout["validation"]["shaped"]["J"]))
    if start is not None:
        row["pays_validation"] = float(np.mean(start["validation"]["shaped"]["perception"])) - row["validation"]
        row["pays_bank"] = float(np.mean(start["bank"]["shaped"]["perception"])) - row["bank"]
    if start_tilt_rad is not None:
        row["tilt"] = policy_file.read(os.path.join(run, "policy.npz")).washout["tilt_max_rad"] / start_tilt_rad
    return row


def markdown(rows: list[dict]) -> str:
    """The table, one line per run and a line of means."""
    def cell(r, s):
        exits = r[s + "_exits"]
        return f"{r[s]:.3f} ({r[s + '_worst']:.2f})" + (f", **{len(exits)} leaving** ({', '.join(exits)})" if exits else "")

    pays = "pays_validation" in rows[0]
    tilt = "tilt" in rows[0]
    head = ["run", "selected step", "selection"] + list(SETS) + (["learning pays: validation / bank"] if pays else []) + ["validation J"] \
        + (["tilt"] if tilt else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["run"], f"{r['step']:,}", f"{r['selection']:.3f}"] + [cell(r, s) for s in SETS] \
            + ([f"{r['pays_validation']:.3f} / {r['pays_bank']:.3f}"] if pays else []) + [f"{r['validation_J']:.2f}"] \
            + ([f"{r['tilt']:.2f}"] if tilt else [])
        lines.append("| " + " | ".join(cells) + " |")
    mean = lambda k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    exits = sum(len(r[s + "_exits"]) for r in rows for s in SETS)
    cells = [f"mean of {len(rows)}", "", f"{mean('selection'):.3f}"] + [f"{mean(s):.3f}" for s in SETS] \
        + ([f"{mean('pays_validation'):.3f} / {mean('pays_bank'):.3f}"] if pays else []) + [f"{mean('validation_J'):.2f}"] \
        + ([f"{mean('tilt'):.2f}"] if tilt else [])
    lines.append("| " + " | ".join(cells) + " |")
    if pays:
        both = sum(r["pays_validation"] >= 0.05 and r["pays_bank"] >= 0.05 for r in rows)
        lines.append(f"\nLearning pays at least 0.05 on validation and on the bank on {both} of {len(rows)} runs; "
                     f"{exits} drive{'s' if exits != 1 else ''} leaving the envelope over all sets.")
    return "\n".join(lines)


def drive_kind(name: str) -> str:
    """A generated drive's kind: its name without the number and the extension (``slalom_2.csv``: ``slalom``)."""
    return re.sub(r"(_\d+)?\.csv$", "", name)


def by_kind(runs: dict[str, dict], set_name: str) -> str:
    """Markdown: one line per run (name -> ``heldout.json``), its mean perception score per kind of drive of a set."""
    drives = next(iter(runs.values()))[set_name]["drives"]
    kinds = list(dict.fromkeys(drive_kind(d) for d in drives))
    lines = ["| run | " + " | ".join(f"{k} ({sum(drive_kind(d) == k for d in drives)})" for k in kinds) + " |", "|" + "---|" * (len(kinds) + 1)]
    for name, heldout in runs.items():
        scores = np.array(heldout[set_name]["shaped"]["perception"])
        kind_of = np.array([drive_kind(d) for d in heldout[set_name]["drives"]])
        lines.append(f"| {name} | " + " | ".join(f"{scores[kind_of == k].mean():.3f}" for k in kinds) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="run folders of jaxmca.train, each with policy.npz and heldout.json")
    parser.add_argument("--start", default=None, help="the start's heldout.json (its policy file beside it): learning pays and tilt")
    parser.add_argument("--json", default=None, help="also write the rows as JSON")
    parser.add_argument("--by-kind", default=None, choices=SETS, help="also the mean per kind of drive of this set")
    args = parser.parse_args(argv)
    start = read_heldout(args.start) if args.start else None
    start_tilt = policy_file.read(start["policy"]).washout["tilt_max_rad"] if start else None
    rows = [run_row(run, start, start_tilt) for run in args.runs]
    print(markdown(rows))
    if args.by_kind:
        runs = ({"the start": start} if start else {}) | {r["run"]: read_heldout(os.path.join(run, "heldout.json")) for r, run in zip(rows, args.runs)}
        print("\n" + by_kind(runs, args.by_kind))
    if args.json:
        from jaxmca.files import write_json

        write_json(args.json, {"start": args.start, "runs": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
