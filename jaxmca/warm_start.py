"""A warm start for PPO: behaviour cloning of the tuned classical washout into the policy.

From scratch, PPO spends most of its budget with a policy that drifts into the joint limits. A washout
needs only small actions, so the policy can represent one; this module gives PPO a washout to start
from instead of a drifting random policy:

1. ``washout_demonstrations``: the washout (``baselines.washout``) drives the platform through
   ``step_pose`` over the training drives; at every step the policy's observation is recorded, and the
   washout's motion is written as the DRL action that suggests the same head pose
   (``platform.action_between``), with the env's reward.
2. ``clone``: the observation normaliser is set from the demonstrations, the policy's mean is fitted to
   the actions (mean squared error, Adam), and the value network to the demonstrations' discounted
   returns (scaled as Brax PPO scales rewards), so the first PPO updates see sensible advantages.

The result is Brax PPO params ``(normaliser, policy, value)`` for ``ppo.train(restore_params=...)``.
PPO stays the trainer: it improves the cloned washout on the env's reward.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxmca import cueing
from jaxmca.arrays import matmul
from jaxmca.so3 import log_map
from jaxmca import jax_backend as jb
from jaxmca.baselines import washout
from jaxmca.ppo import PPOConfig

@dataclasses.dataclass(frozen=True)
class Demonstrations:
    """The teacher's steps over drives (N, T): observations (N, T, 42), the actions (N, T, 6) that
    reproduce its motion (unclipped), the env's reward per step (N, T), and its felt cues (N, T, 6)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    felt: np.ndarray


TRACKING_RATE_RAD_S = 2.0
"""Pole (rad/s, all poles equal) of the teacher's tracking of the washout's head trajectory: third
order in position (jerk), second order in rotation (angular acceleration)."""


def tracking_action(config, plat, target_pos, target_vel, target_acc, target_jerk, target_rot, target_omega, target_ang_acc,
                    rate: float = TRACKING_RATE_RAD_S, xp=np):
    """The DRL action (..., 6) that follows a head trajectory (W; m, m/s, m/s^2, m/s^3; rotation, rad/s,
    rad/s^2) from the platform's state: its jerk and angular acceleration plus critically damped feedback
    on the errors, ``j = j* + 3k (a* - a) + 3k^2 (v* - v) + k^3 (p* - p)`` and
    ``alpha = alpha* + 2k (w* - w) + k^2 log(R* R^T)``, in C per unit of the action scales (unclipped)."""
    k = rate
    target_jerk = xp.clip(target_jerk, -config.jerk_scale_m_s3, config.jerk_scale_m_s3)  # what one action can give
    target_ang_acc = xp.clip(target_ang_acc, -config.ang_acc_scale_rad_s2, config.ang_acc_scale_rad_s2)
    jerk = target_jerk + 3 * k * (target_acc - plat.head_acc_m_s2) + 3 * k * k * (target_vel - plat.head_vel_m_s) + k ** 3 * (target_pos - plat.head_pos_m)
    rot_err = log_map(matmul(target_rot, plat.head_rot.mT, xp), xp)
    ang_acc = target_ang_acc + 2 * k * (target_omega - plat.head_omega_rad_s) + k * k * rot_err
    rates_w = xp.stack([jerk / config.jerk_scale_m_s3, ang_acc / config.ang_acc_scale_rad_s2], axis=-2)
    return matmul(rates_w, plat.head_rot, xp).reshape(rates_w.shape[:-2] + (6,))


