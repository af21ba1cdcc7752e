"""The training environment: a Brax ``Env`` over the platform model and a bank of reference drives.

Each environment follows its own window of one reference drive (random drive, random start, a length
drawn from ``min_window_steps``..``window_steps``). When a window ends, ``step`` itself draws the next
window (drive, start and length from the RNG kept in the state), puts the platform back at rest (at
the neutral pose, or with probability ``perturbed_start_fraction`` at a pose up to
``perturbed_start_rad`` from it per joint, inside the cockpit envelope, so the policy learns to
recover), and reports ``done = 1`` with ``truncation = 1`` (a time limit: PPO bootstraps). A step that
takes the cockpit out of its envelope (``jaxmca.envelope``) ends the episode too, with ``truncation = 0``
(PPO does not bootstrap through it) and the ``envelope_exit`` penalty of ``RewardWeights``. So
consecutive episodes of one env see different windows; Brax's AutoResetWrapper (which would restore the
cached first state) is not used: ``wrap_for_training`` vmaps the env and keeps the episode metrics PPO logs.

Observation and reward: ``jaxmca.cueing`` (shared with the NumPy MCA); the reward terms are logged
separately as ``reward/f``, ``reward/omega``, ``reward/r``, ``reward/envelope``, ``reward/direction``.

A residual policy (``PPOConfig.residual``) trains in ``env.with_base(base)``: the platform takes
``base(obs) + action``, the base being a fixed washout (``jaxmca.warm_start.teacher_from_observation``).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import VmapWrapper

from jaxmca import cueing, vestibular
from jaxmca import envelope as envelope_model
from jaxmca import jax_backend as jb
from jaxmca.cueing import REWARD_TERMS, RewardWeights
from jaxmca.envelope import CockpitEnvelope
from jaxmca.platform import PlatformConfig, PlatformState
from jaxmca.robot import Robot, kr500


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EnvState:
    """The platform, the felt cues of the last step, and where in the reference bank this env is."""

    platform: PlatformState
    felt: object  # platform.StepOutput of the last step
    drive: jax.Array  # int32 index into the bank
    t: jax.Array  # int32 index of the reference to produce next
    window_step: jax.Array  # int32 steps taken in this window
    window_len: jax.Array  # int32 steps of this window
    rng: jax.Array
    vestibular: jax.Array  # (6, 2) the vestibular filters of felt minus reference cues (``RewardWeights.perceived``)


class Transition(NamedTuple):
    """One env step (``MotionCueingEnv.transition``)."""

    next: EnvState
    """The env state after the step, or the next window's first state if the episode ended."""
    platform: PlatformState
    """The platform after the step (also where the episode ended)."""
    felt: object
    """The step's ``platform.StepOutput``."""
    terms: dict
    """The reward terms (``cueing.reward_terms``), by name."""
    margin: jax.Array
    """The cockpit envelope's relative margin after the step (``envelope.margin``; +inf without an envelope)."""
    exited: jax.Array
    """The step took the cockpit out of its envelope."""
    truncated: jax.Array
    """The window ended (not by an exit)."""


