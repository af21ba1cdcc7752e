"""A warm start for PPO: behaviour cloning of a washout into the policy.

From scratch, PPO spends most of its budget with a policy that drifts into the joint limits. A washout
needs only small actions, so the policy can represent one; this module gives PPO a washout to start
from. The teacher is the feedback washout (``baselines.feedback_washout``), a washout written as state
feedback on the policy's own observation: the classical washout's filter states are not observable to a
memoryless policy, and its clone drifted (worse than zero motion, see the issue notes).

1. ``tune_teacher``: the feedback washout's gains by bounded Powell on J over the whole training drives
   (the policy's env, ``step_jerk``, float32), from ``FeedbackWashoutParams()``; ``python -m
   jaxmca.warm_start`` writes the shipped result.
2. ``demonstrations``: the teacher drives the platform over the training drives; at every step the
   observation, the teacher's action and the env's reward are recorded. The platform takes the action
   plus Gaussian noise (noise injection, as in DART): the demonstrations then visit states off the
   teacher's path, from which it returns.
3. ``clone``: the observation normaliser is set from the demonstrations, the policy's mean is fitted to
   the actions (mean squared error, Adam), and the value network to the demonstrations' discounted
   returns (scaled as Brax PPO scales rewards), so the first PPO updates see sensible advantages.
4. DAgger rounds (``PPOConfig.warm_start_dagger_rounds``): the clone drives, the teacher labels the
   states it reaches, and the fit goes on over all demonstrations so far.

The result is Brax PPO params ``(normaliser, policy, value)`` for ``ppo.train(restore_params=...)``.
PPO stays the trainer: it improves the cloned washout on the env's reward.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxmca import cueing, metrics, ppo, tools, vestibular
from jaxmca import jax_backend as jb
from jaxmca.baselines import feedback_washout
from jaxmca.baselines.feedback_washout import FeedbackWashoutParams
from jaxmca.env import objective_per_drive
from jaxmca.ppo import PPOConfig
from jaxmca.records import load_params

TEACHER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "baselines", "feedback_washout_tuned.json")
"""The shipped tuned teacher (``python -m jaxmca.warm_start`` writes it)."""

ACTION_STD_FLOOR = 1e-4
"""Smallest per-entry action std the standardised cloning loss divides by (an entry the teacher never
moves is not blown up)."""

NORMALISER_WEIGHT = 1e9
"""Samples the demonstrations' observation statistics count for when PPO starts: Brax PPO keeps
updating its running normaliser, and this keeps it on the statistics the clone was fitted with. (It did
not keep PPO from losing the clone: test J 3.36 -> 38.5 after 1 M steps at the true count, 36.6 with
this weight; docs/training.md.)"""

TEACHER_BOUNDS = {
    "k_f_x": (0.0, 1.0),
    "k_f_y": (0.0, 1.0),
    "k_f_z": (0.0, 1.0),
    "acc_rate_1_s": (1.0, 30.0),
    "vel_gain_1_s2": (5.0, 80.0),
    "pos_gain_1_s3": (10.0, 120.0),
    "k_tilt_pitch": (0.0, 1.0),
    "k_tilt_roll": (0.0, 1.0),
    "tilt_gain_1_s": (0.2, 10.0),
    "tilt_rate_max_rad_s": (0.01, 0.2),
    "k_omega_roll": (0.0, 1.0),
    "k_omega_pitch": (0.0, 1.0),
    "k_omega_yaw": (0.0, 0.5),
    "yaw_return_1_s": (0.01, 3.0),
    "yaw_return_cubic_1_s_rad2": (0.0, 30.0),
    "omega_rate_1_s": (1.0, 40.0),
    "tilt_max_rad": (0.05, 0.45),
    "jerk_max_m_s3": (0.5, 10.0),
    "ang_acc_max_rad_s2": (0.01, 0.3),
}
"""Powell's box for the teacher's gains (units as in ``FeedbackWashoutParams``)."""


@dataclasses.dataclass(frozen=True)
class TeacherTuning:
    """What ``tune_teacher`` minimises: the mean J over the training drives, plus penalties that keep the
    teacher safe on drives harsher than those (the bank's are, and it is never tuned on).

    A teacher that drives a joint into its limiter loses the cockpit: the arm no longer follows its
    commands and the feedback winds up (measured on the bank: the first teacher's A4 hit its 0.56 rad/s^2
    limit 4-5 s before the cockpit turned over, on 8 of 45 drives)."""

    exit_penalty: float = 10.0
    """Added per unit fraction of drives on which the cockpit leaves its envelope (J units)."""
    limited_penalty: float = 5.0
    """Added per unit fraction of steps on which the joint limiter acts (J units)."""
    stress_scale: float = 1.3
    """The penalties are also counted on the training drives with ``f - g`` and omega scaled by this
    (harsher manoeuvres than any training drive; 1 leaves them out)."""
    rmse_ratio_max: float = 0.85
    """The mean RMSE of f_x and f_y over the drives may be at most this fraction of zero motion's (a
    washout must move the driver: PCC is blind to scale, and J alone tunes towards faint motion)..."""
    rmse_penalty: float = 0.0
    """... or this is added per unit of the excess (J units; 0 leaves the bound out)."""
    objective: str = "J"
    """What is minimised over the drives, besides the penalties: ``J`` (the mean J) or ``perceived`` (the
    mean perception score, ``metrics.perception``, plus ``false_cue_penalty``)."""
    false_cue_penalty: float = 1.0
    """``perceived``: added per threshold unit (RMS) of false cue above 1, summed over the channels, mean
    over the drives."""


TEACHER_OBJECTIVES = ("J", "perceived")
TEACHER_FELT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "baselines", "feedback_washout_felt.json")
"""The feedback washout tuned on the perception score (``python -m jaxmca.warm_start --objective perceived``)."""


def stressed(references, scale: float):
    """Drives (..., 6) with the specific force's deviation from rest and the angular velocity scaled."""
    rest = np.concatenate([cueing.GRAVITY_C, np.zeros(3)])
    return rest + scale * (np.asarray(references) - rest)


