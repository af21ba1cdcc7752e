"""Where two residual policies part on a drive, and what their networks add to the base washout there.

    python benchmarks/residual_trace.py runs/apg_res/selected.npz runs/apg_res/broken.npz
    python benchmarks/residual_trace.py A.npz B.npz --seed 0 --before 500 --after 300 --every 50

Runs both policies (NumPy MCA, supervisor off) through the test drive of the generated split ``--seed`` from
rest, each step's action split into the base washout's (``feedback_washout.action_from_observation``) and
the network's, and prints: the first step at which the two policies' joints differ by more than ``--part-deg``;
around it, per ``--every`` steps, the reference, each policy's joints (offset from neutral, deg) and the two
parts of its angular acceleration about pitch (C's y, per unit of the action scale); and, for each policy,
the closest any joint came to its position limit before that step and the joint.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from jaxmca import cueing
from jaxmca.baselines.feedback_washout import action_from_observation
from jaxmca.deploy import NumpyMCA
from jaxmca.reference import datasets

PITCH = 4
"""The action entry of the angular acceleration about C's y axis (pitch)."""


def trace(path: str, refs: np.ndarray) -> dict:
    """Per step of ``refs`` (T, 6): the joints (T, 6) rad, the network's part and the base's part of the action (T, 6)."""
    mca = NumpyMCA.load(path, backend="numpy")
    policy = mca.policy
    if policy.base is None:
        raise SystemExit(f"{path}: not a residual policy (no base washout)")
    mca.reset()
    q, network, base = [], [], []
    for f_ref, omega_ref in zip(refs[:, :3], refs[:, 3:]):
        carry = mca.carry
        obs = cueing.observation(mca.robot, mca.head_origin_m, carry.state, carry.felt, f_ref, omega_ref)
        action = policy.action(obs)
        base.append(action_from_observation(policy.base, policy.robot, policy.platform, obs))
        network.append(action - base[-1])
        q.append(mca.step_with_action(action, f_ref, omega_ref).q_rad)
    return {"q": np.array(q), "network": np.array(network), "base": np.array(base), "robot": mca.robot}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("first", help="a residual policy file (.npz)")
    parser.add_argument("second", help="another one on the same base")
    parser.add_argument("--seed", type=int, default=0, help="the generated split whose test drive is run (default 0)")
    parser.add_argument("--part-deg", type=float, default=5.0, help="joint difference that counts as parting (default 5 deg)")
    parser.add_argument("--before", type=int, default=500, help="steps shown before the parting (default 500)")
    parser.add_argument("--after", type=int, default=300, help="steps shown after it (default 300)")
    parser.add_argument("--every", type=int, default=50, help="one row per this many steps (default 50)")
    args = parser.parse_args(argv)
    _, test = datasets.split_arrays(None, args.seed)
    refs = test[0].astype(np.float64)
    a, b = trace(args.first, refs), trace(args.second, refs)
    robot = a["robot"]
    apart = np.degrees(np.abs(a["q"] - b["q"]).max(axis=1)) > args.part_deg
    if not apart.any():
        print(f"the two policies' joints stay within {args.part_deg} deg of each other over the drive")
        return 0
    k = int(np.argmax(apart))
    print(f"they part at step {k} ({k * 0.012:.2f} s)\n")
    print("| step | f_ref x (m/s^2) | first: joints - neutral (deg) | network / base pitch | second: joints - neutral (deg) | network / base pitch |")
    print("|---|---|---|---|---|---|")
    for i in range(max(k - args.before, 0), min(k + args.after, len(refs)), args.every):
        row = [f"{i}", f"{refs[i, 0]:.1f}"]
        for t in (a, b):
            row += [" ".join(f"{v:.1f}" for v in np.degrees(t["q"][i] - robot.q_neutral_rad)), f"{t['network'][i, PITCH]:+.3f} / {t['base'][i, PITCH]:+.3f}"]
        print("| " + " | ".join(row) + " |")
    lim = robot.limits
    for name, t in (("first", a), ("second", b)):
        room = np.minimum(t["q"][:k] - lim.q_min_rad, lim.q_max_rad - t["q"][:k])
        joint = int(np.argmin(room.min(axis=0)))
        print(f"\n{name}: closest to a position limit before step {k}: A{joint + 1}, {np.degrees(room[:, joint].min()):.2f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