class MotionCueingEnv(Env):
    """Brax environment: action = DRL action of ``platform.step_jerk``; obs = ``cueing.observation``."""

    def __init__(
        self,
        references: np.ndarray,
        robot: Robot | None = None,
        platform_config: PlatformConfig | None = None,
        reward_weights: RewardWeights | None = None,
        window_steps: int = 1000,
        min_window_steps: int | None = None,
        cockpit: CockpitEnvelope | None = CockpitEnvelope(),
        perturbed_start_fraction: float = 0.0,
        perturbed_start_rad: float = 0.08,
        interface_dtype=jnp.float32,
        base_policy=None,
    ):
        """``references``: (drives, T, 6) cues on the 12 ms grid (f in m/s^2, then omega in rad/s).
        ``cockpit``: the envelope whose exit ends an episode (None: only windows end episodes).
        ``interface_dtype``: of what the learner sees (observation, reward, done, metrics); the platform
        runs at JAX's default precision (float64 under ``jax_enable_x64``, as training runs it).
        ``base_policy``: obs (..., 42) -> action (..., 6) (JAX) added to every action (None: none; ``with_base``)."""
        references = np.asarray(references, dtype=np.float32)
        if references.ndim != 3 or references.shape[2] != 6:
            raise ValueError(f"references: expected shape (drives, T, 6), got {references.shape}")
        if references.shape[1] < window_steps + 1:
            raise ValueError(f"references: drives of {references.shape[1]} steps are shorter than a window of {window_steps} + 1")
        if not np.all(np.isfinite(references)):
            raise ValueError("references: contain NaN or inf")
        self.references = jnp.asarray(references)
        self.interface_dtype = interface_dtype
        self.robot = kr500() if robot is None else robot
        self.platform_config = PlatformConfig() if platform_config is None else platform_config
        self.reward_weights = RewardWeights() if reward_weights is None else reward_weights
        self.window_steps = int(window_steps)
        self.min_window_steps = self.window_steps if min_window_steps is None else int(min_window_steps)
        if not 1 <= self.min_window_steps <= self.window_steps:
            raise ValueError(f"min_window_steps: expected 1..{self.window_steps}, got {self.min_window_steps}")
        if not 0.0 <= perturbed_start_fraction <= 1.0 or perturbed_start_rad < 0.0:
            raise ValueError("perturbed_start_fraction must be in [0, 1] and perturbed_start_rad >= 0")
        self.cockpit = cockpit
        self.base_policy = base_policy
        self.perturbed_start_fraction, self.perturbed_start_rad = float(perturbed_start_fraction), float(perturbed_start_rad)
        self._rest = jb.initial_state(self.robot, self.platform_config)
        self._rest_felt = cueing.rest_output(self.robot, self._rest, jnp)
        self.head_origin_m = self._rest.head_pos_m
        self.head_rot0 = self._rest.head_rot

    def with_base(self, base_policy) -> "MotionCueingEnv":
        """This env with ``base_policy`` (obs -> action, JAX) added to every action: the env of a residual policy."""
        env = copy.copy(self)
        env.base_policy = base_policy
        return env

    def for_policy(self, policy_params) -> "MotionCueingEnv":
        """The env a policy with these parameters (Brax's policy params) acts in: this one (a shaped washout's
        carries the washout it learns, ``ShapedWashoutEnv.for_policy``)."""
        return self

    def applied_action(self, obs, action):
        """What the platform is given for the policy's ``action`` at observation ``obs`` (..., 42): the
        action, plus the base policy's if this env has one (``with_base``)."""
        return action if self.base_policy is None else action + self.base_policy(obs)

    @property
    def observation_size(self) -> int:
        return cueing.OBSERVATION_SIZE

    @property
    def action_size(self) -> int:
        return 6

    @property
    def backend(self) -> str:
        return "jax"

    def _draw_window(self, rng):
        rng, k_drive, k_start, k_len = jax.random.split(rng, 4)
        n_drives, length, _ = self.references.shape
        drive = jax.random.randint(k_drive, (), 0, n_drives)
        window_len = jax.random.randint(k_len, (), self.min_window_steps, self.window_steps + 1)
        start = jax.random.randint(k_start, (), 0, length - window_len)
        return rng, drive, start, window_len

    def _start_state(self, rng):
        """At rest at neutral, or (``perturbed_start_fraction`` of the time) at a perturbed pose."""
        k_use, k_q = jax.random.split(rng)
        offset = jax.random.uniform(k_q, (6,), minval=-self.perturbed_start_rad, maxval=self.perturbed_start_rad)
        use = jax.random.uniform(k_use) < self.perturbed_start_fraction
        q = self.robot.q_neutral_rad + jnp.where(use, offset, 0.0)
        platform = jb.initial_state(self.robot, self.platform_config, q)
        return platform, cueing.rest_output(self.robot, platform, jnp)

    def _observe(self, env_state: EnvState):
        ref = self.references[env_state.drive, env_state.t]
        return self.drive_observation(env_state.platform, env_state.felt, ref, env_state.vestibular)

    def drive_observation(self, platform, felt, ref, vestibular_state):
        """The policy's observation of one env: the platform after the last step with its ``felt`` output, the
        reference ``ref`` (6,) to produce now and the vestibular state (6, 2) of the perceived error so far
        (this env: ``cueing.observation``, 42)."""
        return cueing.observation(self.robot, self.head_origin_m, platform, felt, ref[:3], ref[3:], jnp)

    def _fresh(self, rng) -> EnvState:
        rng, drive, start, window_len = self._draw_window(rng)
        rng, k_start = jax.random.split(rng)
        platform, felt = self._start_state(k_start)
        error = _cues(felt) - self.references[drive, start].astype(felt.omega_rad_s.dtype)
        return EnvState(platform, felt, drive, start, jnp.zeros((), jnp.int32), window_len, rng, vestibular.filter_start(error, xp=jnp))

    def envelope_margin(self, platform, felt):
        """The cockpit envelope's relative margin after a step (``envelope.margin``: 1 at neutral at rest, 0 on
        the edge, negative outside; +inf without an envelope)."""
        return jnp.min(self.envelope_margins(platform, felt), axis=-1)

    def envelope_margins(self, platform, felt):
        """Each bound's relative margin after a step (..., 7), in the order of ``envelope.MARGIN_NAMES``
        (``envelope.relative_margins``; +inf without an envelope)."""
        if self.cockpit is None:
            return jnp.full(platform.q_rad.shape[:-1] + (len(envelope_model.MARGIN_NAMES),), jnp.inf, platform.q_rad.dtype)
        return envelope_model.relative_margins(self.cockpit, self.head_origin_m, self.head_rot0, platform.head_pos_m, platform.head_rot,
                                               felt.specific_force_m_s2, jnp)

    def left_envelope(self, platform, felt):
        """Whether the cockpit is outside its envelope after a step (False without an envelope)."""
        return self.envelope_margin(platform, felt) < 0.0

    def reset(self, rng: jax.Array) -> State:
        env_state = self._fresh(rng)
        zero = jnp.zeros((), self.interface_dtype)
        metrics = {f"reward/{name}": zero for name in REWARD_TERMS} | {"limited": zero, "envelope_exit": zero}
        return State(env_state, self._observe(env_state).astype(self.interface_dtype), zero, zero, metrics, {"truncation": zero})

    def transition(self, es: EnvState, action: jax.Array, end_on_exit: bool = True) -> "Transition":
        """One step of one env from ``es`` under ``action`` (6,), differentiable in both (the analytic policy
        gradient goes through it, ``jaxmca.apg``). ``end_on_exit`` False: an envelope exit is paid
        (``RewardWeights.envelope_exit``) but the episode goes on until its window ends."""
        if self.base_policy is not None:  # the base acts on the observation in the platform's precision, as deployed
            action = self.applied_action(self._observe(es), action)
        platform, felt = jb.step_jerk(self.robot, self.platform_config, es.platform, action)
        stepped, terms, margin, exited, truncated, done = self.settle(es, platform, felt, end_on_exit)
        nxt = jax.tree_util.tree_map(lambda a, b: jnp.where(done, a, b), self._fresh(es.rng), stepped)
        return Transition(nxt, platform, felt, terms, margin, exited, truncated)

    def settle(self, es: EnvState, platform, felt, end_on_exit: bool = True):
        """What follows a step from ``es`` that left the platform at ``platform`` with output ``felt``:
        (the env state after it, the reward terms, the envelope margin, exited, truncated, done), the
        episode not yet restarted (``transition`` does that where done)."""
        ref = self.references[es.drive, es.t]
        margin = self.envelope_margin(platform, felt)
        exited = margin < 0.0
        ref_before = self.references[es.drive, jnp.maximum(es.t - 1, 0)]
        perceived, vestibular_state = vestibular.perceived_step(es.vestibular, _cues(felt) - ref, xp=jnp)
        terms = cueing.reward_terms(self.reward_weights, self.head_origin_m, platform, felt, ref[:3], ref[3:], jnp, exited,
                                    previous=(es.felt, ref_before), perceived_error=perceived)
        stepped = EnvState(platform, felt, es.drive, es.t + 1, es.window_step + 1, es.window_len, es.rng, vestibular_state)
        ends = exited if end_on_exit else jnp.zeros_like(exited)
        truncated = jnp.logical_and(stepped.window_step >= es.window_len, jnp.logical_not(ends))
        return stepped, terms, margin, exited, truncated, jnp.logical_or(truncated, ends)

    def drive_start(self, dtype):
        """What ``drive_step`` carries besides the platform at a drive's start (this env: nothing)."""
        return ()

    def drive_step(self, own, platform, ref, obs, action):
        """One step of one drive in ``rollout_drives``: (what it carries, the platform, its ``StepOutput``)
        after the policy's ``action`` at observation ``obs`` for the reference ``ref`` (6,)."""
        return own, *jb.step_jerk(self.robot, self.platform_config, platform, self.applied_action(obs, action))

    def step(self, state: State, action: jax.Array) -> State:
        nxt, _, felt, terms, _, exited, truncated = self.transition(state.pipeline_state, action)
        done = jnp.logical_or(truncated, exited)
        dtype = self.interface_dtype
        metrics = {f"reward/{k}": v.astype(dtype) for k, v in terms.items()}
        metrics |= {"limited": felt.joint_limited.any().astype(dtype), "envelope_exit": exited.astype(dtype)}
        reward = sum(terms.values()).astype(dtype)
        return state.replace(
            pipeline_state=nxt, obs=self._observe(nxt).astype(dtype), reward=reward, done=done.astype(dtype), metrics=metrics,
            info={"truncation": truncated.astype(dtype)},
        )


