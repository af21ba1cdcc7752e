"""The cockpit envelope's smallest margin per bound on named drives, through the deployed NumPy MCA of a policy file.

Each drive from rest (``run_drive``, supervisor off), then for each bound of ``envelope.MARGIN_NAMES`` its smallest
relative margin over the drive (1 at neutral, 0 on the edge, negative outside), the step where the smallest of
all falls and the perception score: which bound a drive that leaves (or nearly leaves) the envelope gives way on, as deployed, beside the JAX
rollout's verdict (``benchmarks/shaped_washout_eval.py``).

    python benchmarks/drive_margins.py runs/tb30_s2/policy.npz --data bank --drives harsh_braking_0 mixed_1
    python benchmarks/drive_margins.py runs/gtp3om2_s1/policy.npz --data bank --drives lane_change_2 --follower-stop-fraction 0.3
"""

from __future__ import annotations

import argparse
import os

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", help="a policy file (any variant: jaxmca.shaped_mca.load_mca)")
    parser.add_argument("--data", default="validation", help="'validation', 'bank' or a folder of CSV logs, as validate's --data")
    parser.add_argument("--drives", nargs="+", required=True, help="drive names of that set (without .csv)")
    parser.add_argument("--follower-stop-fraction", type=float, default=None,
                        help="a shaped-washout file's follower braking towards the joint limits set to this fraction of qdd_max "
                             "(Shaping.follower_stop_deceleration_fraction; default: the file's)")
    args = parser.parse_args(argv)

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
    print("| drive | " + " | ".join(envelope.MARGIN_NAMES) + " | smallest at step | perception score |")
    print("|---" * (len(envelope.MARGIN_NAMES) + 3) + "|")
    for name in args.drives:
        log = logs[name]
        q, felt = mca.run_drive(log.cues[:, :3], log.cues[:, 3:])
        pos, rot = kinematics.head_pose(mca.robot, q)
        m = envelope.relative_margins(cockpit, pos0, rot0, pos, rot, felt[:, :3])
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in m.min(axis=0)) + f" | {int(np.argmin(m.min(axis=1)))} | "
              f"{metrics.perceived_error(log.cues, felt):.3f} |")
    return 0


def with_stop_fraction(path: str, fraction: float):
    """The NumPy MCA of the shaped-washout file at ``path`` with its follower's braking towards the joint limits at
    ``fraction`` of ``qdd_max`` (the file itself unchanged)."""
    import dataclasses
    import tempfile

    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import load_mca

    policy = policy_file.read(path)
    with tempfile.TemporaryDirectory() as folder:
        changed = os.path.join(folder, "policy.npz")
        policy_file.write(changed, dataclasses.replace(policy, shaping=policy.shaping | {"follower_stop_deceleration_fraction": fraction}))
        return load_mca(changed)


if __name__ == "__main__":
    raise SystemExit(main())
