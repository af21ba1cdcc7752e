"""Analytic policy gradients through the platform model (``PPOConfig.algo = "apg"``; issue 29, lever 3).

The platform model, the vestibular model and the reward are JAX, so the gradient of a cost over a horizon
of steps with respect to the policy's weights can be taken through them (back-propagation through time),
as Brax's ``apg`` agent and differentiable predictive control do. Each of ``num_envs`` envs runs on along
its own windows of the training drives; an update unrolls ``apg_horizon_steps`` steps of every env from
where the last update left it, under the deterministic policy (the action mean), and descends

    cost = mean over envs and steps of  -reward  +  apg_barrier * max over bounds i of relu(b_i - margin_i)^2 / b_i^2
                                        (+ apg_tracking * the tracking term + apg_action_weight * mean(action^2)
                                         + apg_action_rate_weight * mean((action - the step before's action)^2)
                                         + apg_joint_jerk_weight * mean((the joints' acceleration change over the step)^2))

``reward``: the env's reward terms (``RewardWeights``; with ``perceived`` the squared perceived error above
threshold, what the perception score is made of); ``margin_i``: each bound's relative margin after the step
(``MotionCueingEnv.envelope_margins``, 1 at neutral, 0 on the edge); ``b_i``: ``apg_barrier_margin``, or
``apg_barrier_tilt_margin`` for roll and pitch (``barrier_bands``; with one ``b`` for all, the barrier is on the
smallest margin, ``envelope.margin``). A smooth barrier that pushes back before the edge, where the env's exit (an
episode end, no gradient) would come too late. Gradients stop at the start of each horizon and where an episode
ends. The networks, the normaliser and the checkpoints are Brax
PPO's (``ppo.network_factory``), so a run exports, evaluates, resumes and can go on with PPO as any other;
without a critic the value network is carried unchanged.

With ``apg_critic_discount`` (gamma) the value network is a critic, as in short-horizon actor-critic (SHAC, Xu et
al. 2022): it learns W(o), the discounted mean of the cost per step from the observation o on,
``(1 - gamma) sum_k gamma^k c_(t+k)``, from TD(lambda) targets of each horizon's costs, and each env's objective
becomes ``(1 - gamma) sum_(t < h) gamma^t c_t + gamma^h W(o_h)``: what the horizon's end leaves to the seconds after
it (the washout's return, a slalom's next swing) is priced by the critic, whose gradient with respect to o_h reaches
the policy through the platform, instead of by a longer unroll whose gradients explode.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import optax
from brax.training.agents.ppo import networks as ppo_networks

from jaxmca import envelope, platform, ppo


def initial_params(env, config: ppo.PPOConfig, key):
    """(normaliser, policy, value) as Brax PPO initialises them (``ppo.fresh_params``), but the policy's output
    layer zero: the policy starts as the motionless MCA (Brax's near-zero means are biased: integrated as
    jerks, a bias of 0.01 drives the cockpit out of its envelope within seconds), and the gradient still
    reaches every layer through the output layer's. The normaliser is the identity, which APG keeps: the
    observation is scaled to order 1 already (``cueing.fixed_scale``), and statistics of the motionless
    start would blow up every platform entry. With ``shaping_washout_rate`` the policy also holds the washout it
    learns (``shaped_washout.LEARNED_WASHOUT``), at first its env's."""
    normalizer, policy, value = ppo.fresh_params(config, env.robot, key)
    layers = policy["params"]
    last = "Dense_0" if "Dense_0" in layers else max(layers, key=lambda k: int(k.split("_")[-1]))
    policy = {**policy, "params": {**layers, last: jax.tree_util.tree_map(jnp.zeros_like, layers[last])}}
    if config.shaping_washout_rate:  # the washout it learns, from the one it shapes
        from jaxmca import shaped_washout

        policy[shaped_washout.LEARNED_WASHOUT] = shaped_washout.initial_learned_washout(jnp.float32)
    return normalizer, policy, value


def env_cost(policy_params, normalizer, es, env, networks, config: ppo.PPOConfig, value_params=None):
    """The objective (module note) of ``apg_horizon_steps`` steps of one env from ``es`` (an ``env.EnvState``) under
    the deterministic policy: the mean cost per step, or with ``apg_critic_discount`` the discounted cost and the
    critic ``value_params``' value of the last observation. Returns (objective, (the env state after the horizon,
    the mean of each reward term, of the barrier and of the tracking term, and the envelope exits)); with
    ``horizon_trace`` below, the per-step costs too."""
    objective, (final, figures, _) = horizon_trace(policy_params, normalizer, es, env, networks, config, value_params)
    return objective, (final, figures)


