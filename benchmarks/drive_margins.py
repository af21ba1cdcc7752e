"""The cockpit envelope's smallest margin per bound on named drives, through the deployed NumPy MCA of a policy file.

Each drive from rest (``run_drive``, supervisor off), then for each bound of ``envelope.MARGIN_NAMES`` its smallest
relative margin over the drive (1 at neutral, 0 on the edge, negative outside) and the step where the smallest of
all falls: which bound a drive that leaves (or nearly leaves) the envelope gives way on, as deployed, beside the JAX
rollout's verdict (``benchmarks/shaped_washout_eval.py``).

    python benchmarks/drive_margins.py runs/tb30_s2/policy.npz --data bank --drives harsh_braking_0 mixed_1
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", help="a policy file (any variant: jaxmca.shaped_mca.load_mca)")
    parser.add_argument("--data", default="validation", help="'validation', 'bank' or a folder of CSV logs, as validate's --data")
    parser.add_argument("--drives", nargs="+", required=True, help="drive names of that set (without .csv)")
    args = parser.parse_args(argv)

    from jaxmca import envelope, kinematics
    from jaxmca.shaped_mca import load_mca
    from jaxmca.validation.validate import load_drives

    mca = load_mca(args.policy)
    logs = {log.name.removesuffix(".csv"): log for log in load_drives([args.data], mca.preprocessing)}
    missing = [n for n in args.drives if n not in logs]
    if missing:
        parser.error(f"--drives: not in {args.data}: {', '.join(missing)}")
    cockpit = envelope.CockpitEnvelope()
    pos0, rot0 = kinematics.head_pose(mca.robot, mca.robot.q_neutral_rad)
    print("| drive | " + " | ".join(envelope.MARGIN_NAMES) + " | smallest at step |")
    print("|---" * (len(envelope.MARGIN_NAMES) + 2) + "|")
    for name in args.drives:
        log = logs[name]
        q, felt = mca.run_drive(log.cues[:, :3], log.cues[:, 3:])
        pos, rot = kinematics.head_pose(mca.robot, q)
        m = envelope.relative_margins(cockpit, pos0, rot0, pos, rot, felt[:, :3])
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in m.min(axis=0)) + f" | {int(np.argmin(m.min(axis=1)))} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
