"""Platform demo: drive the NumPy platform model through a scripted 20 s run and plot it.

    python -m jaxmca.demo --out runs/demo

Phases, one per entry point of the model: (1) a surge sway and a slow pitch tilt fed as head poses
(how classical washout drives it), (2) saturated random DRL actions (jerk, angular acceleration),
(3) NaN actions (the platform brakes and holds), (4) a return to the neutral joints by joint
accelerations from a PD law (how NMPC drives it). Writes ``platform_demo.png`` (joints
against their limits, felt cues) and prints a summary. Uses the deployment path (NumPy only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from jaxmca import platform as P
from jaxmca import so3, tools
from jaxmca.files import write_json
from jaxmca.robot import DEG, kr500


def scripted_run(seed: int = 0):
    """Run the four phases; return a dict of arrays over time (T, ...) and the step times (s)."""
    robot, config = kr500(), P.PlatformConfig()
    rng = np.random.default_rng(seed)
    dt = config.dt_s
    state = P.initial_state(robot, config)
    neutral_pos, neutral_rot = state.head_pos_m, state.head_rot
    log = {k: [] for k in ("t_s", "q_rad", "qd_rad_s", "qdd_rad_s2", "f_m_s2", "omega_rad_s", "limited", "rejected")}
    step_times = []

    def record(t, out):
        for key, value in (
            ("t_s", t),
            ("q_rad", state.q_rad),
            ("qd_rad_s", state.qd_rad_s),
            ("qdd_rad_s2", state.qdd_rad_s2),
            ("f_m_s2", out.specific_force_m_s2),
            ("omega_rad_s", out.omega_rad_s),
            ("limited", out.joint_limited.any()),
            ("rejected", out.input_rejected),
        ):
            log[key].append(value)

    def timed(step, *args):
        t0 = time.perf_counter()
        result = step(robot, config, *args)
        step_times.append(time.perf_counter() - t0)
        return result

    t = 0.0
    for _ in range(int(8.0 / dt)):  # (1) poses: surge +-0.25 m at 0.25 Hz, pitch tilt up to 6 deg
        t += dt
        ramp = min(t / 2.0, 1.0) ** 2 * (3 - 2 * min(t / 2.0, 1.0))  # smoothstep fade-in
        pos = neutral_pos + ramp * np.array([0.25 * np.sin(2 * np.pi * 0.25 * t), 0.0, 0.0])
        rot = so3.exp_map(np.array([0.0, ramp * 6.0 * DEG * np.sin(2 * np.pi * 0.1 * t), 0.0]), np) @ neutral_rot
        state, out = timed(P.step_pose, state, pos, rot)
        record(t, out)
    actions = np.repeat(np.where(rng.random((30, 6)) < 0.5, -1.0, 1.0), int(0.2 / dt), axis=0)
    for action in actions:  # (2) saturated random actions
        t += dt
        state, out = timed(P.step_jerk, state, action)
        record(t, out)
    for _ in range(int(2.0 / dt)):  # (3) NaN actions: brake and hold
        t += dt
        state, out = timed(P.step_jerk, state, np.full(6, np.nan))
        record(t, out)
    for _ in range(int(6.0 / dt)):  # (4) joint accelerations: PD to the neutral joints (poles at -2 rad/s)
        t += dt
        qdd = -4.0 * (state.q_rad - robot.q_neutral_rad) - 4.0 * state.qd_rad_s
        state, out = timed(P.step_joint_acc, state, qdd)
        record(t, out)
    return robot, {k: np.asarray(v) for k, v in log.items()}, np.asarray(step_times)


def plot(robot, log, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lim = robot.limits
    mid, half = (lim.q_max_rad + lim.q_min_rad) / 2, (lim.q_max_rad - lim.q_min_rad) / 2
    rows = [
        ("q (fraction of range)", (log["q_rad"] - mid) / half),
        ("qdot / qdot_max", log["qd_rad_s"] / lim.qd_max_rad_s),
        ("qddot / qddot_max", log["qdd_rad_s2"] / lim.qdd_max_rad_s2),
        ("f^C (m/s^2)", log["f_m_s2"]),
        ("omega^C (deg/s)", log["omega_rad_s"] / DEG),
    ]
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 12), sharex=True)
    t = log["t_s"]
    for ax, (label, values) in zip(axes, rows):
        names = ["x", "y", "z"] if values.shape[1] == 3 else [f"A{i + 1}" for i in range(6)]
        for j, name in enumerate(names):
            ax.plot(t, values[:, j], lw=1, label=name)
        if values.shape[1] == 6:
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
            ax.axhline(-1.0, color="k", ls="--", lw=0.8)
            ax.set_ylim(-1.15, 1.15)
        ax.set_ylabel(label)
        ax.legend(loc="upper right", ncol=6, fontsize=7)
        for t0 in (8.0, 8.0 + 6.0, 16.0):
            ax.axvline(t0, color="grey", lw=0.6)
    axes[0].set_title("KR 500 platform model: head poses | saturated random actions | NaN (brake, hold) | joint PD")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def limit_ratios(robot, log):
    """Largest |q - mid| / half-range, |qdot| / qdot_max, |qddot| / qddot_max over the run (<= 1: inside)."""
    lim = robot.limits
    mid, half = (lim.q_max_rad + lim.q_min_rad) / 2, (lim.q_max_rad - lim.q_min_rad) / 2
    return {
        "q": float(np.max(np.abs(log["q_rad"] - mid) / half)),
        "qdot": float(np.max(np.abs(log["qd_rad_s"]) / lim.qd_max_rad_s)),
        "qddot": float(np.max(np.abs(log["qdd_rad_s2"]) / lim.qdd_max_rad_s2)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.demo"))
    parser.add_argument("--out", default="runs/demo", help="output folder (created)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random-action phase")
    args = parser.parse_args(argv)
    robot, log, step_times = scripted_run(args.seed)
    os.makedirs(args.out, exist_ok=True)
    png = os.path.join(args.out, "platform_demo.png")
    plot(robot, log, png)
    summary = {
        "steps": int(len(log["t_s"])),
        "duration_s": float(log["t_s"][-1]),
        "max_limit_ratio": limit_ratios(robot, log),
        "steps_limited": int(log["limited"].sum()),
        "steps_input_rejected": int(log["rejected"].sum()),
        "numpy_step_us_median": float(np.median(step_times) * 1e6),
        "plot": png,
    }
    write_json(os.path.join(args.out, "summary.json"), summary)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