def _cues(felt):
    """The felt cues (..., 6) of a step's output: specific force, then angular velocity."""
    return jnp.concatenate([felt.specific_force_m_s2, felt.omega_rad_s], axis=-1)


class EpisodeMetricsWrapper(Wrapper):
    """Keeps what Brax PPO reads from ``state.info``: truncation, episode_done and episode_metrics."""

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        zeros = jnp.zeros(rng.shape[:-1], state.reward.dtype)
        state.info["episode_done"] = zeros
        state.info["episode_metrics"] = {"sum_reward": zeros, "length": zeros} | {k: zeros for k in state.metrics}
        return state

    def step(self, state: State, action: jax.Array) -> State:
        prev_done = state.info["episode_done"]
        episode = state.info["episode_metrics"]
        nstate = self.env.step(state, action)
        keep = 1.0 - prev_done
        metrics = {"sum_reward": episode["sum_reward"] * keep + nstate.reward, "length": episode["length"] * keep + 1.0}
        metrics |= {k: episode[k] * keep + v for k, v in nstate.metrics.items()}
        nstate.info["episode_metrics"] = metrics
        nstate.info["episode_done"] = nstate.done
        return nstate


def wrap_for_training(env: Env, episode_length=None, action_repeat=1, randomization_fn=None) -> Env:
    """The ``wrap_env_fn`` for ``brax.training.agents.ppo.train``: vmap plus episode metrics."""
    if action_repeat != 1 or randomization_fn is not None:
        raise ValueError("MotionCueingEnv supports action_repeat=1 and no randomization_fn")
    return EpisodeMetricsWrapper(VmapWrapper(env))