@dataclasses.dataclass(frozen=True)
class Demonstrations:
    """The teacher's steps over drives or env episodes (N, T): observations (N, T, 42), its actions
    (N, T, 6), the env's reward per step (N, T), the felt cues (N, T, 6); ``done`` (N, T): an episode
    ended with that step (None: one episode per row), ``truncated`` (N, T): by its window's end, not
    by an envelope exit (its return is cut short). A set without rewards only teaches actions."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray | None  # None: relabelled observations, no returns (``relabelled``)
    felt: np.ndarray | None
    done: np.ndarray | None = None
    truncated: np.ndarray | None = None


def teacher_from_observation(env, params: FeedbackWashoutParams):
    """The feedback washout's action as a function of the env's observation (..., 42) alone (JAX): what
    the imitation term of PPO's loss (``PPOConfig.imitation_coef``) pulls the policy towards."""
    return lambda obs: feedback_washout.action_from_observation(params, env.robot, env.platform_config, obs, jnp)


def relabelled(env, params: FeedbackWashoutParams, demonstrations: list, copies: int, seed: int = 0, jitter: float = 0.0) -> Demonstrations:
    """``copies`` copies of the demonstrations' observations, in each the reference part (f_ref and
    omega_ref, the observation's first six entries) taken from a random other step and the platform part
    kept, then every entry moved by Gaussian noise of ``jitter`` times its std over the demonstrations,
    with the teacher's actions for them (it acts on the observation alone): one row, no rewards."""
    obs = np.concatenate([d.observations.reshape(-1, env.observation_size) for d in demonstrations])
    n_ref = dict(cueing.OBSERVATION_FIELDS)["f_ref"] + dict(cueing.OBSERVATION_FIELDS)["omega_ref"]  # they lead the observation
    rng = np.random.default_rng(seed)
    copied = np.repeat(obs[None], copies, axis=0).reshape(-1, env.observation_size)
    copied[:, :n_ref] = obs[rng.integers(0, len(obs), len(copied)), :n_ref]
    if jitter:
        copied += jitter * obs.std(axis=0) * rng.standard_normal(copied.shape)
    actions = np.asarray(jax.jit(teacher_from_observation(env, params))(jnp.asarray(copied)))
    return Demonstrations(copied[None], actions[None], None, None)


def mirrored(env, params: FeedbackWashoutParams, demonstrations: list) -> list:
    """The demonstrations' mirror images (left turns for right turns, ``cueing.mirror_signs``): each
    set's observations and felt cues mirrored, labelled by the teacher, rewards and episode ends kept
    (the platform model is its own mirror image: ``kinematics.mirror_joint_signs`` checks the robot and
    its limits). The clone then sees every state on both sides and cannot learn a left-right
    asymmetry the training drives happen to hold (crosstalk from braking into roll and yaw)."""
    obs_signs, _ = ppo.mirror_signs(env.robot, "warm_start_mirrored")
    felt_signs = obs_signs[:6]  # the references' signs: f then omega, as the felt cues
    teacher = jax.jit(teacher_from_observation(env, params))
    images = []
    for d in demonstrations:
        obs = d.observations * obs_signs
        actions = np.asarray(teacher(jnp.asarray(obs.reshape(-1, env.observation_size)))).reshape(d.actions.shape)
        images.append(dataclasses.replace(d, observations=obs, actions=actions, felt=None if d.felt is None else d.felt * felt_signs))
    return images


