"""Training env of the shaped washout (issue 29): the network corrects the cues a classical washout is fed.

The perception-tuned classical washout (``baselines/washout_felt.json``) holds the cockpit in its envelope with
filters that remember the drive, which no memoryless network of the platform's state can reproduce
(``feedback_washout``'s note). Here the network does not replace it but shapes what it is given
(``jaxmca.shaped_mca``: ``f_ref + f_scale_m_s2 * a[:3]``, ``omega_ref + omega_scale_rad_s * a[3:]``, ``a`` the
action clipped to [-1, 1], low-passed with ``Shaping.action_smoothing``, faded out near the envelope's edge with
``Shaping.gate_full_margin``); the washout's filters run on the shaped cues and the platform follows their pose
(``platform.step_pose``) as the washout MCA's does. An action of zero is the washout exactly; its filters,
tilt-rate limit and return to neutral stay in the loop whatever the network says, and the platform model's
limits after them. ``ShapedWashoutEnv`` has ``MotionCueingEnv``'s windows, reward, envelope and whole-drive
rollout (``env.drive_scores``); it trains with ``jaxmca.apg`` (``PPOConfig.shaped_washout``). With
``PPOConfig.shaping_washout_rate`` APG learns the washout's parameters with the network (``learned_washout``).
"""

from __future__ import annotations

import copy
import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxmca import cueing, platform
from jaxmca import jax_backend as jb
from jaxmca.baselines import washout
from jaxmca.env import EnvState, MotionCueingEnv, Transition
from jaxmca.shaped_mca import Shaping, authority, observation_mask, shaped_cues, smoothed_action


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ShapedState:
    """An env state of ``MotionCueingEnv``, the washout's filters and the action that shaped the cues at the last
    step (6,) (``shaped_mca.smoothed_action``)."""

    env: EnvState
    filters: washout.WashoutState
    applied_action: jax.Array

    @property
    def platform(self):
        return self.env.platform


class ShapedWashoutEnv(MotionCueingEnv):
    """``base``'s drives, windows, reward and envelope with the platform driven by the washout ``params`` on
    cues the action shapes (module note). Each window starts the washout's filters at zero, as the washout
    MCA starts a drive. ``washout_rate``: ``learned_washout``'s rate, for ``for_policy``. For APG (``transition``)
    and whole drives (``env.rollout_drives``); not Brax PPO's ``reset`` / ``step``."""

    def __init__(self, base: MotionCueingEnv, params: washout.WashoutParams, shaping: Shaping = Shaping(), washout_rate: float = 0.0):
        if base.base_policy is not None:
            raise ValueError("ShapedWashoutEnv: expects an env without a base policy")
        washout.register_jax_pytrees()
        self.__dict__.update(copy.copy(base).__dict__)
        self.params, self.shaping, self.washout_rate = params, shaping, washout_rate
        self.coeffs = washout.coefficients(params, self.platform_config.dt_s, jnp)
        self.joint_weights = platform.follower_joint_weights(self.robot, shaping.follower_weight_power)
        self.task_weights = platform.follower_task_weights(shaping.follower_rotation_weight_m_per_rad, shaping.follower_pitch_weight_m_per_rad)
        self.stop_deceleration = platform.follower_stop_deceleration(self.robot, shaping.follower_stop_deceleration_fraction)

    def for_policy(self, policy_params) -> "ShapedWashoutEnv":
        """This env with the washout that ``policy_params`` learn (``learned_washout``; this one if they learn none)."""
        if LEARNED_WASHOUT not in policy_params:
            return self
        env = copy.copy(self)
        env.params = learned_washout(self.params, policy_params, self.washout_rate, jnp)
        env.coeffs = washout.coefficients(env.params, self.platform_config.dt_s, jnp)
        return env

    def reset(self, rng):
        raise NotImplementedError("ShapedWashoutEnv trains with APG (jaxmca.apg), not Brax PPO")

    step = reset

    def drive_start(self, dtype):
        """(the washout's filters, the applied action) at a drive's start: zero."""
        return washout.initial_state(jnp, dtype), jnp.zeros(6, dtype)

    def drive_step(self, own, platform_state, ref, obs, action):
        """One step of the shaped washout and the platform from ``own`` (the washout's filters, the action applied
        the step before): ((filters, applied action), platform state, felt)."""
        filters, applied_before = own
        share = authority(self.shaping, self.head_origin_m, self.head_rot0, platform_state, filters, jnp)
        applied = smoothed_action(self.shaping, applied_before, action.astype(ref.dtype), jnp)
        f, omega = shaped_cues(self.shaping, ref[:3], ref[3:], applied, share.astype(ref.dtype), jnp)
        filters, (offset, vel, attitude, omega_w) = washout.washout_step(self.params, self.coeffs, self.platform_config.dt_s, filters, f, omega, jnp)
        platform_state, felt = jb.step_pose(self.robot, self.platform_config, platform_state, self.head_origin_m + offset,
                                            attitude @ self.head_rot0, vel, omega_w, joint_weights=self.joint_weights,
                                            task_weights=self.task_weights, stop_deceleration_rad_s2=self.stop_deceleration)
        return (filters, applied), platform_state, felt

    def _fresh(self, rng) -> ShapedState:
        es = super()._fresh(rng)
        return ShapedState(es, *self.drive_start(es.platform.q_rad.dtype))

    def _observe(self, s: ShapedState):
        return super()._observe(s.env)

    @property
    def observation_size(self) -> int:
        return self.shaping.observation_size

    def drive_observation(self, platform, felt, ref, vestibular_state):
        """``MotionCueingEnv``'s observation, and with ``Shaping.observe_perceived`` the perceived error's
        vestibular state after it (``cueing.perceived_observation``), times ``observation_mask``, as
        ``ShapedWashoutMCA.observation``."""
        obs = super().drive_observation(platform, felt, ref, vestibular_state)
        if self.shaping.observe_perceived:
            obs = jnp.concatenate([obs, cueing.perceived_observation(vestibular_state.astype(obs.dtype), jnp)], axis=-1)
        return obs if self.shaping.observe_accelerations else obs * jnp.asarray(observation_mask(self.shaping), obs.dtype)

    def transition(self, s: ShapedState, action, end_on_exit: bool = True) -> Transition:
        """One step under ``action`` (6,), as ``MotionCueingEnv.transition``; ``next`` is a ``ShapedState``."""
        ref = self.references[s.env.drive, s.env.t].astype(s.env.platform.q_rad.dtype)  # the washout in the platform's precision
        (filters, applied), platform_state, felt = self.drive_step((s.filters, s.applied_action), s.env.platform, ref, None, action)
        stepped, terms, margin, exited, truncated, done = self.settle(s.env, platform_state, felt, end_on_exit)
        nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), self._fresh(s.env.rng), ShapedState(stepped, filters, applied))
        return Transition(nxt, platform_state, felt, terms, margin, exited, truncated)


