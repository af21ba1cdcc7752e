"""What a stronger translation costs in J: the warm start's teacher with its f and tilt gains scaled up.

    python benchmarks/amplitude_frontier.py [--teacher FILE] [--scales 1.5,2,3,4,6] [--out FILE.json] [--save DIR]

The issue asks for both a J better than the tuned washout and an f_x, f_y RMSE of at most 0.85 x zero
motion's. Every J-tuned teacher so far is faint (RMSE 0.97-0.98 x zero motion's). This scores, on the 15
validation drives (float64, each from rest), the teacher with three families of stronger gains, each
scale ``s`` multiplying:

- ``translation``: ``k_f_x``, ``k_f_y`` (the high-passed specific force the head follows);
- ``tilt``: ``k_tilt_pitch``, ``k_tilt_roll``, ``tilt_max_rad`` and ``tilt_rate_max_rad_s`` (tilt
  coordination, the sustained part), each capped at its tuning bound;
- ``both``.

Per variant: mean J, the mean f_x, f_y RMSE as a fraction of zero motion's, each channel's mean term of
J (weighted RMSE - PCC) beside the teacher's (which channels pay for the amplitude), envelope exits, and
the drives better than the tuned washout of a validate report; the mean PCC of omega_x and omega_y (the
car's roll and pitch rates, which tilt coordination overlays with its own).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
FAMILIES = {"translation": ("k_f_x", "k_f_y"),
            "tilt": ("k_tilt_pitch", "k_tilt_roll", "tilt_max_rad", "tilt_rate_max_rad_s")}
FAMILIES["both"] = FAMILIES["translation"] + FAMILIES["tilt"]
CHANNELS = ("f_x", "f_y", "f_z", "w_x", "w_y", "w_z")


def scaled(params, names, scale: float, bounds: dict):
    """``params`` with each of ``names`` multiplied by ``scale`` and capped at its upper tuning bound."""
    return dataclasses.replace(params, **{n: min(getattr(params, n) * scale, bounds[n][1]) for n in names})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teacher", default=None, help="a tuned-teacher file (default: the shipped one)")
    parser.add_argument("--scales", default="1.5,2,3,4,6", help="comma-separated gain scales")
    parser.add_argument("--cw-report", default=os.path.join(ROOT, "reports", "validation", "report.json"))
    parser.add_argument("--out", default=None, help="write the figures as JSON")
    parser.add_argument("--save", default=None, help="write each variant as a teacher file DIR/<gains>_x<scale>.json (for teacher_quality.py)")
    args = parser.parse_args(argv)
    scales = [float(s) for s in args.scales.split(",")]
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from tqdm import tqdm

    from jaxmca import metrics, warm_start
    from jaxmca.baselines.zero_motion import zero_motion
    from jaxmca.env import MotionCueingEnv
    from jaxmca.reference.datasets import VALIDATION_NAMES, _stacked, simulate_split, split_arrays
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    path = args.teacher or warm_start.TEACHER
    teacher = warm_start.load_teacher(path)
    with open(path) as f:
        bounds = json.load(f)["bounds"]
    refs = _stacked([ReferencePreprocessing().apply(log) for log in simulate_split("validation", 0)])
    env = MotionCueingEnv(split_arrays(None, 0)[0], window_steps=1000)
    scores = warm_start.teacher_scores(env, jnp.asarray(refs))
    rmse0 = np.array([metrics.objective_terms(r, zero_motion(r))[0] for r in refs])
    cw = None
    if os.path.exists(args.cw_report):
        with open(args.cw_report) as f:
            by_drive = {r["drive"]: r["mca"]["cw"]["J"] for r in json.load(f)["rows"] if "cw" in r["mca"]}
        cw = np.array([by_drive[name + ".csv"] for name in VALIDATION_NAMES])

    variants = [("teacher", 1.0)] + [(family, s) for family in FAMILIES for s in scales if s != 1.0]
    rows = []
    for family, scale in tqdm(variants, desc="variants"):
        params = teacher if family == "teacher" else scaled(teacher, FAMILIES[family], scale, bounds)
        if args.save and family != "teacher":
            os.makedirs(args.save, exist_ok=True)
            with open(os.path.join(args.save, f"{family}_x{scale:g}.json"), "w") as f:
                json.dump({"params": params.to_dict(), "bounds": bounds, "provenance": {"scaled_from": path, "gains": family, "scale": scale}}, f, indent=1)
        j, exited, rmse, pcc = (scores(params)[k] for k in ("J", "exits", "rmse", "pcc"))
        terms = np.asarray(metrics.RMSE_WEIGHTS) * rmse - pcc
        rows.append({"family": family, "scale": scale, "J": float(j.mean()),
                     "rmse_f_xy_ratio": float(rmse[:, :2].mean() / rmse0[:, :2].mean()),
                     "terms": terms.mean(axis=0).round(4).tolist(), "pcc": pcc.mean(axis=0).round(4).tolist(),
                     "envelope_exits": int(exited.sum()),
                     "better_than_cw": None if cw is None else int(np.sum(j < cw))})
    base = np.array(rows[0]["terms"])
    print(f"\n{os.path.relpath(path)} on the 15 validation drives (float64, from rest); a term of J: weighted RMSE - PCC, "
          "its change from the teacher's in brackets\n")
    print("| gains | scale | mean J | f_x, f_y RMSE / zero motion's | " + " | ".join(CHANNELS) + " | PCC w_x, w_y | exits | better than tuned CW |")
    print("|---|---|---|---|" + "---|" * len(CHANNELS) + "---|---|---|")
    for r in rows:
        cells = [f"{t:.3f}" if r["family"] == "teacher" else f"{t:.3f} ({t - b:+.3f})" for t, b in zip(r["terms"], base)]
        print(f"| {r['family']} | {r['scale']:g} | {r['J']:.3f} | {r['rmse_f_xy_ratio']:.3f} | " + " | ".join(cells)
              + f" | {r['pcc'][3]:.2f}, {r['pcc'][4]:.2f} | {r['envelope_exits']} | {r['better_than_cw']} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"teacher": path, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
