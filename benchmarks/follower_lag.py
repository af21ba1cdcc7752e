"""How far the platform is from the pose a shaped-washout MCA's washout suggests, drive by drive.

The washout suggests a head pose every step; ``platform.step_pose`` follows it within the joint limits and can
lag far behind and then swing past it. For each validation or bank drive (or those named), the deployed NumPy MCA
(``shaped_mca.ShapedWashoutMCA``, supervisor off) runs the drive from rest and this prints the distance between the
platform's pose and the suggested one before each step (``envelope.pose_distance``: in units of the envelope's
bounds, so 0.5 is half its tilt, yaw or head box on some axis), as its median, 90th and 99th percentile and
largest, with the drive's smallest pose margin (``envelope.pose_margin``; below 0: out of the envelope).

    python benchmarks/follower_lag.py runs/shaped_g42_s2/policy.npz --drives normal_0 slalom_1 slalom_3 [--washout-alone]
    python benchmarks/follower_lag.py runs/emalw_s0/policy.npz --data bank --drives slalom_2

``--trace START END`` prints, for the one drive named, every 10th step between: the platform's pose margin, the suggested and the platform's
roll (deg) and lateral head offset (m), the joint velocities the follower emitted (rad/s) and those that would
reach the suggestion in one step (``platform._pose_ik_velocity``, before the follower's braking and acceleration
limits): where the platform swings past the suggestion, and which joint holds the others back. ``--trace-axis pitch``:
the pitch (deg) and the longitudinal head offset (m) instead, and the joints' angles (deg) instead of their velocities:
where a joint's stop holds the tilt back (A5's on a braking's nose-down pitch, ``docs/platform.md``).

    python benchmarks/follower_lag.py policies/kr500_shaped.npz --washout-alone --drives braking_acceleration_0 --trace 1000 1300 --trace-axis pitch
"""

from __future__ import annotations

import argparse

import numpy as np


def drive_lags(mca, log) -> tuple[np.ndarray, np.ndarray]:
    """(lag (T,), pose margin (T,)) of the platform before each step of ``log`` under ``mca``, from rest."""
    from jaxmca import envelope
    from jaxmca.baselines import washout

    cockpit = envelope.CockpitEnvelope()
    mca.reset()
    lags, margins = np.empty(len(log)), np.empty(len(log))
    for t in range(len(log)):
        s = mca.state
        offset, attitude = washout.suggested_pose(mca.filters)
        lags[t] = envelope.pose_distance(cockpit, mca.head_origin_m, mca.head_rot0, s.head_pos_m, s.head_rot, mca.head_origin_m + offset,
                                         attitude @ mca.head_rot0)
        margins[t] = envelope.pose_margin(cockpit, mca.head_origin_m, mca.head_rot0, s.head_pos_m, s.head_rot)
        mca.step(log.f_m_s2[t], log.omega_rad_s[t])
    return lags, margins


def trace(mca, log, start: int, end: int, axis: str = "roll") -> None:
    """Print the pose margin, the suggestion, the platform and the follower's joint velocities every 10th step in [start, end);
    ``axis`` "pitch": the pitch and the longitudinal offset, and the joints' angles instead of the velocities."""
    from jaxmca import envelope, platform
    from jaxmca.baselines import washout
    from jaxmca.so3 import euler_zyx

    np.set_printoptions(precision=2, suppress=True, floatmode="fixed")
    angle, along = (1, 0) if axis == "pitch" else (0, 1)
    print(f"step: pose margin; {axis} suggested / platform (deg); {('lateral', 'longitudinal')[axis == 'pitch']} offset suggested / platform (m); "
          + ("joint angles (deg)" if axis == "pitch" else "joint velocities emitted | to reach the suggestion in one step (rad/s)"))
    cockpit = envelope.CockpitEnvelope()
    mca.reset()
    for t in range(min(end, len(log))):
        mca.step(log.f_m_s2[t], log.omega_rad_s[t])
        if t < start or t % 10:
            continue
        s = mca.state
        offset, attitude = washout.suggested_pose(mca.filters)
        tilt = np.degrees([euler_zyx(attitude, np)[angle], euler_zyx(mca.head_rot0.T @ s.head_rot, np)[angle]])
        margin = envelope.pose_margin(cockpit, mca.head_origin_m, mca.head_rot0, s.head_pos_m, s.head_rot)
        line = f"{t}: {margin:6.3f}; {tilt[0]:6.1f} / {tilt[1]:6.1f}; {offset[along]:5.2f} / {s.head_pos_m[along] - mca.head_origin_m[along]:5.2f}; "
        if axis == "pitch":
            print(line + f"{np.degrees(s.q_rad)}")
            continue
        one_step, _ = platform._pose_ik_velocity(mca.robot, mca.config, s, mca.head_origin_m + offset, attitude @ mca.head_rot0, np,
                                                 mca.joint_weights, mca.task_weights)
        print(line + f"{s.qd_rad_s} | {one_step}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a shaped-washout policy file")
    parser.add_argument("--data", default="validation", help="'validation' or 'bank' (the robustness bank), as validate's --data")
    parser.add_argument("--drives", nargs="*", default=None, help="drive names of that set (default: all)")
    parser.add_argument("--washout-alone", action="store_true", help="the file's washout with the network's output zero (its start)")
    parser.add_argument("--trace", nargs=2, type=int, metavar=("START", "END"), help="step by step between these steps of one drive")
    parser.add_argument("--trace-axis", choices=("roll", "pitch"), default="roll", help="the tilt --trace prints (default roll)")
    args = parser.parse_args(argv)
    if args.trace and (not args.drives or len(args.drives) != 1):
        parser.error("--trace: name one drive with --drives")

    from tqdm import tqdm

    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import ShapedWashoutMCA, washout_alone
    from jaxmca.validation.validate import load_drives

    policy = policy_file.read(args.policy)
    if policy.variant != "shaped":
        parser.error(f"{args.policy}: a {policy.variant} policy, not a shaped-washout one")
    if args.washout_alone:
        policy = washout_alone(policy)
    logs = load_drives([args.data], policy.preprocessing)
    logs = logs[:-1] if args.data == "validation" else logs  # validation's last log is comma2k19
    if args.drives:
        names = {name.removesuffix(".csv") for name in args.drives}
        unknown = names - {log.name.removesuffix(".csv") for log in logs}
        if unknown:
            parser.error(f"no {args.data} drive named {', '.join(sorted(unknown))}")
        logs = [log for log in logs if log.name.removesuffix(".csv") in names]
    mca = ShapedWashoutMCA(policy)
    if args.trace:
        trace(mca, logs[0], *args.trace, axis=args.trace_axis)
        return 0
    print("drive: platform's distance from the suggested pose, median / p90 / p99 / max; smallest pose margin")
    for log in tqdm(logs, desc="drives", leave=False):
        lags, margins = drive_lags(mca, log)
        p50, p90, p99 = np.percentile(lags, [50, 90, 99])
        tqdm.write(f"{log.name}: {p50:.3f} / {p90:.3f} / {p99:.3f} / {lags.max():.3f}; {margins.min():.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