def horizon_trace(policy_params, normalizer, es, env, networks, config: ppo.PPOConfig, value_params=None):
    """``env_cost`` with, third in its auxiliary output, the horizon's trace for the critic (``critic_targets``):
    the cost of each step (h,), the observation before each step and after the last (h + 1, n) and whether each
    step ended its episode (h,)."""
    policy = ppo_networks.make_inference_fn(networks)((normalizer, policy_params), deterministic=True)
    env = env.for_policy(policy_params)
    bands = barrier_bands(config)

    def body(carry, _):
        es, previous, has_previous = carry
        obs = env._observe(es)
        action = policy(obs.astype(jnp.float32), jax.random.PRNGKey(0))[0].astype(obs.dtype)
        step = env.transition(es, action, end_on_exit=config.apg_end_on_exit)
        rate = has_previous * jnp.mean(jnp.square(action - previous))  # zero on a horizon's or an episode's first step
        barrier = jnp.max(jnp.square(jnp.maximum(bands - env.envelope_margins(step.platform, step.felt), 0.0) / bands), axis=-1)
        # What the platform did, as an action (``platform.action_for_rates``), against what was asked: zero
        # unless the action left [-1, 1] or the limiter or the IK could not follow it.
        done = platform.action_for_rates(env.platform_config, es.platform, step.platform.head_acc_m_s2, step.platform.head_omega_rad_s, jnp)
        tracking = jnp.mean(jnp.square(done - action))
        size = jnp.mean(jnp.square(action))  # the network's own action (a residual's: what it adds to the base)
        jerk = jnp.mean(jnp.square(step.platform.qdd_rad_s2 - es.platform.qdd_rad_s2))
        cost = (-sum(step.terms.values()) + config.apg_barrier * barrier + config.apg_tracking * tracking + config.apg_action_weight * size
                + config.apg_action_rate_weight * rate + config.apg_joint_jerk_weight * jerk)
        logged = {f"reward/{k}": v for k, v in step.terms.items()} | {"barrier": barrier, "tracking": tracking, "action_size": size,
                                                                      "action_rate": rate, "joint_jerk": jerk,
                                                                      "envelope_exits": step.exited}
        restarted = jnp.logical_or(step.truncated, jnp.logical_and(step.exited, config.apg_end_on_exit))
        return (step.next, action, jnp.where(restarted, 0.0, 1.0).astype(has_previous.dtype)), (cost, logged, obs, restarted)

    zero = jnp.zeros((6,), es.platform.q_rad.dtype)
    (final, _, _), (costs, logged, observations, restarts) = jax.lax.scan(body, (es, zero, jnp.zeros((), zero.dtype)), None,
                                                                         length=config.apg_horizon_steps)
    last_obs = env._observe(final)
    trace = {"costs": costs, "observations": jnp.concatenate([observations, last_obs[None]]), "restarts": restarts}
    if config.apg_critic_discount is None:
        return jnp.mean(costs), (final, _pooled(logged), trace)
    gamma = config.apg_critic_discount
    weights = (1.0 - gamma) * gamma ** jnp.arange(config.apg_horizon_steps, dtype=costs.dtype)
    terminal = critic_value(networks, normalizer, value_params, last_obs).astype(costs.dtype)
    return jnp.sum(weights * costs) + gamma ** config.apg_horizon_steps * terminal, (final, _pooled(logged), trace)


def critic_value(networks, normalizer, value_params, observations):
    """The critic's W (the discounted mean cost per step) of ``observations`` (..., n)."""
    return networks.value_network.apply(normalizer, value_params, observations.astype(jnp.float32))


def critic_targets(values, costs, restarts, gamma: float, lam: float):
    """TD(lambda) targets of W for one horizon: ``values`` (h + 1,) the critic's W of the observations before
    each step and after the last, ``costs`` (h,), ``restarts`` (h,) where a step ended its episode (the next
    observation is a fresh window's: the target then bootstraps from the ended step's own W, the nearest to the
    state the episode ended in). ``y_t = (1 - gamma) c_t + gamma ((1 - lam) W_(t+1) + lam y_(t+1))``, y_h = W_h."""

    def back(following, inputs):
        cost, value_next, restarted, value_now = inputs
        value_next = jnp.where(restarted, value_now, value_next)
        following = jnp.where(restarted, value_now, following)
        target = (1.0 - gamma) * cost + gamma * ((1.0 - lam) * value_next + lam * following)
        return target, target

    _, targets = jax.lax.scan(back, values[-1], (costs, values[1:], restarts, values[:-1]), reverse=True)
    return targets


