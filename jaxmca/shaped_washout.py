"""A learned input shaping of the classical washout (issue 29): the network corrects the cues a washout is fed.

The perception-tuned classical washout (``baselines/washout_felt.json``) holds the cockpit in its envelope with
filters that remember the drive, which no memoryless network of the platform's state can reproduce
(``feedback_washout``'s note). Here the network does not replace it but shapes what it is given: each 12 ms step

    f_shaped = f_ref + f_scale_m_s2 * a[:3],   omega_shaped = omega_ref + omega_scale_rad_s * a[3:]

with ``a`` (6,) the network's action clipped to [-1, 1] for the DRL observation (``cueing.observation``), then the
washout's filters run on the shaped cues and the platform follows their pose (``platform.step_pose``) as the
washout MCA's does. An action of zero is the washout exactly; the washout's filters, tilt-rate limit and
return to neutral stay in the loop whatever the network says, and the platform model's limits after them.

Training runs in ``ShapedWashoutEnv``, an env with ``MotionCueingEnv``'s interface for ``jaxmca.apg``; the
whole-drive rollout is ``drive_scores``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxmca import cueing, metrics
from jaxmca import jax_backend as jb
from jaxmca.baselines import washout
from jaxmca.env import EnvState, MotionCueingEnv, Transition


@dataclasses.dataclass(frozen=True)
class Shaping:
    """The network's authority over the washout's input: its action times these (a in [-1, 1])."""

    f_scale_m_s2: float = 3.0
    """Added to each axis of the reference specific force (C frame), m/s^2, at |a| = 1."""
    omega_scale_rad_s: float = 0.3
    """Added to each axis of the reference angular velocity (C frame), rad/s, at |a| = 1."""


def shaped_cues(shaping: Shaping, f_ref, omega_ref, action, xp=np):
    """(f, omega) fed to the washout for the network's ``action`` (..., 6), clipped to [-1, 1] (NaN: 0)."""
    a = xp.clip(xp.where(xp.isnan(action), 0.0, action), -1.0, 1.0)
    return f_ref + shaping.f_scale_m_s2 * a[..., :3], omega_ref + shaping.omega_scale_rad_s * a[..., 3:]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ShapedState:
    """An env state of ``MotionCueingEnv`` and the washout's filters."""

    env: EnvState
    filters: washout.WashoutState

    @property
    def platform(self):
        return self.env.platform


class ShapedWashoutEnv:
    """``MotionCueingEnv`` (its drives, windows, reward and envelope) with the platform driven by the washout
    ``params`` on cues the action shapes (module note). Each window starts the washout's filters at zero, as
    the washout MCA starts a drive."""

    def __init__(self, base: MotionCueingEnv, params: washout.WashoutParams, shaping: Shaping = Shaping()):
        if base.base_policy is not None:
            raise ValueError("ShapedWashoutEnv: expects an env without a base policy")
        washout.register_jax_pytrees()
        self.base, self.params, self.shaping = base, params, shaping
        self.robot, self.platform_config, self.reward_weights = base.robot, base.platform_config, base.reward_weights
        self.observation_size, self.action_size = base.observation_size, base.action_size
        self.coeffs = washout.coefficients(params, base.platform_config.dt_s, jnp)

    def _filters(self, like):
        return washout.initial_state(jnp, like.dtype)

    def _fresh(self, rng) -> ShapedState:
        es = self.base._fresh(rng)
        return ShapedState(es, self._filters(es.platform.q_rad))

    def _observe(self, s: ShapedState):
        return self.base._observe(s.env)

    def step_platform(self, filters, platform_state, f_ref, omega_ref, action):
        """One step of the shaped washout and the platform: (filters, platform state, felt)."""
        f, omega = shaped_cues(self.shaping, f_ref, omega_ref, action, jnp)
        filters, (offset, vel, attitude, omega_w) = washout.washout_step(self.params, self.coeffs, self.platform_config.dt_s, filters, f, omega, jnp)
        platform_state, felt = jb.step_pose(self.robot, self.platform_config, platform_state, self.base.head_origin_m + offset,
                                            attitude @ self.base.head_rot0, vel, omega_w)
        return filters, platform_state, felt

    def transition(self, s: ShapedState, action, end_on_exit: bool = True) -> Transition:
        """One step under ``action`` (6,), as ``MotionCueingEnv.transition``; ``next`` is a ``ShapedState``."""
        ref = self.base.references[s.env.drive, s.env.t].astype(s.env.platform.q_rad.dtype)  # the washout in the platform's precision
        filters, platform_state, felt = self.step_platform(s.filters, s.env.platform, ref[:3], ref[3:], action.astype(ref.dtype))
        stepped, terms, margin, exited, truncated, done = self.base.settle(s.env, platform_state, felt, end_on_exit)
        nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), self._fresh(s.env.rng), ShapedState(stepped, filters))
        return Transition(nxt, platform_state, felt, terms, margin, exited, truncated)


def rollout_drives(env: ShapedWashoutEnv, policy, references):
    """The shaped washout under ``policy(obs (N, 42)) -> actions (N, 6)`` through whole drives (N, T, 6) from
    rest: felt cues (N, T, 6) and whether the cockpit was outside its envelope after each step (N, T)."""
    base = env.base
    references = jnp.asarray(references)
    n = references.shape[0]
    broadcast = lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x))  # noqa: E731
    platform_state, felt = jax.tree_util.tree_map(broadcast, (base._rest, base._rest_felt))
    filters = jax.tree_util.tree_map(broadcast, env._filters(references))

    def body(carry, ref):
        filters, platform_state, felt = carry
        obs = jax.vmap(lambda p, o, r: cueing.observation(base.robot, base.head_origin_m, p, o, r[:3], r[3:], jnp))(platform_state, felt, ref)
        action = policy(obs).astype(ref.dtype)
        filters, platform_state, felt = jax.vmap(lambda w, p, r, a: env.step_platform(w, p, r[:3], r[3:], a))(filters, platform_state, ref, action)
        cues = jnp.concatenate([felt.specific_force_m_s2, felt.omega_rad_s], axis=-1)
        return (filters, platform_state, felt), (cues, jax.vmap(base.left_envelope)(platform_state, felt))

    _, (felt, outside) = jax.lax.scan(body, (filters, platform_state, felt), jnp.swapaxes(references, 0, 1))
    return jnp.swapaxes(felt, 0, 1), jnp.swapaxes(outside, 0, 1)


def drive_scores(env: ShapedWashoutEnv, policy, references) -> dict:
    """``env.drive_scores`` for the shaped washout: ``J``, ``exits`` and ``perceived_error`` per drive (N,)."""
    references = jnp.asarray(references)
    felt, outside = rollout_drives(env, policy, references)
    return {"J": metrics.objective(references, felt, jnp), "exits": jnp.any(outside, axis=1),
            "perceived_error": metrics.perceived_error(references, felt, env.platform_config.dt_s, jnp)}