LEARNED_WASHOUT = "washout_log_scale"
"""The entry of a shaped policy's parameters (Brax's policy params, beside flax's 'params') that holds the
washout it learns: one number per ``WashoutParams`` field (``learned_washout``)."""


def learned_washout(start: washout.WashoutParams, policy_params, rate: float, xp=np) -> washout.WashoutParams:
    """``start`` with each field times exp(``rate`` * θ), θ that field's number in ``policy_params``'
    ``LEARNED_WASHOUT`` entry (``PPOConfig.shaping_washout_rate``), in float64 where ``xp`` has it (not the network's
    float32); ``start`` if they have none. ``xp``: jnp (traced, for training) or np (for the policy file)."""
    theta = policy_params.get(LEARNED_WASHOUT)
    if theta is None:
        return start
    real = xp.asarray(0.0).dtype
    return washout.WashoutParams(**{f.name: getattr(start, f.name) * xp.exp(rate * xp.asarray(theta[f.name], real)) for f in dataclasses.fields(start)})


def initial_learned_washout(dtype) -> dict:
    """The ``LEARNED_WASHOUT`` entry of a policy that starts at its washout: every θ zero."""
    return {f.name: jnp.zeros((), dtype) for f in dataclasses.fields(washout.WashoutParams)}


def washout_params(name: str) -> washout.WashoutParams:
    """The classical washout ``PPOConfig.shaped_washout`` names (``ppo.SHAPED_WASHOUTS``)."""
    from jaxmca.baselines import tune_washout

    return {"washout_felt": lambda: tune_washout.load_tuned(tune_washout.TUNED_FELT)}[name]()


def run_parts(run_dir: str, config=None) -> tuple[washout.WashoutParams, Shaping]:
    """A shaped-washout run's (washout parameters, shaping): from its ``run_folder.SHAPED_WASHOUT``, which the
    first call with ``config`` (its ``PPOConfig``) writes from the washout file and the shaping fields, so a
    run and its export keep the washout it trained on. ``ValueError`` naming the file if it is unusable."""
    from jaxmca import run_folder
    from jaxmca.files import write_json

    path = os.path.join(run_dir, run_folder.SHAPED_WASHOUT)
    recorded = run_folder.read_json(run_dir, run_folder.SHAPED_WASHOUT)
    if recorded is None:
        if config is None:
            raise ValueError(f"{path}: missing (the run was not trained as a shaped washout)")
        recorded = {"washout": washout_params(config.shaped_washout).to_dict(),
                    "shaping": Shaping(f_scale_m_s2=config.shaping_f_scale_m_s2, omega_scale_rad_s=config.shaping_omega_scale_rad_s,
                                       observe_perceived=int(config.observe_perceived), gate_full_margin=config.shaping_gate_full_margin,
                                       gate_zero_margin=config.shaping_gate_zero_margin,
                                       gate_tilt_full_margin=config.shaping_gate_tilt_full_margin or 0.0,
                                       gate_tilt_zero_margin=config.shaping_gate_tilt_zero_margin or 0.0,
                                       gate_head_full_margin=config.shaping_gate_head_full_margin or 0.0,
                                       gate_head_zero_margin=config.shaping_gate_head_zero_margin or 0.0,
                                       follower_weight_power=config.shaping_follower_weight_power,
                                       follower_rotation_weight_m_per_rad=config.shaping_follower_rotation_weight_m_per_rad,
                                       follower_pitch_weight_m_per_rad=config.shaping_follower_pitch_weight_m_per_rad,
                                       follower_stop_deceleration_fraction=config.shaping_follower_stop_deceleration_fraction,
                                       gate_lookahead_s=config.shaping_gate_lookahead_s,
                                       action_smoothing=config.shaping_action_smoothing,
                                       observe_accelerations=int(config.shaping_observe_accelerations)).to_dict()}
        write_json(path, recorded)
    try:
        return washout.WashoutParams.from_dict(recorded["washout"]), Shaping.from_dict(recorded["shaping"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: no usable 'washout' and 'shaping' ({type(e).__name__}: {e})") from None
