"""The classical washout tuned on the perception score, and what the false cues cost: each washout file on
every set of drives never tuned on.

    python benchmarks/washout_frontier.py                  # the shipped two and benchmarks/data/washout_frontier/*.json
    python benchmarks/washout_frontier.py --files A.json B.json --out frontier.json

The files in ``benchmarks/data/washout_frontier`` are ``python -m jaxmca.baselines.tune_washout --objective
perceived`` runs with ``--false-cue-penalty`` 0.05, 0.2 and 1 (the shipped ``washout_felt.json`` has 0) and
one with the tilt low-pass and tilt rate bounds widened (``felt_wide_box.json``); each records its command.
Through the washout's JAX scan and the platform model (``tune_washout.scores_per_drive``, float64, from
rest), per set (validation, bank, foreign, comma2k19): the mean perception score (``metrics.perception``),
the drives scoring 1 or more (no better than holding still), the largest false cue on any channel
(threshold units RMS), the mean f_x and f_y amplitude, the mean J and the drives leaving the envelope.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from teacher_quality import ROOT, evaluation_sets  # noqa: E402

FRONTIER = os.path.join(ROOT, "benchmarks", "data", "washout_frontier")
SETS = ("validation", "bank", "foreign", "comma2k19")


def main(argv=None) -> int:
    from jaxmca.baselines import tune_washout

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--files", nargs="+", default=[tune_washout.TUNED, tune_washout.TUNED_FELT, *sorted(glob.glob(os.path.join(FRONTIER, "*.json")))])
    parser.add_argument("--foreign", default=os.path.join(ROOT, "..", "shared", "data", "foreign"))
    parser.add_argument("--out", default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)
    import numpy as np
    from tqdm import tqdm

    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500

    sets = {name: arrays for name, arrays in evaluation_sets(args.foreign).items() if name in SETS}
    robot, config = kr500(), PlatformConfig()
    scorers = {name: [tune_washout.scores_per_drive(robot, config, refs) for refs in arrays] for name, arrays in sets.items()}
    results = {}
    print("| washout | objective, false-cue penalty | set | perception score | drives >= 1 | largest false cue | f_x / f_y amplitude | J | envelope exits |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in tqdm(args.files, desc="washouts", leave=False):
        with open(path) as f:
            record = json.load(f)
        params = tune_washout.load_tuned(path)
        label = f"{record.get('objective', 'J')}, {record.get('penalties', {}).get('false_cue', '-')}"
        rows = {}
        for name in sets:
            felt_error, false_cues, amplitude, j, exits = [], [], [], [], []
            for scorer in scorers[name]:
                scores = scorer(params)
                felt_error += list(scores["perceived_error"])
                false_cues += list(scores["false_cues"].max(axis=-1))
                j += list(scores["J"])
                exits += list(scores["exits"])
                amplitude += list(scores["amplitude"][:, :2])
            rows[name] = {"perceived_error": float(np.mean(felt_error)), "not_felt_better": int(np.sum(np.array(felt_error) >= 1.0)),
                          "false_cues_max": float(np.max(false_cues)), "amplitude_f_xy": np.mean(amplitude, axis=0).tolist(),
                          "J": float(np.mean(j)), "envelope_exits": int(np.sum(exits)), "drives": len(j)}
            r = rows[name]
            print(f"| {os.path.relpath(path, ROOT)} | {label} | {name} ({r['drives']}) | {r['perceived_error']:.3f} | {r['not_felt_better']} | "
                  f"{r['false_cues_max']:.2f} | {r['amplitude_f_xy'][0]:.2f} / {r['amplitude_f_xy'][1]:.2f} | {r['J']:.3f} | {r['envelope_exits']} |", flush=True)
        results[os.path.relpath(path, ROOT)] = rows
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
