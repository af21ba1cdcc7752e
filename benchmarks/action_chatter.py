"""How much a shaped-washout file's network chatters, and the wrist with it, on named drives (the deployed NumPy MCA).

Each drive from rest (supervisor off), per drive: the RMS of the network's applied action and of its change from one
step to the next, per action entry, and the lag-1 autocorrelation of that change (near -1: the action alternates
from step to step); the same for the joints' acceleration change (A1-A6); the share of steps on which the limiter
changed each joint; the perception score and each joint's RMS jerk (third difference over 12 ms cubed, rad/s^3).
``--washout-alone``: the file's network replaced by zero; ``--smoothing B``: the file run with its action low-passed
(``Shaping.action_smoothing`` B), nothing retrained.

    python benchmarks/action_chatter.py policies/kr500_shaped.npz --data bank --drives harsh_braking_0 normal_0 [--smoothing 0.8]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import shaped_drives


def lag1(x):
    """The lag-1 autocorrelation of each column of ``x`` (T, n); NaN where a column does not vary."""
    a, b = x[1:] - x[1:].mean(0), x[:-1] - x[:-1].mean(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (a * b).sum(0) / np.sqrt((a * a).sum(0) * (b * b).sum(0))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    shaped_drives.add_arguments(parser)
    parser.add_argument("--smoothing", type=float, default=None, help="run the file with this Shaping.action_smoothing")
    args = parser.parse_args(argv)

    from jaxmca import metrics
    from jaxmca.shaped_mca import ShapedWashoutMCA

    policy, logs = shaped_drives.policy_and_drives(parser, args)
    if args.smoothing is not None:
        policy = dataclasses.replace(policy, shaping=policy.shaping | {"action_smoothing": args.smoothing})
    mca = ShapedWashoutMCA(policy)
    fmt = lambda v, d=3: "[" + ", ".join(f"{x:.{d}f}" for x in v) + "]"  # noqa: E731
    for name in args.drives:
        log = logs[name]
        mca.reset()
        actions, qdd, limited, q, felt = [], [], [], [], []
        for f_ref, omega_ref in zip(log.cues[:, :3], log.cues[:, 3:]):
            command = mca.step(f_ref, omega_ref)
            actions.append(mca.applied_action)
            qdd.append(mca.state.qdd_rad_s2)
            limited.append(np.asarray(mca.felt.joint_limited))
            q.append(command.q_rad)
            felt.append(np.concatenate([command.specific_force_m_s2, command.omega_rad_s]))
        actions, qdd, q, felt = (np.array(x) for x in (actions, qdd, q, felt))
        d_action, d_qdd = np.diff(actions, axis=0), np.diff(qdd, axis=0)
        jerk = np.sqrt(np.mean(np.square(np.diff(q, 3, axis=0)), axis=0)) / policy.platform.dt_s ** 3
        print(f"{name}: perception {metrics.perceived_error(log.cues, felt):.4f}")
        print(f"  action RMS {fmt(np.sqrt(np.mean(actions ** 2, 0)))}, step change RMS {fmt(np.sqrt(np.mean(d_action ** 2, 0)), 4)}, "
              f"its lag-1 autocorrelation {fmt(lag1(d_action), 2)}")
        print(f"  joint acceleration step change RMS (rad/s^2) {fmt(np.sqrt(np.mean(d_qdd ** 2, 0)))}, its lag-1 autocorrelation "
              f"{fmt(lag1(d_qdd), 2)}; limited share {fmt(np.mean(limited, 0))}; RMS jerk (rad/s^3) {fmt(jerk, 0)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