def barrier_bands(config: ppo.PPOConfig):
    """The barrier's ``b`` for each bound of ``envelope.MARGIN_NAMES`` (7,): ``apg_barrier_margin``,
    ``apg_barrier_tilt_margin`` for roll and pitch and ``apg_barrier_head_margin`` for the head box where set."""
    bands = [config.apg_barrier_margin] * len(envelope.MARGIN_NAMES)
    for names, band in ((("roll", "pitch"), config.apg_barrier_tilt_margin), (("head_x", "head_y", "head_z"), config.apg_barrier_head_margin)):
        if band is not None:
            for name in names:
                bands[envelope.MARGIN_NAMES.index(name)] = band
    return jnp.asarray(bands)


def horizon_cost(policy_params, normalizer, env_states, env, networks, config: ppo.PPOConfig, value_params=None):
    """``env_cost`` over a batch of env states: (the mean cost, (the env states after the horizon, the
    figures: means over the envs, exits summed))."""
    costs, (final, figures) = jax.vmap(lambda es: env_cost(policy_params, normalizer, es, env, networks, config, value_params))(env_states)
    return jnp.mean(costs), (final, _pooled(figures))


def clipped_gradient(policy_params, normalizer, env_states, env, networks, config: ppo.PPOConfig, value_params=None):
    """The gradient of ``horizon_cost``, with each env's own gradient clipped to the norm ``max_grad_norm``
    (and dropped if not finite) before the mean: one env that has left the envelope, where the limiter
    can make its gradient a billion times the others', cannot turn the update its way. Returns (gradient,
    (cost, the env states after the horizon, the figures, with the share of envs clipped, the horizons' traces
    (``horizon_trace``, a leading env axis)))."""
    limit = jnp.inf if config.max_grad_norm is None else config.max_grad_norm

    def one(es):
        (cost, (final, figures, trace)), grads = jax.value_and_grad(horizon_trace, has_aux=True)(
            policy_params, normalizer, es, env, networks, config, value_params)
        norm = optax.global_norm(grads)
        finite = jnp.isfinite(norm)
        scale = jnp.where(finite, jnp.minimum(1.0, limit / jnp.maximum(norm, 1e-30)), 0.0)
        grads = jax.tree_util.tree_map(lambda g: jnp.where(finite, g * scale, 0.0), grads)
        return grads, cost, final, figures | {"grad_norm": jnp.where(finite, norm, jnp.inf), "clipped": (scale < 1.0) * 1.0}, trace

    grads, costs, final, figures, traces = jax.vmap(one)(env_states)
    figures = _pooled(figures) | {"grad_norm": jnp.median(figures["grad_norm"])}
    return jax.tree_util.tree_map(lambda g: jnp.mean(g, axis=0), grads), (jnp.mean(costs), final, figures, traces)


def fit_critic(value_params, opt_state, optimizer, networks, normalizer, traces, config: ppo.PPOConfig):
    """``apg_critic_iterations`` Adam steps of the critic on the mean squared error to the TD(lambda) targets
    (``critic_targets``, from the critic before the first step) of a batch of horizons' ``traces``. Returns
    (value_params, opt_state, the figures: the critic's loss before and after, the targets' mean)."""
    gamma, lam = config.apg_critic_discount, config.apg_critic_lambda
    observations = jax.lax.stop_gradient(traces["observations"])
    costs = jax.lax.stop_gradient(traces["costs"]).astype(jnp.float32)
    values = critic_value(networks, normalizer, value_params, observations)
    targets = jax.vmap(lambda v, c, r: critic_targets(v, c, r, gamma, lam))(values, costs, traces["restarts"])

    def loss(params):
        return jnp.mean(jnp.square(critic_value(networks, normalizer, params, observations[:, :-1]) - targets))

    def iteration(carry, _):
        params, state = carry
        value, grads = jax.value_and_grad(loss)(params)
        updates, state = optimizer.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), value

    (value_params, opt_state), losses = jax.lax.scan(iteration, (value_params, opt_state), None, length=config.apg_critic_iterations)
    return value_params, opt_state, {"critic_loss": losses[0], "critic_loss_after": loss(value_params), "critic_target": jnp.mean(targets)}


