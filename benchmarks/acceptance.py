"""The robust-policy issue's acceptance figures for one policy, from the reports that score it.

    python -m jaxmca.validate --mca drl,cw,nmpc,zero --policy P --out reports/validation
    python -m jaxmca.validate --mca drl,cw,nmpc,zero --policy P --data ../shared/data/foreign --out reports/foreign
    python -m jaxmca.evaluate P --bank --out E_off            # and with --supervisor --out E_on
    python benchmarks/acceptance.py --validation reports/validation/report.json --foreign reports/foreign/report.json \\
        --evaluation E_off/evaluation.json [--supervised E_on/evaluation.json]

Prints each target with the measured figure and whether it is met: J below zero motion on every drive,
no envelope exit (supervisor off), foreign mean J below 0.25, validation mean J below 0.92, mean RMSE of
f_x and f_y at most 0.85 x zero motion's, mean PCC at least 0.7 on f_x, f_y, omega_x and omega_z over the
15 validation drives, and better than the tuned washout on at least 14 of them (Wilcoxon p < 0.05).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from scipy.stats import wilcoxon

from jaxmca.reference.datasets import VALIDATION_NAMES

PCC_CHANNELS = {"f_x": 0, "f_y": 1, "omega_x": 3, "omega_z": 5}


def _load(path: str):
    with open(path) as f:
        return json.load(f)


def figures(validation: dict, foreign: dict, evaluation: list, supervised: list | None = None) -> list[tuple[str, str, bool]]:
    """(target, measured, met) rows from a validate report (validation drives), a validate report of the
    foreign drives, and evaluate's rows (supervisor off; optionally on)."""
    names = {n + ".csv" for n in VALIDATION_NAMES}
    val = [r["mca"] for r in validation["rows"] if r["drive"] in names]
    drl = lambda key: np.array([r["drl"][key] for r in val])  # noqa: E731
    j, j_cw, j_zero = drl("J"), np.array([r["cw"]["J"] for r in val]), np.array([r["zero"]["J"] for r in val])
    rmse_xy = drl("rmse")[:, :2].mean()
    rmse_xy_zero = np.array([r["zero"]["rmse"] for r in val])[:, :2].mean()
    pcc = drl("pcc").mean(axis=0)
    foreign_j = np.array([r["mca"]["drl"]["J"] for r in foreign["rows"]])
    foreign_zero = np.array([r["mca"]["zero"]["J"] for r in foreign["rows"]])
    worse = [r["drive"] for r in evaluation if not r["J"] < r["J_zero_motion"]]
    worse += [r["drive"] for r in foreign["rows"] if not r["mca"]["drl"]["J"] < r["mca"]["zero"]["J"]]
    exits = [r["drive"] for r in evaluation if r["envelope_exits"] > 0] + [r["drive"] for r in foreign["rows"] if r["mca"]["drl"]["envelope_exits"] > 0]
    better_cw = int(np.sum(j < j_cw))
    p_cw = float(wilcoxon(j, j_cw).pvalue)
    drives = len(evaluation) + len(foreign_j)
    rows = [
        ("J below zero motion on every drive (validation, comma2k19, bank, foreign)", f"{drives - len(worse)} of {drives}" + (f"; not: {', '.join(worse)}" if worse else ""), not worse),
        ("no envelope exit, supervisor off", f"{len(exits)} drives leave it" + (f": {', '.join(exits)}" if exits else ""), not exits),
        ("foreign mean J < 0.25", f"{foreign_j.mean():.3f} (zero motion {foreign_zero.mean():.3f})", foreign_j.mean() < 0.25),
        ("validation mean J < 0.92", f"{j.mean():.3f} (tuned washout {j_cw.mean():.3f}, zero motion {j_zero.mean():.3f})", j.mean() < 0.92),
        ("mean RMSE of f_x, f_y <= 0.85 x zero motion's", f"{rmse_xy:.3f} against {rmse_xy_zero:.3f} ({rmse_xy / rmse_xy_zero:.3f} x)", rmse_xy <= 0.85 * rmse_xy_zero),
    ]
    rows += [(f"mean PCC on {name} >= 0.7", f"{pcc[i]:.3f}", pcc[i] >= 0.7) for name, i in PCC_CHANNELS.items()]
    rows.append(("better than the tuned washout on >= 14 of 15 (Wilcoxon p < 0.05)", f"{better_cw} of {len(j)} (p = {p_cw:.3g})", better_cw >= 14 and p_cw < 0.05))
    if supervised is not None:
        s_worse = [r["drive"] for r in supervised if not r["J"] < r["J_zero_motion"]]
        s_exits = [r["drive"] for r in supervised if r["envelope_exits"] > 0]
        steps = sum(r["supervised_steps"] for r in supervised)
        rows.append(("with the supervisor: J below zero motion and no exit (validation, comma2k19, bank)",
                     f"{len(supervised) - len(s_worse)} of {len(supervised)} better, {len(s_exits)} exits, the supervisor took {steps} steps "
                     f"on {sum(r['supervised_steps'] > 0 for r in supervised)} drives", not s_worse and not s_exits))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--validation", required=True, help="report.json of validate on the validation drives (drl, cw, zero)")
    parser.add_argument("--foreign", required=True, help="report.json of validate on ../shared/data/foreign (drl, zero)")
    parser.add_argument("--evaluation", required=True, help="evaluation.json of evaluate --bank, supervisor off")
    parser.add_argument("--supervised", default=None, help="evaluation.json of evaluate --bank --supervisor")
    args = parser.parse_args(argv)
    validation = _load(args.validation)
    rows = figures(validation, _load(args.foreign), _load(args.evaluation), _load(args.supervised) if args.supervised else None)
    if validation.get("drl_variant", "pure") != "pure":  # the targets are the pure policy's: say what was measured
        print(f"(a {validation['drl_variant']} policy: a separate variant, not the pure policy these targets are set for)\n")
    print("| target | measured | met |\n|---|---|---|")
    for target, measured, met in rows:
        print(f"| {target} | {measured} | {'yes' if met else 'no'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