def rollout_drives(env: MotionCueingEnv, policy, references):
    """Run a deterministic policy through whole drives (N, T, 6), all at once (vmap) and step by step (scan).

    ``policy(obs (N, env.observation_size)) -> actions (N, 6)`` (``env.drive_observation``), applied as the env applies them (``drive_step``). Returns felt cues (N, T, 6), joints (N, T, 6), rewards (N, T)
    and whether the cockpit was outside its envelope after each step (N, T) (the drive goes on regardless).
    """
    references = jnp.asarray(references)
    n = references.shape[0]
    broadcast = lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x))  # noqa: E731
    rest = jax.tree_util.tree_map(broadcast, (env._rest, env._rest_felt))
    start = rest + (references[:, 0], vestibular.filter_start(_cues(rest[1]) - references[:, 0], xp=jnp),
                    jax.tree_util.tree_map(broadcast, env.drive_start(references.dtype)))

    def body(carry, ref):
        platform, felt_before, ref_before, vestibular_state, own = carry
        obs = jax.vmap(env.drive_observation)(platform, felt_before, ref, vestibular_state)
        own, platform, felt = jax.vmap(env.drive_step)(own, platform, ref, obs, policy(obs))
        cues = _cues(felt)
        perceived, vestibular_state = vestibular.perceived_step(vestibular_state, cues - ref, xp=jnp)
        terms = jax.vmap(
            lambda s, o, r, o0, r0, p: cueing.reward_terms(env.reward_weights, env.head_origin_m, s, o, r[:3], r[3:], jnp, previous=(o0, r0),
                                                           perceived_error=p)
        )(platform, felt, ref, felt_before, ref_before, perceived)
        return (platform, felt, ref, vestibular_state, own), (cues, platform.q_rad, sum(terms.values()), jax.vmap(env.left_envelope)(platform, felt))

    _, outputs = jax.lax.scan(body, start, jnp.swapaxes(references, 0, 1))
    return tuple(jnp.swapaxes(x, 0, 1) for x in outputs)


def drive_scores(env: MotionCueingEnv, policy, references) -> dict:
    """A deterministic policy on each of the drives (N, T, 6), all at once: ``J`` (N,), ``returns`` (N,),
    ``exits`` (N,) (the cockpit left its envelope on the drive) and ``perceived_error`` (N,)
    (``metrics.perception``)."""
    from jaxmca import metrics

    references = jnp.asarray(references)
    felt, _, reward, outside = rollout_drives(env, policy, references)
    return {"J": metrics.objective(references, felt, jnp), "returns": jnp.sum(reward, axis=1), "exits": jnp.any(outside, axis=1),
            "perceived_error": metrics.perceived_error(references, felt, env.platform_config.dt_s, jnp)}


def objective_per_drive(env: MotionCueingEnv, policy, references):
    """A deterministic policy on each of the drives (N, T, 6), all at once: J (N,), the returns (N,), and
    whether the cockpit left its envelope on the drive (N,)."""
    scores = drive_scores(env, policy, references)
    return scores["J"], scores["returns"], scores["exits"]
