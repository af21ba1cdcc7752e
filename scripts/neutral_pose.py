"""Compare neutral-pose candidates for the cockpit and print the table behind the choice in docs/platform.md ("Neutral pose").

Criterion, in order: (1) inside the joint limits of the chosen set with every joint at least
MIN_MARGIN_DEG from its limits (room for translation) and the head Jacobian's smallest singular value
at least MIN_SIGMA (m, rad; away from singularities); (2) the largest smallest tilt room, i.e. how far the cockpit can roll and pitch (both directions) about the head
point before a joint limit or a singularity stops it, since tilt coordination needs room both ways;
(3) the larger smallest singular value of the head Jacobian (m, rad).

Besides the two candidates of the reference page, ``--search`` scans the poses with the flange
horizontal (A1 = A4 = A6 = 0, A5 = -(A2 + A3)) on a 5 deg grid inside the default (MPI CMS) limits.

    python scripts/neutral_pose.py [--search]
"""

from __future__ import annotations

import argparse

import numpy as np

from jaxmca import kinematics as K
from jaxmca import so3
from jaxmca.robot import DEG, KUKA_KR600, MPI_CMS, kr500

CANDIDATES_DEG = {"A (0,-80,110,0,-30,0)": (0, -80, 110, 0, -30, 0), "B (0,-90,60,0,30,0)": (0, -90, 60, 0, 30, 0)}
LIMIT_SETS = {"MPI_CMS": MPI_CMS, "KUKA_KR600": KUKA_KR600}
MIN_MARGIN_DEG = 15.0
MIN_SIGMA = 0.15
AXES = {"+roll": (1, 0, 0), "-roll": (-1, 0, 0), "+pitch": (0, 1, 0), "-pitch": (0, -1, 0)}


def tilt_room_deg(robot, q0, axis, max_deg=30.0, step_deg=0.5):
    """Largest rotation (deg, up to max_deg) of the cockpit about ``axis`` (in C) at a fixed head point."""
    pos0, rot0 = K.head_pose(robot, q0)
    q, lim = q0.copy(), robot.limits
    reached = 0.0
    for angle in np.arange(step_deg, max_deg + 1e-9, step_deg):
        target_rot = rot0 @ so3.exp_map(np.asarray(axis, float) * angle * DEG, np)
        q_new, _ = K.inverse_kinematics(robot, q, pos0, target_rot, 30, 1e-3)
        err = K.pose_error(pos0, target_rot, *K.head_pose(robot, q_new))
        inside = np.all(q_new > lim.q_min_rad) and np.all(q_new < lim.q_max_rad)
        if not inside or np.linalg.norm(err) > 1e-6 or np.abs(q_new - q).max() > 0.2:
            break
        q, reached = q_new, angle
    return reached


def search(limit_name="MPI_CMS", grid_deg=5.0):
    """The best flange-horizontal pose on a grid, by the criterion above; returns (q_deg, row)."""
    limits = LIMIT_SETS[limit_name]
    lo, hi = limits.q_min_rad / DEG, limits.q_max_rad / DEG
    best = None
    for a2 in np.arange(np.ceil(lo[1] / grid_deg) * grid_deg, hi[1], grid_deg):
        for a3 in np.arange(np.ceil(lo[2] / grid_deg) * grid_deg, hi[2], grid_deg):
            a5 = -(a2 + a3)
            if not lo[4] < a5 < hi[4]:
                continue
            row = evaluate(limit_name, (0.0, a2, a3, 0.0, a5, 0.0))
            if not row["inside"] or row["margin_deg"] < MIN_MARGIN_DEG or row["sigma_min"] < MIN_SIGMA:
                continue
            key = (min(row[a] for a in AXES), row["sigma_min"])
            if best is None or key > best[0]:
                best = (key, (0.0, float(a2), float(a3), 0.0, float(a5), 0.0), row)
    return best[1], best[2]


def evaluate(limit_name, candidate_deg):
    q0 = np.asarray(candidate_deg, float) * DEG
    limits = LIMIT_SETS[limit_name]
    inside = bool(np.all(q0 > limits.q_min_rad) and np.all(q0 < limits.q_max_rad))
    row = {"limits": limit_name, "inside": inside}
    if not inside:
        return row
    robot = kr500(limits).replace(q_neutral_rad=q0).checked()
    _, _, jac = K.head_pose_and_jacobian(robot, q0)
    margin = np.minimum(q0 - limits.q_min_rad, limits.q_max_rad - q0) / DEG
    row.update(
        sigma_min=float(np.linalg.svd(jac, compute_uv=False).min()),
        margin_deg=float(margin.min()),
        margin_joint=int(np.argmin(margin)) + 1,
        **{name: tilt_room_deg(robot, q0, axis) for name, axis in AXES.items()},
    )
    return row


def print_row(name, r):
    rooms = " | ".join(f"{r[a]:.1f}" for a in AXES)
    print(f"| {name} | {r['limits']} | yes | {r['sigma_min']:.3f} | {r['margin_deg']:.1f} (A{r['margin_joint']}) | {rooms} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--search", action="store_true", help="also scan flange-horizontal poses on a grid")
    args = parser.parse_args(argv)
    print("| candidate (deg) | limits | inside | sigma_min | min margin (joint) | +roll | -roll | +pitch | -pitch |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, cand in CANDIDATES_DEG.items():
        for limit_name in LIMIT_SETS:
            r = evaluate(limit_name, cand)
            if not r["inside"]:
                print(f"| {name} | {limit_name} | no | | | | | | |")
                continue
            print_row(name, r)
    if args.search:
        q_deg, r = search()
        print_row("best of grid " + ",".join(f"{v:g}" for v in q_deg), r)


if __name__ == "__main__":
    main()