def washout_demonstrations(env, params: washout.WashoutParams, references, noise_std: float = 0.0, seed: int = 0) -> Demonstrations:
    """The washout's actions over drives (N, T, 6) through ``env``'s platform model, as the env sees them.

    The washout's filters give a head trajectory (position, velocity, acceleration, attitude, angular
    velocity; jerk and angular acceleration as their differences); the teacher's action follows it from
    wherever the platform is (``tracking_action``), through ``step_jerk`` as the policy acts. The
    platform takes that action plus Gaussian noise of ``noise_std`` per entry (noise injection, as in
    DART: the demonstrations then visit states off the teacher's path and show how it returns, which
    behaviour cloning from the path alone never learns; 0: the teacher's own path).

    Computed in float64 (``jax.enable_x64``): the washout's third-order high-pass has its poles within
    0.2 % of z = 1, where float32 coefficients misplace them (the filter leaks DC and the head drifts out
    of the envelope). Returned as float32, as the env trains.
    """
    washout.register_jax_pytrees()
    robot, config = env.robot, env.platform_config
    dt = config.dt_s
    with jax.enable_x64(True):
        references = jnp.asarray(np.asarray(references), jnp.float64)
        coeffs = washout.coefficients(params, dt, jnp)
        rest = jb.initial_state(robot, config)
        rest_felt = cueing.rest_output(robot, rest, jnp)
        origin, rot0 = rest.head_pos_m, rest.head_rot
        zeros3 = jnp.zeros(3)

        def drive(refs, key):
            def body(carry, inputs):
                filters, plat, felt, acc_before, omega_before = carry
                ref, noise = inputs
                obs = cueing.observation(robot, origin, plat, felt, ref[:3], ref[3:], jnp)
                vel_before = filters.head_offset_vel_m_s
                filters, (offset, vel, attitude, omega_w) = washout.washout_step(params, coeffs, dt, filters, ref[:3], ref[3:], jnp)
                acc = (vel - vel_before) / dt
                action = tracking_action(config, plat, origin + offset, vel, acc, (acc - acc_before) / dt, attitude @ rot0, omega_w,
                                         (omega_w - omega_before) / dt, xp=jnp)
                plat, felt = jb.step_jerk(robot, config, plat, action + noise)
                exited = env.left_envelope(plat, felt)
                terms = cueing.reward_terms(env.reward_weights, origin, plat, felt, ref[:3], ref[3:], jnp, exited)
                cues = jnp.concatenate([felt.specific_force_m_s2, felt.omega_rad_s])
                return (filters, plat, felt, acc, omega_w), (obs, action, sum(terms.values()), cues)

            noise = noise_std * jax.random.normal(key, refs.shape, jnp.float64)
            start = (washout.initial_state(jnp, jnp.float64), rest, rest_felt, zeros3, zeros3)
            return jax.lax.scan(body, start, (refs, noise))[1]

        keys = jax.random.split(jax.random.PRNGKey(seed), references.shape[0])
        outputs = jax.jit(jax.vmap(drive))(references, keys)
        return Demonstrations(*(np.asarray(x, np.float32) for x in outputs))


def discounted_returns(rewards: np.ndarray, discount: float) -> np.ndarray:
    """Returns-to-go ``G_t = r_t + discount * G_{t+1}`` along the last axis (0 after the end)."""

    def body(following, reward):
        value = reward + discount * following
        return value, value

    _, returns = jax.lax.scan(body, jnp.zeros(rewards.shape[:-1]), jnp.moveaxis(jnp.asarray(rewards), -1, 0), reverse=True)
    return np.asarray(jnp.moveaxis(returns, 0, -1))