def _rollout(env, params, refs, noise, actor=None):
    """One drive (T, 6) under ``actor`` (obs (42,) -> action (6,); None: the teacher), with action noise
    (T, 6): (obs, the teacher's actions, rewards, felt cues, outside the envelope, joint limiter acting) per step."""

    teacher = teacher_from_observation(env, params)
    actor = teacher if actor is None else actor

    def body(carry, inputs):
        plat, felt_before, ref_before, vestibular_state = carry
        ref, kick = inputs
        obs = cueing.observation(env.robot, env.head_origin_m, plat, felt_before, ref[:3], ref[3:], jnp)
        plat, felt = jb.step_jerk(env.robot, env.platform_config, plat, actor(obs) + kick)
        exited = env.left_envelope(plat, felt)
        cues = jnp.concatenate([felt.specific_force_m_s2, felt.omega_rad_s])
        perceived, vestibular_state = vestibular.perceived_step(vestibular_state, cues - ref, xp=jnp)
        terms = cueing.reward_terms(env.reward_weights, env.head_origin_m, plat, felt, ref[:3], ref[3:], jnp, exited, previous=(felt_before, ref_before),
                                    perceived_error=perceived)
        return (plat, felt, ref, vestibular_state), (obs, teacher(obs), sum(terms.values()), cues, exited, felt.joint_limited.any())

    rest_cues = jnp.concatenate([env._rest_felt.specific_force_m_s2, env._rest_felt.omega_rad_s])
    start = (env._rest, env._rest_felt, refs[0], vestibular.filter_start(rest_cues - refs[0], xp=jnp))
    return jax.lax.scan(body, start, (refs, noise))[1]


def demonstrations(env, params: FeedbackWashoutParams, references, noise_std: float = 0.0, seed: int = 0, actor=None) -> Demonstrations:
    """The teacher's actions over drives (N, T, 6) through ``env``'s platform model, as the env sees it.

    ``actor`` (obs (42,) -> action (6,), JAX; None: the teacher) drives the platform, with the noise; the
    teacher labels the states it reaches (DAgger's relabelling when ``actor`` is the clone)."""
    jb.register_dataclasses(FeedbackWashoutParams)
    references = jnp.asarray(references)
    noise = noise_std * jax.random.normal(jax.random.PRNGKey(seed), references.shape, references.dtype)
    outputs = jax.jit(jax.vmap(lambda p, r, n: _rollout(env, p, r, n, actor)[:4], in_axes=(None, 0, 0)))(params, references, noise)
    return Demonstrations(*(np.asarray(x) for x in outputs))


def env_demonstrations(env, params: FeedbackWashoutParams, n_envs: int, steps: int, noise_std: float = 0.0, seed: int = 0,
                       actor=None) -> Demonstrations:
    """The teacher's actions in ``n_envs`` copies of the training env for ``steps`` steps each: the env's
    own windows, perturbed starts and envelope exits (each ends an episode; the env starts the next).
    ``actor`` (None: the teacher) acts, with DART noise on the actions the env is given; the teacher's
    clean actions are recorded."""
    jb.register_dataclasses(FeedbackWashoutParams)
    teacher = teacher_from_observation(env, params)
    actor = teacher if actor is None else actor

    def body(state, key):
        action = actor(state.obs)
        noisy = jnp.clip(action + noise_std * jax.random.normal(key, action.shape), -1.0, 1.0)
        following = jax.vmap(env.step)(state, noisy)
        cues = jnp.concatenate([following.pipeline_state.felt.specific_force_m_s2, following.pipeline_state.felt.omega_rad_s], axis=-1)
        return following, (state.obs, teacher(state.obs), following.reward, cues, following.done, following.info["truncation"])

    @jax.jit
    def run(key):
        key_reset, key_noise = jax.random.split(key)
        start = jax.vmap(env.reset)(jax.random.split(key_reset, n_envs))
        return jax.lax.scan(body, start, jax.random.split(key_noise, steps))[1]

    outputs = run(jax.random.PRNGKey(seed))
    obs, actions, rewards, felt, done, truncated = (np.swapaxes(np.asarray(x), 0, 1) for x in outputs)
    return Demonstrations(obs, actions, rewards, felt, done > 0.5, truncated > 0.5)


def teacher_scores(env, references):
    """``scores(params) -> dict`` of the teacher on drives (N, T, 6), NumPy arrays, compiled once: ``J``
    (N,), ``exits`` (N,) bool (left the envelope), ``limited`` (N,) (fraction of steps the joint limiter
    acts), ``rmse`` and ``pcc`` (N, 6) per channel in J's units, ``perceived_error`` (N,) and
    ``false_cues`` (N, 6) (``metrics.perception``)."""
    jb.register_dataclasses(FeedbackWashoutParams)
    references = jnp.asarray(references)

    @jax.jit
    def per_drive(params, refs):  # the drives as an argument: as a constant, XLA would fold them for minutes
        _, _, _, felt, exited, limited = jax.vmap(lambda r: _rollout(env, params, r, jnp.zeros_like(r)))(refs)
        rmse, pcc = metrics.objective_terms(refs, felt, jnp)
        p = metrics.perception(refs, felt, env.platform_config.dt_s, jnp)
        return {"J": metrics.objective(refs, felt, jnp), "exits": jnp.any(exited, axis=1), "limited": jnp.mean(limited, axis=1),
                "rmse": rmse, "pcc": pcc, "perceived_error": p["perceived_error"], "false_cues": p["false_cues"]}

    def scores(params):
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, references.dtype), params)
        return {k: np.asarray(v) for k, v in per_drive(params, references).items()}

    return scores


