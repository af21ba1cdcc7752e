"""Where the JAX rollout and the deployed NumPy MCA of a shaped-washout file part on named drives.

Each drive from rest twice: the JAX rollout ``benchmarks/shaped_washout_eval.py`` scores with (``env.rollout_drives``,
float64) and the NumPy MCA ``validate`` deploys (``ShapedWashoutMCA.run_drive``, supervisor off). Per drive: the first
step where their joints differ by more than each tolerance, the largest difference, and each one's smallest envelope
margin (``envelope.margin``) and the step it falls on; with ``--trace A B`` the two side by side over steps A..B.

    python benchmarks/jax_numpy_parting.py runs/tb30_s2/policy.npz --data bank --drives harsh_braking_0
"""

from __future__ import annotations

import argparse

import numpy as np
import shaped_drives

TOLERANCES_RAD = (1e-12, 1e-9, 1e-6, 1e-3, 1e-1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    shaped_drives.add_arguments(parser)
    parser.add_argument("--trace", nargs=2, type=int, metavar=("FIRST", "LAST"), help="print both side by side over these steps")
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import envelope, kinematics
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines.washout import WashoutParams
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.shaped_mca import ShapedWashoutMCA

    policy, logs = shaped_drives.policy_and_drives(parser, args)
    rest = np.tile(np.concatenate([[0.0, 0.0, 9.81], np.zeros(3)]), (1, 2, 1))
    env = sw.ShapedWashoutEnv(MotionCueingEnv(rest, robot=policy.robot, platform_config=policy.platform, window_steps=1),
                              WashoutParams.from_dict(policy.washout), sw.Shaping.from_dict(policy.shaping))
    rollout = jax.jit(lambda r: rollout_drives(env, lambda obs: policy.action(obs, jnp), r)[:2])
    mca = ShapedWashoutMCA(policy)
    cockpit = envelope.CockpitEnvelope()
    pos0, rot0 = kinematics.head_pose(policy.robot, policy.robot.q_neutral_rad)

    def margins(q, felt):
        pos, rot = kinematics.head_pose(policy.robot, q)
        return envelope.margin(cockpit, pos0, rot0, pos, rot, felt[:, :3])

    print("| drive | steps | " + " | ".join(f"first step > {t:g} rad" for t in TOLERANCES_RAD)
          + " | largest joint difference (rad) | JAX: smallest margin (step) | NumPy: smallest margin (step) |")
    print("|---" * (len(TOLERANCES_RAD) + 5) + "|")
    for name in args.drives:
        log = logs[name]
        felt_jax, q_jax = (np.asarray(x)[0] for x in rollout(jnp.asarray(log.cues[None])))
        q_np, felt_np = mca.run_drive(log.cues[:, :3], log.cues[:, 3:])
        diff = np.abs(q_jax - q_np).max(axis=1)
        first = [np.flatnonzero(diff > t) for t in TOLERANCES_RAD]
        m_jax, m_np = margins(q_jax, felt_jax), margins(q_np, felt_np)
        print(f"| {name} | {len(log)} | " + " | ".join(str(int(f[0])) if f.size else "-" for f in first)
              + f" | {diff.max():.3g} | {m_jax.min():.3f} ({int(np.argmin(m_jax))}) | {m_np.min():.3f} ({int(np.argmin(m_np))}) |")
        if args.trace:
            a, b = args.trace
            print("step | joint difference (rad) | JAX margin | NumPy margin | JAX f_z | NumPy f_z")
            for t in range(max(a, 0), min(b, len(log) - 1) + 1):
                print(f"{t} | {diff[t]:.3g} | {m_jax[t]:.4f} | {m_np[t]:.4f} | {felt_jax[t, 2]:.4f} | {felt_np[t, 2]:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