def clone(env, config: PPOConfig, demonstrations: Demonstrations, seed: int = 0, progress=None):
    """Brax PPO params ``(normaliser, policy, value)`` that imitate the demonstrations, and a dict of
    figures (action MSE before/after, value MSE after, the share of clipped actions).

    The last ``1 / (1 - discounting)`` steps of each drive are left out of the value fit (their returns
    are cut short by the drive's end). ``progress(i, n)`` is called every 100 updates.
    """
    import optax
    from brax.training.acme import running_statistics, specs

    network = _networks(env, config)
    n_drives, length = demonstrations.rewards.shape
    obs = demonstrations.observations.reshape(-1, env.observation_size).astype(np.float32)
    actions = np.clip(demonstrations.actions, -1.0, 1.0).reshape(-1, env.action_size).astype(np.float32)
    returns = config.reward_scaling * discounted_returns(demonstrations.rewards, config.discounting)
    horizon = min(int(round(1.0 / (1.0 - config.discounting))), length // 2)
    value_ok = np.broadcast_to(np.arange(length) < length - horizon, (n_drives, length)).reshape(-1)
    returns = returns.reshape(-1).astype(np.float32)

    normalizer = running_statistics.init_state(specs.Array((env.observation_size,), jnp.dtype("float32")), std_eps=config.obs_std_eps)
    normalizer = running_statistics.update(normalizer, jnp.asarray(obs))
    key_policy, key_value, key_batch = jax.random.split(jax.random.PRNGKey(seed), 3)
    params = {"policy": network.policy_network.init(key_policy), "value": _with_output_bias(network.value_network.init(key_value), returns[value_ok].mean())}
    optimiser = optax.adam(config.warm_start_learning_rate)
    action_dims = env.action_size

    def losses(p, batch_obs, batch_actions, batch_returns, batch_value_ok):
        mean = _mean(network.policy_network.apply(normalizer, p["policy"], batch_obs), action_dims)
        action_mse = jnp.mean((mean - batch_actions) ** 2)
        value = network.value_network.apply(normalizer, p["value"], batch_obs)
        value_mse = jnp.sum(batch_value_ok * (value - batch_returns) ** 2) / jnp.maximum(jnp.sum(batch_value_ok), 1.0)
        return action_mse, value_mse

    def total(p, *batch):  # the two networks share no parameters: Adam fits each to its own loss
        action_mse, value_mse = losses(p, *batch)
        return action_mse + value_mse

    data = (jnp.asarray(obs), jnp.asarray(actions), jnp.asarray(returns), jnp.asarray(value_ok, jnp.float32))

    @jax.jit
    def update(p, opt_state, key):
        index = jax.random.randint(key, (config.warm_start_batch,), 0, obs.shape[0])
        grads = jax.grad(total)(p, *(x[index] for x in data))
        changes, opt_state = optimiser.update(grads, opt_state, p)
        return optax.apply_updates(p, changes), opt_state

    @jax.jit
    def full_losses(p):
        index = jnp.arange(0, obs.shape[0], max(obs.shape[0] // 65536, 1))
        return losses(p, *(x[index] for x in data))

    before = full_losses(params)
    opt_state = optimiser.init(params)
    for i, key in enumerate(jax.random.split(key_batch, config.warm_start_updates)):
        params, opt_state = update(params, opt_state, key)
        if progress is not None and (i + 1) % 100 == 0:
            progress(i + 1, config.warm_start_updates)
    after = full_losses(params)
    figures = {
        "teacher": config.warm_start,
        "transitions": int(obs.shape[0]),
        "updates": config.warm_start_updates,
        "action_mse_before": float(before[0]),
        "action_mse_after": float(after[0]),
        "action_variance": float(np.mean(np.var(actions, axis=0))),
        "value_mse_after": float(after[1]),
        "return_variance": float(np.var(returns[value_ok])),
        "clipped_action_share": float(np.mean(np.abs(demonstrations.actions) > 1.0)),
        "teacher_mean_return": float(np.mean(demonstrations.rewards.sum(axis=1))),
    }
    return (normalizer, params["policy"], params["value"]), figures


def _networks(env, config: PPOConfig):
    """The PPO networks exactly as Brax PPO builds them for this env and config."""
    from brax.training.acme import running_statistics

    from jaxmca import ppo

    return ppo.network_factory(config)(env.observation_size, env.action_size, preprocess_observations_fn=running_statistics.normalize)


def warm_start_params(env, config: PPOConfig, seed: int = 0, progress=None):
    """The warm start ``config.warm_start`` names, for ``env``'s training drives: (params, figures)."""
    from jaxmca.baselines import tune_washout

    if config.warm_start != "washout":  # PPOConfig allows only the teachers below
        raise ValueError(f"no warm start: PPO config 'warm_start' is {config.warm_start!r}")
    demonstrations = washout_demonstrations(env, tune_washout.load_tuned(), env.references)
    return clone(env, config, demonstrations, seed, progress)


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