def teacher_objective(env, references):
    """``J(params)`` per drive (N,) of the teacher on drives (N, T, 6), compiled once."""
    scores = teacher_scores(env, references)
    return lambda params: scores(params)["J"]


def tuning_objective(env, references, tuning: TeacherTuning = TeacherTuning()):
    """``objective(params) -> (value, figures)``: ``tuning``'s objective on drives (N, T, 6), and per set
    of drives (the drives, and their stressed copies) the mean J, the mean perception score, the exits,
    the limited fraction, the mean f_x, f_y RMSE as a fraction of zero motion's and the largest false cue."""
    if tuning.objective not in TEACHER_OBJECTIVES:
        raise ValueError(f"teacher objective {tuning.objective!r}: expected one of {', '.join(TEACHER_OBJECTIVES)}")
    drives = {"drives": np.asarray(references)}
    if tuning.stress_scale != 1.0:
        drives["stressed"] = stressed(references, tuning.stress_scale)
    sets = {name: teacher_scores(env, refs) for name, refs in drives.items()}
    zero_rmse_f_xy = {name: float(np.mean(metrics.rmse(refs[..., :2], np.zeros(2)))) for name, refs in drives.items()}  # zero motion: f_xy = 0

    def objective(params):
        figures, value = {}, 0.0
        for name, scores in sets.items():
            s = scores(params)
            figures[name] = {"J": float(np.mean(s["J"])), "perceived_error": float(np.mean(s["perceived_error"])), "exits": int(np.sum(s["exits"])),
                             "limited_fraction": float(np.mean(s["limited"])),
                             "rmse_f_xy_ratio": float(np.mean(s["rmse"][:, :2])) / zero_rmse_f_xy[name], "false_cues_max": float(np.max(s["false_cues"]))}
            value += tuning.exit_penalty * float(np.mean(s["exits"])) + tuning.limited_penalty * float(np.mean(s["limited"]))
            if name == "drives":
                false_excess = float(np.mean(metrics.false_cue_excess(s["false_cues"])))
        ratio = figures["drives"]["rmse_f_xy_ratio"]
        value += tuning.rmse_penalty * max(0.0, ratio - tuning.rmse_ratio_max)
        if tuning.objective == "J":
            value += figures["drives"]["J"]
        else:
            value += figures["drives"]["perceived_error"] + tuning.false_cue_penalty * false_excess
        return (value if np.isfinite(value) else 1e6), figures

    return objective


TUNING_METHODS = ("powell", "random")


def tune_teacher(env, references, max_evals: int = 300, start: FeedbackWashoutParams = FeedbackWashoutParams(),
                 tuning: TeacherTuning = TeacherTuning(), progress: bool = True, method: str = "powell", seed: int = 0):
    """Minimise ``tuning``'s objective over drives (N, T, 6) (``tuning_objective``) in ``TEACHER_BOUNDS``:
    (tuned params, objective before, objective after, evaluations, the best's figures).

    ``method`` 'powell': bounded Powell. 'random': a (1+1) random search for a rugged objective (an
    envelope exit is a step in it, and Powell's line searches stall on such steps): each candidate moves
    every gain with probability 0.3 by a Gaussian of 3 % of its box (``seed``), and replaces the best
    if its objective is lower."""
    if method not in TUNING_METHODS:
        raise ValueError(f"tuning method {method!r}: expected one of {', '.join(TUNING_METHODS)}")
    from scipy.optimize import minimize
    from tqdm import tqdm

    objective = tuning_objective(env, references, tuning)
    names = list(TEACHER_BOUNDS)
    bounds = [TEACHER_BOUNDS[n] for n in names]
    to_params = lambda x: start.replace(**{n: float(np.clip(v, *b)) for n, v, b in zip(names, x, bounds)})  # noqa: E731

    bar = tqdm(desc="teacher objective evaluations", total=max_evals, disable=not progress, mininterval=2.0)
    value, figures = objective(start)
    best = {"value": value, "params": start, "figures": figures, "evaluations": 0}
    before = value

    def f(x):
        params = to_params(x)
        value, figures = objective(params)
        best["evaluations"] += 1
        if value < best["value"]:
            best.update(value=value, params=params, figures=figures)
        bar.update()
        bar.set_postfix(best=f"{best['value']:.3f}", J=f"{best['figures']['drives']['J']:.3f}")
        return value

    x0 = np.array([getattr(start, n) for n in names])
    if method == "powell":
        minimize(f, x0, method="Powell", bounds=bounds, options={"maxfev": max_evals, "xtol": 1e-3, "ftol": 1e-4})
    else:
        rng, (low, high) = np.random.default_rng(seed), np.array(bounds).T
        x, fx = x0, value
        for _ in range(max_evals):
            move = rng.random(len(x)) < 0.3
            candidate = np.clip(x + move * rng.normal(0.0, 0.03, len(x)) * (high - low), low, high)
            fc = f(candidate)
            if fc < fx:
                x, fx = candidate, fc
    bar.close()
    return best["params"], before, best["value"], best["evaluations"], best["figures"]


