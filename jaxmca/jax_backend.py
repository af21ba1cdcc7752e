"""The platform model under JAX: pytree registration and ``jax.numpy``-bound entry points.

Importing this module registers the robot and platform dataclasses as JAX pytrees (the NumPy
deployment path never imports it). The bound functions are not jitted: jit at the top (the env,
the benchmark), where the whole step or rollout is one program.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxmca import kinematics, platform
from jaxmca.robot import JointLimits, Robot


def register_dataclasses(*classes) -> None:
    """Register dataclasses as JAX pytrees; one already registered is left as it is."""
    for cls in classes:
        try:
            jax.tree_util.register_dataclass(cls)
        except ValueError:  # registered already
            pass


register_dataclasses(JointLimits, Robot, platform.PlatformConfig, platform.PlatformState, platform.StepOutput)

initial_state = functools.partial(platform.initial_state, xp=jnp)
step_jerk = functools.partial(platform.step_jerk, xp=jnp)
step_pose = functools.partial(platform.step_pose, xp=jnp)
step_joint_acc = functools.partial(platform.step_joint_acc, xp=jnp)
head_pose = functools.partial(kinematics.head_pose, xp=jnp)


def rollout_jerk(robot: Robot, config: platform.PlatformConfig, state: platform.PlatformState, actions):
    """Run ``step_jerk`` over actions (T, ..., 6) with ``lax.scan``; returns the final state and the
    stacked (state, output) of every step."""

    def body(carry, action):
        new_state, output = step_jerk(robot, config, carry, action)
        return new_state, (new_state, output)

    return jax.lax.scan(body, state, actions)
