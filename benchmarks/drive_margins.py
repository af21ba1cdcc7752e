"""The cockpit envelope's smallest margin per bound on named drives, through the deployed NumPy MCA of a policy file.

Each drive from rest (``run_drive``, supervisor off), then for each bound of ``envelope.MARGIN_NAMES`` its smallest
relative margin over the drive (1 at neutral, 0 on the edge, negative outside), the step where the smallest of
all falls and the perception score: which bound a drive that leaves (or nearly leaves) the envelope gives way on, as deployed, beside the JAX
rollout's verdict (``benchmarks/shaped_washout_eval.py``).

    python benchmarks/drive_margins.py runs/tb30_s2/policy.npz --data bank --drives harsh_braking_0 mixed_1
    python benchmarks/drive_margins.py runs/gtp3om2_s1/policy.npz --data bank --drives lane_change_2 --follower-stop-fraction 0.3
    python benchmarks/drive_margins.py runs/gtp3om2_s1/policy.npz --data bank --drives lane_change_2 --trace 3140 3170

``--trace FIRST LAST``: besides, each drive's steps FIRST..LAST (every third): reference and felt specific force
(m/s^2, cockpit frame) and the joints (deg): what the driver feels where a margin gives way.
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", help="a policy file (any variant: jaxmca.shaped_mca.load_mca)")
    parser.add_argument("--data", default="validation", help="'validation', 'bank' or a folder of CSV logs, as validate's --data")
    parser.add_argument("--drives", nargs="+", required=True, help="drive names of that set (without .csv)")
    parser.add_argument("--follower-stop-fraction", type=float, default=None,
                        help="a shaped-washout file's follower braking towards the joint limits set to this fraction of qdd_max "
                             "(Shaping.follower_stop_deceleration_fraction; default: the file's)")
    parser.add_argument("--trace", nargs=2, type=int, metavar=("FIRST", "LAST"), default=None,
                        help="also print steps FIRST..LAST of each drive (every third): reference and felt f, the joints")
    args = parser.parse_args(argv)
    if args.trace is not None and not 0 <= args.trace[0] <= args.trace[1]:
        parser.error(f"--trace: expected 0 <= FIRST <= LAST, got {args.trace[0]} {args.trace[1]}")

    from jaxmca import envelope, kinematics, metrics
    from jaxmca.shaped_mca import load_mca
    from jaxmca.validation.validate import load_drives

    mca = load_mca(args.policy)
    if args.follower_stop_fraction is not None:
        if getattr(mca, "shaping", None) is None:
            parser.error(f"--follower-stop-fraction: {args.policy} is not a shaped-washout policy")
        mca = with_stop_fraction(args.policy, args.follower_stop_fraction)
    logs = {log.name.removesuffix(".csv"): log for log in load_drives([args.data], mca.preprocessing)}
    missing = [n for n in args.drives if n not in logs]
    if missing:
        parser.error(f"--drives: not in {args.data}: {', '.join(missing)}")
    cockpit = envelope.CockpitEnvelope()
    pos0, rot0 = kinematics.head_pose(mca.robot, mca.robot.q_neutral_rad)
    rows, traces = [], []
    for name in args.drives:
        log = logs[name]
        q, felt = mca.run_drive(log.cues[:, :3], log.cues[:, 3:])
        pos, rot = kinematics.head_pose(mca.robot, q)
        m = envelope.relative_margins(cockpit, pos0, rot0, pos, rot, felt[:, :3])
        rows.append(f"| {name} | " + " | ".join(f"{v:.3f}" for v in m.min(axis=0)) + f" | {int(np.argmin(m.min(axis=1)))} | "
                    f"{metrics.perceived_error(log.cues, felt):.3f} |")
        if args.trace is not None:
            traces += [f"| {name} | {t} | " + " ".join(f"{v:.2f}" for v in log.cues[t, :3]) + " | " + " ".join(f"{v:.2f}" for v in felt[t, :3])
                       + " | " + " ".join(f"{v:.1f}" for v in np.degrees(q[t])) + " |" for t in range(args.trace[0], min(args.trace[1] + 1, len(log)), 3)]
    print("| drive | " + " | ".join(envelope.MARGIN_NAMES) + " | smallest at step | perception score |")
    print("|---" * (len(envelope.MARGIN_NAMES) + 3) + "|")
    print("\n".join(rows))
    if traces:
        print("\n| drive | step | reference f (m/s^2) | felt f (m/s^2) | A1-A6 (deg) |\n|---|---|---|---|---|")
        print("\n".join(traces))
    return 0


def with_stop_fraction(path: str, fraction: float):
    """The NumPy MCA of the shaped-washout file at ``path`` with its follower's braking towards the joint limits at
    ``fraction`` of ``qdd_max`` (the file itself unchanged)."""
    import dataclasses

    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import ShapedWashoutMCA

    policy = policy_file.read(path)
    return ShapedWashoutMCA(dataclasses.replace(policy, shaping=policy.shaping | {"follower_stop_deceleration_fraction": fraction}))


if __name__ == "__main__":
    raise SystemExit(main())