def window_weights(actions: np.ndarray, floor_fraction: float = 0.1) -> np.ndarray:
    """Per transition and entry (N * T, 6) of windows of actions (N, T, 6): the inverse of the window's
    variance of that entry (its std floored at ``floor_fraction`` of the std over all windows), scaled to
    a mean of 1 per entry: a window of faint labels counts in a fit as much as one of strong labels."""
    std = np.maximum(actions.std(axis=1, keepdims=True), floor_fraction * actions.reshape(-1, actions.shape[-1]).std(axis=0))
    weights = np.broadcast_to(1.0 / std**2, actions.shape)
    return (weights / weights.mean(axis=(0, 1))).reshape(-1, actions.shape[-1])


def discounted_returns(rewards: np.ndarray, discount: float, done: np.ndarray | None = None) -> np.ndarray:
    """Returns-to-go ``G_t = r_t + discount * (1 - done_t) G_{t+1}`` along the last axis (0 after the
    end; ``done`` None: no episode ends inside)."""
    done = np.zeros(rewards.shape, bool) if done is None else done

    def body(following, inputs):
        reward, ended = inputs
        value = reward + discount * jnp.where(ended, 0.0, following)
        return value, value

    moved = (jnp.moveaxis(jnp.asarray(rewards), -1, 0), jnp.moveaxis(jnp.asarray(done), -1, 0))
    _, returns = jax.lax.scan(body, jnp.zeros(rewards.shape[:-1]), moved, reverse=True)
    return np.asarray(jnp.moveaxis(returns, 0, -1))


