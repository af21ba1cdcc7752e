"""How left-right symmetric a policy is, and how closely it follows the warm start's teacher, per validation drive.

    python benchmarks/mirror_symmetry.py policies/kr500.npz [runs/x/policy.npz ...]

The teacher (the tuned feedback washout) drives each of the 15 validation drives from rest in the
training env's platform model (float64); at the states it reaches, each policy file's deterministic
action is compared with the teacher's, per action entry (jerk x y z, angular acceleration x y z in C):
the correlation over the drive, and the policy's asymmetry: the mean of |pi(o) - S pi(M o)| / 2 (M, S:
the mirror image of an observation and of an action, ``cueing.mirror_signs``) in units of the teacher's
own action std on that drive. The teacher is exactly symmetric (its asymmetry is printed: rounding);
a policy whose asymmetry on a straight-line drive is of the order of the teacher's lateral actions
renders roll and yaw the reference does not have.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from teacher_quality import ROOT  # noqa: E402

ENTRIES = ("jerk_x", "jerk_y", "jerk_z", "ang_acc_x", "ang_acc_y", "ang_acc_z")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policies", nargs="+", help="policy files (.npz) written by python -m jaxmca.export")
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from jaxmca import ppo, warm_start
    from jaxmca.deploy.policy_file import read
    from jaxmca.env import MotionCueingEnv
    from jaxmca.reference.datasets import VALIDATION_NAMES, _stacked, simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    refs = _stacked([ReferencePreprocessing().apply(log) for log in simulate_split("validation", 0)])
    env = MotionCueingEnv(refs, window_steps=300)
    teacher = warm_start.load_teacher()
    demo = warm_start.demonstrations(env, teacher, refs)
    obs, taught = demo.observations.reshape(-1, env.observation_size), demo.actions
    obs_signs, action_signs = ppo.mirror_signs(env.robot)
    teacher_image = np.asarray(jax.jit(warm_start.teacher_from_observation(env, teacher))(jnp.asarray(obs * obs_signs)))
    print(f"teacher: largest |a(o) - S a(M o)| {np.abs(teacher_image.reshape(taught.shape) * action_signs - taught).max():.1e}")
    for path in args.policies:
        policy = read(path)
        acted = np.asarray(policy.action(obs)).reshape(taught.shape)
        image = np.asarray(policy.action(obs * obs_signs)).reshape(taught.shape) * action_signs
        print(f"\n{os.path.relpath(path, ROOT)} (mirror-symmetric network: {policy.mirror is not None})")
        print("| drive | correlation with the teacher's action: " + " ".join(ENTRIES) + " | asymmetry / teacher's std: " + " ".join(ENTRIES) + " |")
        print("|---|---|---|")
        for i, name in enumerate(VALIDATION_NAMES):
            corr = [np.corrcoef(acted[i, :, k], taught[i, :, k])[0, 1] for k in range(env.action_size)]
            asym = np.abs(acted[i] - image[i]).mean(axis=0) / 2 / taught[i].std(axis=0)
            print(f"| {name} | {' '.join(f'{c:.2f}' for c in corr)} | {' '.join(f'{a:.2f}' for a in asym)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
