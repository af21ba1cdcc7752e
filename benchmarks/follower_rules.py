"""The pose follower's acceleration rule, as it is and per joint: the perception-tuned washout alone on the validation drives.

``platform.approach_velocity`` scales the change of joint velocity as one vector to the acceleration limits, so the
joint that can change its speed least (A4, 0.56 rad/s^2) sets the pace of every joint: on a slalom A1 coasts on at
0.5 rad/s while the wrist turns round (``benchmarks/follower_lag.py --trace``). This runs the washout alone
(``baselines/washout_felt.json`` through ``env.rollout_drives``, JAX, float64) on the 15 validation drives with that
rule, with each joint's change clamped to its own limit instead (this script's ``per_joint``, patched in for the
comparison only), and with the rule as it is but the follower's IK weighted by the joints' acceleration limits
(``platform.follower_joint_weights``, squared: what ``Shaping.follower_weight_power`` gives a shaped MCA), and with that
IK also weighting the orientation error over the head position (``platform.follower_task_weights``, each of
``--rotation-weights``: what ``Shaping.follower_rotation_weight_m_per_rad`` gives), and prints the mean perception
score, the drives leaving the envelope and each rule's smallest relative margin and its bound; ``--data bank``: the
45 bank drives instead.

    python benchmarks/follower_rules.py
    python benchmarks/follower_rules.py --data bank --rotation-weights 3,10
"""

from __future__ import annotations

import argparse

import numpy as np


def per_joint(robot, dt_s, qd_prev, qd_one_step, qd_target, xp=np):
    """``platform.approach_velocity`` with each joint's change clamped to its own acceleration limit."""
    from jaxmca import platform

    lim = robot.limits
    wanted = platform.closing_velocity(np.asarray(lim.qd_max_rad_s), np.asarray(lim.qdd_max_rad_s2), dt_s, qd_one_step, qd_target, xp)
    acc_step = np.asarray(lim.qdd_max_rad_s2) * dt_s
    return qd_prev + xp.clip(wanted - qd_prev, -acc_step, acc_step)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", default="validation", choices=("validation", "bank"), help="the drives (default validation)")
    parser.add_argument("--rotation-weights", default="3,10",
                        help="comma-separated IK weights on the orientation error, m/rad, each a rule with the weighted IK (default 3,10)")
    args = parser.parse_args(argv)
    try:
        rotation_weights = [float(w) for w in args.rotation_weights.split(",") if w.strip()]
    except ValueError:
        parser.error(f"--rotation-weights: expected numbers separated by commas, got {args.rotation_weights!r}")
    if any(not w > 0 for w in rotation_weights):
        parser.error("--rotation-weights: expected numbers > 0")

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import envelope, kinematics, metrics, platform
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines import tune_washout
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.robot import kr500
    from jaxmca.validation.validate import load_drives

    logs = load_drives([args.data], ReferencePreprocessing())
    logs = logs[:-1] if args.data == "validation" else logs  # the validation set's last entry is the comma2k19 segment
    longest = max(len(log) for log in logs)
    drives = np.stack([np.concatenate([log.cues, np.repeat(log.cues[-1:], longest - len(log), axis=0)]) for log in logs])
    robot, cockpit = kr500(), envelope.CockpitEnvelope()
    pos0, rot0 = kinematics.head_pose(robot, robot.q_neutral_rad)
    zero = lambda obs: jnp.zeros(obs.shape[:-1] + (6,))  # noqa: E731
    as_it_is = platform.approach_velocity
    print("rule: mean perception score; drives leaving the envelope; smallest relative margin (its bound, drive)")
    rules = {"one vector (as it is)": (as_it_is, 0.0, 1.0), "per joint": (per_joint, 0.0, 1.0),
             "one vector, the IK weighted (Shaping.follower_weight_power 2)": (as_it_is, 2.0, 1.0)}
    rules |= {f"one vector, the IK weighted, the orientation error {w:g} m/rad (Shaping.follower_rotation_weight_m_per_rad)": (as_it_is, 2.0, w)
              for w in rotation_weights}
    for name, (rule, power, rotation_weight) in rules.items():
        platform.approach_velocity = rule  # step_pose looks it up at trace time
        try:
            env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, window_steps=1), tune_washout.load_tuned(tune_washout.TUNED_FELT),
                                      sw.Shaping(follower_weight_power=power, follower_rotation_weight_m_per_rad=rotation_weight))
            felt, q, _, outside = (np.asarray(x) for x in jax.jit(lambda r, e=env: rollout_drives(e, zero, r))(jnp.asarray(drives)))
        finally:
            platform.approach_velocity = as_it_is
        pos, rot = kinematics.head_pose(robot, q)
        relative = envelope.relative_margins(cockpit, pos0, rot0, pos, rot, felt[..., :3])
        lows = [relative[i, : len(log)].min(axis=0) for i, log in enumerate(logs)]
        worst = int(np.argmin([low.min() for low in lows]))
        perception = np.mean([metrics.perceived_error(log.cues, felt[i, : len(log)]) for i, log in enumerate(logs)])
        exits = [log.name for i, log in enumerate(logs) if outside[i, : len(log)].any()]
        bound = envelope.MARGIN_NAMES[int(np.argmin(lows[worst]))]
        print(f"{name}: {perception:.4f}; {len(exits)} ({', '.join(exits) or 'none'}); {lows[worst].min():.3f} ({bound}, {logs[worst].name})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