def value_targets(demonstrations: Demonstrations, discount: float, reward_scaling: float):
    """(returns (N * T,), usable (N * T,) bool) for the value fit: a return is usable unless a window's
    end (a truncation) or the end of the row comes within ``1 / (1 - discount)`` steps (its return is
    cut short there; an envelope exit is a true end and keeps it). A set without rewards: none usable."""
    rewards = demonstrations.rewards
    if rewards is None:
        size = demonstrations.actions[..., 0].size
        return np.zeros(size, np.float32), np.zeros(size, bool)
    length = rewards.shape[1]
    horizon = min(int(round(1.0 / (1.0 - discount))), length // 2)
    cut = np.zeros(rewards.shape, bool) if demonstrations.truncated is None else demonstrations.truncated.copy()
    cut[:, -1] = True
    steps_to_cut = np.zeros(rewards.shape, np.int64)  # steps from t to the next cut (0: at it)
    following = np.full(rewards.shape[0], length)
    for t in range(length - 1, -1, -1):
        following = np.where(cut[:, t], 0, following + 1)
        steps_to_cut[:, t] = following
    returns = reward_scaling * discounted_returns(rewards, discount, demonstrations.done)
    return returns.reshape(-1).astype(np.float32), (steps_to_cut >= horizon).reshape(-1)


def clone(env, config: PPOConfig, demonstrations: Demonstrations | list, seed: int = 0, progress: bool = False, start=None,
          weights=None):
    """Brax PPO params ``(normaliser, policy, value)`` that imitate the demonstrations (one set or a
    list), and a dict of figures (action MSE before/after against the actions' variance, value MSE after
    against the returns').

    ``weights``: per transition and action entry (transitions, 6), in the order of the demonstrations'
    flattened actions, what each squared error counts in the action loss (None: 1 everywhere;
    ``window_weights`` makes every window count alike).

    Returns cut short by a window's or a row's end are left out of the value fit (``value_targets``).
    ``start``: params ``(normaliser, policy, value)`` to go on fitting from, normaliser kept (None: the
    normaliser from these demonstrations, the networks from Brax's initialisation). ``progress``: a bar
    over the updates.
    """
    import optax
    from brax.training.acme import running_statistics, specs
    from tqdm import tqdm

    network = ppo.networks(config, env.robot)
    sets = demonstrations if isinstance(demonstrations, list) else [demonstrations]
    obs = np.concatenate([d.observations.reshape(-1, env.observation_size) for d in sets]).astype(np.float32)
    actions = np.concatenate([d.actions.reshape(-1, env.action_size) for d in sets]).astype(np.float32)  # inside [-1, 1]: the teacher clips
    returns, value_ok = (np.concatenate(x) for x in zip(*(value_targets(d, config.discounting, config.reward_scaling) for d in sets)))

    key_policy, key_value, key_batch = jax.random.split(jax.random.PRNGKey(seed), 3)
    if start is None:
        normalizer = running_statistics.init_state(specs.Array((env.observation_size,), jnp.dtype("float32")), std_eps=config.obs_std_eps)
        normalizer = _weighted(running_statistics.update(normalizer, jnp.asarray(obs)), NORMALISER_WEIGHT)
        params = {"policy": network.policy_network.init(key_policy),
                  "value": _with_output_bias(network.value_network.init(key_value), returns[value_ok].mean())}
    else:
        normalizer, params = start[0], {"policy": start[1], "value": start[2]}
    rate = config.warm_start_learning_rate
    if config.warm_start_final_learning_rate is not None:
        rate = optax.cosine_decay_schedule(rate, config.warm_start_updates, alpha=config.warm_start_final_learning_rate / rate)
    optimiser = optax.adam(rate)
    action_dims = env.action_size

    # Each action entry's error in units of its std over the demonstrations (or uniformly): a teacher whose
    # yaw and heave actions are tenfold fainter than its roll and pitch gets them fitted as closely.
    action_scale = (np.maximum(actions.std(axis=0), ACTION_STD_FLOOR) if config.warm_start_standardise_actions
                    else np.ones(action_dims, np.float32))

    def losses(p, batch_obs, batch_actions, batch_returns, batch_value_ok, batch_weights):
        mean = _mean(network.policy_network.apply(normalizer, p["policy"], batch_obs), action_dims)
        action_se = (mean - batch_actions) ** 2
        value = network.value_network.apply(normalizer, p["value"], batch_obs)
        value_mse = jnp.sum(batch_value_ok * (value - batch_returns) ** 2) / jnp.maximum(jnp.sum(batch_value_ok), 1.0)
        return jnp.mean(action_se), value_mse, jnp.mean(batch_weights * action_se / jnp.asarray(action_scale) ** 2)

    def total(p, *batch):  # the two networks share no parameters: Adam fits each to its own loss
        _, value_mse, action_loss = losses(p, *batch)
        return action_loss + value_mse

    weights = np.ones_like(actions) if weights is None else np.asarray(weights, np.float32)
    if weights.shape != actions.shape:
        raise ValueError(f"clone: weights of shape {weights.shape}, expected one per transition and action entry {actions.shape}")
    data = (jnp.asarray(obs), jnp.asarray(actions), jnp.asarray(returns), jnp.asarray(value_ok, jnp.float32), jnp.asarray(weights))

    @jax.jit
    def update(p, opt_state, key):
        index = jax.random.randint(key, (config.warm_start_batch,), 0, obs.shape[0])
        grads = jax.grad(total)(p, *(x[index] for x in data))
        changes, opt_state = optimiser.update(grads, opt_state, p)
        return optax.apply_updates(p, changes), opt_state

    sample = jnp.arange(0, obs.shape[0], max(obs.shape[0] // 65536, 1))

    @jax.jit
    def full_losses(p):
        return losses(p, *(x[sample] for x in data))

    @jax.jit
    def per_entry(p):
        mean = _mean(network.policy_network.apply(normalizer, p["policy"], data[0][sample]), action_dims)
        return jnp.mean((mean - data[1][sample]) ** 2, axis=0)

    before = full_losses(params)
    opt_state = optimiser.init(params)
    for key in tqdm(jax.random.split(key_batch, config.warm_start_updates), desc="behaviour cloning", disable=not progress, mininterval=2.0):
        params, opt_state = update(params, opt_state, key)
    after = full_losses(params)
    figures = {
        "teacher": config.warm_start,
        "transitions": int(obs.shape[0]),
        "updates": config.warm_start_updates,
        "action_mse_before": float(before[0]),
        "action_mse_after": float(after[0]),
        "action_variance": float(np.mean(np.var(actions, axis=0))),
        "action_mse_per_entry_after": [float(v) for v in np.asarray(per_entry(params))],
        "action_variance_per_entry": [float(v) for v in np.var(actions, axis=0)],
    }
    rewards = [d.rewards.reshape(-1) for d in sets if d.rewards is not None]
    figures |= {  # none for a set that only teaches actions
        "value_mse_after": float(after[1]) if value_ok.any() else None,
        "return_variance": float(np.var(returns[value_ok])) if value_ok.any() else None,
        "teacher_mean_step_reward": float(np.mean(np.concatenate(rewards))) if rewards else None,
        "teacher_envelope_exits": int(sum(np.sum(d.done & ~d.truncated) for d in sets if d.done is not None)),
    }
    return (normalizer, params["policy"], params["value"]), figures


TEACHER_FILES = {"feedback_washout": TEACHER, "feedback_washout_felt": TEACHER_FELT}
"""The teacher file of each ``PPOConfig.warm_start`` name."""


def load_teacher(path: str = TEACHER) -> FeedbackWashoutParams:
    """The teacher's gains from a file this module wrote; ``ValueError`` naming the file if unusable."""
    return load_params(path, FeedbackWashoutParams, "tuned-teacher")


def run_teacher(run_dir: str) -> FeedbackWashoutParams:
    """The teacher a run was warm-started from (its ``warm_start.json``), or, for a run that has not written
    it yet, the shipped file its config names; ``ValueError`` naming the file if its gains are unusable."""
    from jaxmca import run_folder

    recorded = run_folder.read_json(run_dir, run_folder.WARM_START)
    if recorded is None:
        return load_teacher(TEACHER_FILES[run_folder.read_config(run_dir).ppo.warm_start or "feedback_washout"])
    try:
        return FeedbackWashoutParams.from_dict(recorded["teacher_params"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{os.path.join(run_dir, run_folder.WARM_START)}: no usable 'teacher_params' ({type(e).__name__}: {e})") from None


def student_actor(env, config: PPOConfig, params):
    """The deterministic policy of Brax PPO params ``(normaliser, policy, value)``: obs (..., 42) -> the
    mean action (..., 6), clipped to [-1, 1] as the env clips (JAX)."""
    network = ppo.networks(config, env.robot)
    return lambda obs: jnp.clip(_mean(network.policy_network.apply(params[0], params[1], obs), env.action_size), -1.0, 1.0)


def warm_start_params(env, config: PPOConfig, seed: int = 0, progress: bool = False, teacher: FeedbackWashoutParams | None = None):
    """The warm start ``config.warm_start`` names, for ``env``'s training drives: (params, figures).
    ``teacher``: its gains (None: the shipped file ``config.warm_start`` names, ``TEACHER_FILES``). ``env`` has no base policy; with
    ``config.residual`` the clone learns the teacher's action less the base's (the teacher's: zero).

    With ``config.warm_start_dagger_rounds``, each round lets the clone drive (the whole training drives,
    and the env's episodes if ``warm_start_env_steps``), with the same noise, has the teacher label the
    states it reaches, and goes on fitting on all the demonstrations so far (DAgger): the clone then also
    learns the teacher's way back from its own mistakes. ``figures["dagger"]``: per round, the clone's mean
    J on the training drives and the drives on which it left the envelope, before that round's fit."""
    if config.warm_start not in TEACHER_FILES:
        raise ValueError(f"no washout warm start: PPO config 'warm_start' is {config.warm_start!r} (the NMPC's: imitation.nmpc_expert)")
    if env.base_policy is not None:
        raise ValueError("warm_start_params: expects the env without a base policy (the residual's base is the teacher)")
    teacher = load_teacher(TEACHER_FILES[config.warm_start]) if teacher is None else teacher
    noise = config.warm_start_noise
    base = jax.jit(teacher_from_observation(env, teacher)) if config.residual else None

    def collect(actor, round_seed):
        demos = [demonstrations(env, teacher, env.references, noise, round_seed, actor)]
        if config.warm_start_stress_scale != 1.0 and actor is None:
            demos.append(demonstrations(env, teacher, stressed(env.references, config.warm_start_stress_scale), noise, round_seed + 1))
        if config.warm_start_env_steps:
            demos.append(env_demonstrations(env, teacher, config.num_envs, config.warm_start_env_steps, noise, round_seed, actor))
        return demos

    def with_mirror_images(demos):
        return demos + mirrored(env, teacher, demos) if config.warm_start_mirrored else demos

    def labels(demos):  # a residual policy's target is the teacher's action less the base's (both the teacher: zero)
        if base is None:
            return demos
        return [dataclasses.replace(d, actions=d.actions - np.asarray(base(jnp.asarray(d.observations)))) for d in demos]

    demos = collect(None, seed)
    if config.warm_start_relabelled_copies:
        demos.append(relabelled(env, teacher, demos, config.warm_start_relabelled_copies, seed, config.warm_start_relabelled_jitter))
    demos = labels(with_mirror_images(demos))
    params, figures = clone(env, config, demos, seed, progress)
    rounds = []
    for round_index in range(1, config.warm_start_dagger_rounds + 1):
        student = student_actor(env, config, params)
        actor = student if base is None else (lambda obs, s=student, residual_env=env.with_base(base): residual_env.applied_action(obs, s(obs)))
        j, _, exited = jax.jit(lambda refs: objective_per_drive(env, actor, refs))(jnp.asarray(env.references))
        rounds.append({"round": round_index, "clone_train_J": float(jnp.mean(j)), "clone_train_exits": int(jnp.sum(exited))})
        demos += labels(with_mirror_images(collect(actor, seed + 1000 * round_index)))
        params, figures = clone(env, config, demos, seed + round_index, progress, start=params)
    return params, figures | {"teacher_params": teacher.to_dict(), "noise_std": noise, "stress_scale": config.warm_start_stress_scale,
                              "dagger": rounds, "residual": config.residual}


def main(argv=None) -> int:
    """``python -m jaxmca.warm_start``: tune the teacher on whole training drives and write its file."""
    import argparse
    import datetime
    import time

    from jaxmca.files import git_revision, write_json
    from jaxmca.reference.datasets import split_arrays

    parser = argparse.ArgumentParser(prog="python -m jaxmca.warm_start", description=tune_teacher.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.warm_start"))
    parser.add_argument("--max-evals", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0, help="the generated datasets' seed")
    parser.add_argument("--start", default=None, help="a teacher file to start from (default: FeedbackWashoutParams())")
    parser.add_argument("--float32", action="store_true", help="the platform in float32 (default float64, as deployed)")
    parser.add_argument("--method", default="powell", choices=TUNING_METHODS, help="see tune_teacher")
    parser.add_argument("--search-seed", type=int, default=0, help="the random search's seed")
    for field in dataclasses.fields(TeacherTuning):
        choices = {"choices": TEACHER_OBJECTIVES} if field.name == "objective" else {}
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default, **choices)
    parser.add_argument("--out", default=None, help="default: the shipped teacher of the objective (feedback_washout_tuned.json, or _felt.json)")
    args = parser.parse_args(argv)
    if not args.float32:
        jax.config.update("jax_enable_x64", True)  # before any array is made
    from jaxmca.env import MotionCueingEnv

    tuning = TeacherTuning(**{f.name: getattr(args, f.name) for f in dataclasses.fields(TeacherTuning)})
    start_params = load_teacher(args.start) if args.start else FeedbackWashoutParams()
    revision = git_revision()
    train, test = split_arrays(None, args.seed)
    env = MotionCueingEnv(train, window_steps=1000)
    start = time.perf_counter()
    params, before, after, evaluations, figures = tune_teacher(env, train, args.max_evals, start_params, tuning, method=args.method,
                                                               seed=args.search_seed)
    test_scores = teacher_scores(env, test)
    start_test, after_test = test_scores(start_params), test_scores(params)
    record = {
        "params": params.to_dict(), "bounds": {k: list(v) for k, v in TEACHER_BOUNDS.items()},
        "tuning": dataclasses.asdict(tuning),
        "provenance": {"date": datetime.date.today().isoformat(), "git_revision": revision,
                       "data": f"the {len(train)} whole drives of the generated training split (seed {args.seed}), pre-processed, each from rest",
                       "platform": "float32" if args.float32 else "float64",
                       "optimiser": ("scipy.optimize.minimize Powell, bounded" if args.method == "powell" else
                                     f"tune_teacher's (1+1) random search, seed {args.search_seed}")
                                    + f", at most {args.max_evals} evaluations, from " + (args.start or "FeedbackWashoutParams()"),
                       "evaluations": evaluations, "wall_s": round(time.perf_counter() - start, 1)},
        "objective": {"before": before, "after": after},
        "train": figures,
        "J_test": {"start": float(np.mean(start_test["J"])), "after": float(np.mean(after_test["J"]))},
        "perceived_error_test": {"start": float(np.mean(start_test["perceived_error"])), "after": float(np.mean(after_test["perceived_error"]))},
    }
    write_json(args.out or (TEACHER if tuning.objective == "J" else TEACHER_FELT), record)
    print(json.dumps(record, indent=1))
    return 0


def _weighted(normalizer, count: float):
    """Running statistics with the same mean and std as ``normalizer`` but the weight of ``count`` samples."""
    from brax.training.types import UInt64

    factor = count / float(normalizer.count.to_numpy())
    return normalizer.replace(count=UInt64(hi=0, lo=int(count)),  # below 2^32
                              summed_variance=jax.tree_util.tree_map(lambda v: v * factor, normalizer.summed_variance))


def _with_output_bias(value_params, bias: float):
    """Brax value-network params whose output layer's bias is ``bias`` (the mean return: the fit then
    learns only the deviations, which Adam's step size can reach)."""
    layers = dict(value_params["params"])
    last = max(layers, key=lambda k: int(k.split("_")[-1]))
    layers[last] = dict(layers[last]) | {"bias": jnp.full_like(layers[last]["bias"], bias)}
    return {"params": layers}


def _mean(policy_output, action_dims: int):
    """The action mean of a Brax policy network's output: (mean, std) for 'normal', (loc, scale) concatenated
    for 'tanh_normal' (whose mode is tanh(loc): the teacher's actions are inside (-1, 1) after the clip)."""
    if isinstance(policy_output, tuple):
        return policy_output[0]
    return jnp.tanh(policy_output[..., :action_dims])


if __name__ == "__main__":
    sys.exit(main())