def _pooled(figures: dict) -> dict:
    """Figures over steps or envs (the leading axis): exits summed, the others averaged."""
    return {k: (jnp.sum(v) if k == "envelope_exits" else jnp.mean(v)) for k, v in figures.items()}


def train(env, config: ppo.PPOConfig, num_timesteps: int, seed: int, progress_fn, policy_params_fn, restore_params=None):
    """Analytic policy gradients on ``env`` (a ``MotionCueingEnv``) for ``num_timesteps`` env steps from
    ``restore_params`` ((normaliser, policy, value); None: ``initial_params``, the motionless MCA); with
    ``apg_weight_average`` the policy checkpointed and returned is the weights' moving average; with
    ``apg_critic_discount`` the value network is trained as the critic (module note), the first
    ``apg_critic_warmup_updates`` updates the critic's alone (their steps counted). As ``ppo.train``,
    ``policy_params_fn(step, make_policy, params)`` is called at step 0 and every ``num_timesteps /
    num_evals`` steps (steps counted from this call's start), and ``progress_fn(step, metrics)`` with the
    training figures. Returns (make_policy, params, metrics)."""
    networks = ppo.networks(config, env.robot)
    make_policy = ppo_networks.make_inference_fn(networks)
    key = jax.random.PRNGKey(seed)
    key, k_init, k_env = jax.random.split(key, 3)
    normalizer, policy_params, value_params = initial_params(env, config, k_init) if restore_params is None else restore_params
    steps_per_update = config.num_envs * config.apg_horizon_steps
    updates = max(1, -(-num_timesteps // steps_per_update))
    rate = config.learning_rate
    if config.apg_final_learning_rate is not None:
        held = int(config.apg_decay_start_fraction * updates)
        cosine = optax.cosine_decay_schedule(rate, updates - held, alpha=config.apg_final_learning_rate / rate)
        rate = optax.join_schedules([optax.constant_schedule(rate), cosine], [held]) if held else cosine
    optimizer = optax.adam(rate)
    opt_state = optimizer.init(policy_params)
    states = jax.vmap(env._fresh)(jax.random.split(k_env, config.num_envs))

    decay = config.apg_weight_average
    critic = config.apg_critic_discount is not None
    critic_optimizer = optax.adam(config.apg_critic_learning_rate)
    critic_state = critic_optimizer.init(value_params)

    @jax.jit
    def update(policy_params, averaged, opt_state, value_params, critic_state, normalizer, states, train_actor):
        grads, (cost, final, figures, traces) = clipped_gradient(policy_params, normalizer, states, env, networks, config,
                                                                 value_params if critic else None)
        updates, new_opt_state = optimizer.update(grads, opt_state, policy_params)
        new_policy = optax.apply_updates(policy_params, updates)
        policy_params, opt_state = jax.tree_util.tree_map(lambda new, old: jnp.where(train_actor, new, old), (new_policy, new_opt_state),
                                                          (policy_params, opt_state))
        averaged = jax.tree_util.tree_map(lambda a, p: decay * a + (1.0 - decay) * p, averaged, policy_params) if decay else policy_params
        figures = figures | {"cost": cost}
        if critic:
            value_params, critic_state, critic_figures = fit_critic(value_params, critic_state, critic_optimizer, networks, normalizer,
                                                                    traces, config)
            figures = figures | critic_figures
        return policy_params, averaged, opt_state, value_params, critic_state, jax.lax.stop_gradient(final), figures

    evaluate_every = max(1, updates // max(config.num_evals - 1, 1))
    params = (normalizer, policy_params, value_params)
    policy_params_fn(0, make_policy, params)
    clock, last, figures, averaged = time.perf_counter(), 0, {}, policy_params
    for index in range(1, updates + 1):
        train_actor = jnp.asarray(not critic or index > config.apg_critic_warmup_updates)
        policy_params, averaged, opt_state, value_params, critic_state, states, figures = update(
            policy_params, averaged, opt_state, value_params, critic_state, normalizer, states, train_actor)
        if index % evaluate_every == 0 or index == updates:
            step = index * steps_per_update
            jax.block_until_ready(policy_params)
            now = time.perf_counter()
            metrics = {f"training/{k}": float(v) for k, v in figures.items()} | {
                "training/sps": (index - last) * steps_per_update / max(now - clock, 1e-9)}
            progress_fn(step, metrics)
            params = (normalizer, averaged, value_params)
            policy_params_fn(step, make_policy, params)
            clock, last = time.perf_counter(), index
    return make_policy, (normalizer, averaged, value_params), {k: float(v) for k, v in figures.items()}
