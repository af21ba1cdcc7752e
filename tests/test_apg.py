"""Analytic policy gradients (``jaxmca.apg``): gradients through the platform are finite and right, a policy
file converts to the networks it came from, and an ``algo="apg"`` run trains, selects, exports and resumes."""

import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from test_training import ROOT, train_cmd

from jaxmca import apg, cueing, envelope, export, ppo, so3
from jaxmca.cueing import RewardWeights
from jaxmca.deploy import policy_file
from jaxmca.env import MotionCueingEnv
from jaxmca.policies import SHIPPED_POLICY
from jaxmca.reference.datasets import simulate_split


@pytest.fixture(scope="module")
def env():
    refs = np.stack([log.cues for log in simulate_split("validation")[:4]])
    return MotionCueingEnv(refs, reward_weights=RewardWeights(f=1.0, omega=5.0, r=1.0, perceived=0.01), window_steps=300)


def test_log_map_has_the_identity_as_its_derivative_at_rest():
    """At R = I the rotation vector of exp(w) is w to first order; sqrt at 0 once made this gradient NaN."""
    jac = jax.jacfwd(lambda w: so3.log_map(so3.exp_map(w, jnp), jnp))(jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(jac), np.eye(3), atol=1e-12)
    grad = jax.grad(lambda w: jnp.sum(so3.log_map(so3.exp_map(w, jnp), jnp) ** 2))(jnp.zeros(3))
    np.testing.assert_array_equal(np.asarray(grad), 0.0)


def test_the_horizon_cost_gradient_matches_finite_differences(env):
    """The back-propagated gradient of a 40-step cost against a central difference along a random direction
    in the policy's weights, from a perturbed start (the limiter and the IK active, the platform moving)."""
    config = ppo.PPOConfig(algo="apg", num_envs=3, apg_horizon_steps=40, policy_hidden=(16, 16), apg_barrier=1.0, apg_barrier_margin=1.0)
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = ppo.fresh_params(config, env.robot, jax.random.PRNGKey(0))  # Brax's init: biased, moving
    policy = jax.tree_util.tree_map(lambda x: x * 30.0 if x.ndim == 2 and x.shape[1] == 6 else x, policy)  # actions of order 0.1
    states = jax.vmap(env._fresh)(jax.random.split(jax.random.PRNGKey(1), config.num_envs))

    def cost(p):
        return apg.horizon_cost(p, normalizer, states, env, networks, config)[0]

    def along(p, direction):
        grads = jax.grad(cost)(p)
        return sum(float(jnp.vdot(g, d)) for g, d in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(direction)))

    leaves, tree = jax.tree_util.tree_flatten(policy)
    keys = jax.random.split(jax.random.PRNGKey(2), len(leaves))
    direction = jax.tree_util.tree_unflatten(tree, [jax.random.normal(k, x.shape, jnp.float64) for k, x in zip(keys, leaves)])
    policy64 = jax.tree_util.tree_map(lambda p: p.astype(jnp.float64), policy)
    h = 1e-7  # small: the limiter, the clip and the perception threshold are kinks a larger step crosses (1e-3: 0.5 % off)
    numeric = (float(cost(jax.tree_util.tree_map(lambda p, d: p + h * d, policy64, direction)))
               - float(cost(jax.tree_util.tree_map(lambda p, d: p - h * d, policy64, direction)))) / (2 * h)
    assert abs(numeric) > 1e-6
    assert along(policy64, direction) == pytest.approx(numeric, rel=1e-3)
    assert along(policy, direction) == pytest.approx(numeric, rel=1e-2)  # the float32 network, as trained
    # The training step's gradient: without a norm limit it is this gradient; with one, no env's share exceeds it.
    unclipped, (mean_cost, _, _, _) = apg.clipped_gradient(policy64, normalizer, states, env, networks, config.replace(max_grad_norm=None))
    for a, b in zip(jax.tree_util.tree_leaves(unclipped), jax.tree_util.tree_leaves(jax.grad(cost)(policy64))):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-9)  # summed in another order
    assert float(mean_cost) == pytest.approx(float(cost(policy64)), rel=1e-12)
    clipped, (_, _, figures, _) = apg.clipped_gradient(policy64, normalizer, states, env, networks, config.replace(max_grad_norm=1e-3))
    assert float(figures["clipped"]) == 1.0 and float(optax.global_norm(clipped)) <= 1e-3 * (1 + 1e-9)


def test_apg_starts_motionless(env):
    """``initial_params``: the output layer is zero, so the platform holds its pose exactly, and the cost still
    has a gradient to every layer."""
    config = ppo.PPOConfig(algo="apg", num_envs=2, apg_horizon_steps=20, policy_hidden=(16, 16))
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = apg.initial_params(env, config, jax.random.PRNGKey(0))
    states = jax.vmap(env._fresh)(jax.random.split(jax.random.PRNGKey(1), 2))
    obs = jax.vmap(env._observe)(states)
    action = ppo_action(networks, normalizer, policy, obs)
    np.testing.assert_array_equal(np.asarray(action), 0.0)
    grad = jax.grad(lambda p: apg.horizon_cost(p, normalizer, states, env, networks, config)[0])(policy)
    assert all(np.isfinite(np.asarray(g)).all() for g in jax.tree_util.tree_leaves(grad))
    assert np.abs(np.asarray(grad["params"]["Dense_0"]["kernel"])).max() > 0.0


def test_the_action_weight_pays_for_the_networks_own_action(env):
    """``apg_action_weight``: with the output layer a constant c (zero kernel, bias c), the network's action is c
    at every step, so the horizon cost grows by exactly weight * mean(c^2), and the logged size is mean(c^2)."""
    config = ppo.PPOConfig(algo="apg", num_envs=2, apg_horizon_steps=20, policy_hidden=(16, 16))
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = apg.initial_params(env, config, jax.random.PRNGKey(0))
    last = "Dense_0"  # the normal distribution's output layer (beside the MLP and the log std)
    bias = jnp.zeros_like(policy["params"][last]["bias"]).at[:6].set(jnp.array([0.01, -0.02, 0.0, 0.005, 0.01, 0.0]))
    policy = {**policy, "params": {**policy["params"], last: {**policy["params"][last], "bias": bias}}}
    states = jax.vmap(env._fresh)(jax.random.split(jax.random.PRNGKey(1), 2))
    size = float(jnp.mean(jnp.square(bias[:6])))
    plain, _ = apg.horizon_cost(policy, normalizer, states, env, networks, config)
    paid, (_, figures) = apg.horizon_cost(policy, normalizer, states, env, networks, config.replace(apg_action_weight=50.0))
    assert float(paid) - float(plain) == pytest.approx(50.0 * size, rel=1e-4)
    assert float(figures["action_size"]) == pytest.approx(size, rel=1e-4)


def test_the_barrier_has_its_own_band_for_the_tilt(env):
    """``apg_barrier_tilt_margin``: with the tilt's band 1 and the others' vanishing, the logged barrier is the mean over
    steps of the larger of (roll / 30 deg)^2 and (pitch / 30 deg)^2, from the head's rotation; with one band for all
    it is the barrier on the smallest margin, relu(b - envelope.margin)^2 / b^2."""
    config = ppo.PPOConfig(algo="apg", num_envs=1, apg_horizon_steps=30, policy_hidden=(16, 16), apg_barrier=1.0)
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = apg.initial_params(env, config, jax.random.PRNGKey(0))
    bias = jnp.zeros_like(policy["params"]["Dense_0"]["bias"]).at[:6].set(jnp.array([0.3, 0.0, 0.0, 0.6, -0.4, 0.0], jnp.float32))
    policy = {**policy, "params": {**policy["params"], "Dense_0": {**policy["params"]["Dense_0"], "bias": bias}}}
    es = env._fresh(jax.random.PRNGKey(1))

    def body(s, _):
        obs = env._observe(s)
        step = env.transition(s, ppo_action(networks, normalizer, policy, obs[None].astype(jnp.float32))[0].astype(obs.dtype), end_on_exit=False)
        return step.next, (step.platform.head_rot, step.margin)

    _, (rot, margin) = jax.lax.scan(body, es, None, length=config.apg_horizon_steps)
    rot0 = np.asarray(env.head_rot0)
    tilt = np.abs(so3.euler_zyx(np.swapaxes(rot0, -1, -2) @ np.asarray(rot), np)[:, :2]).max(axis=-1) / np.radians(30.0)
    assert tilt.max() > 0.01  # the constant action rolls and pitches the cockpit
    tilt_only = config.replace(apg_barrier_margin=1e-9, apg_barrier_tilt_margin=1.0)
    logged = apg.env_cost(policy, normalizer, es, env, networks, tilt_only)[1][1]["barrier"]
    assert float(logged) == pytest.approx(float(np.mean(tilt ** 2)), rel=1e-6)
    one_band = config.replace(apg_barrier_margin=1.0)
    logged = apg.env_cost(policy, normalizer, es, env, networks, one_band)[1][1]["barrier"]
    assert float(logged) == pytest.approx(float(np.mean(np.maximum(1.0 - np.asarray(margin), 0.0) ** 2)), rel=1e-9)
    with pytest.raises(ValueError, match="'apg_barrier_tilt_margin'"):
        ppo.preset("smoke", algo="apg", apg_barrier_tilt_margin=0.0)


def test_the_barrier_has_its_own_band_for_the_head_box():
    """``apg_barrier_head_margin`` sets ``b`` for head x, y and z alone, beside the tilt's band and the others'."""
    config = ppo.PPOConfig(algo="apg", apg_barrier_margin=0.5, apg_barrier_tilt_margin=0.2, apg_barrier_head_margin=0.25)
    bands = dict(zip(envelope.MARGIN_NAMES, np.asarray(apg.barrier_bands(config)).tolist()))
    assert bands == {"roll": 0.2, "pitch": 0.2, "yaw": 0.5, "head_x": 0.25, "head_y": 0.25, "head_z": 0.25, "f_z": 0.5}
    assert np.asarray(apg.barrier_bands(config.replace(apg_barrier_head_margin=None))).tolist() == [0.2, 0.2, 0.5, 0.5, 0.5, 0.5, 0.5]
    with pytest.raises(ValueError, match="'apg_barrier_head_margin'"):
        ppo.PPOConfig(algo="apg", apg_barrier_head_margin=1.5)


def test_the_action_rate_weight_pays_for_an_action_that_changes(env):
    """``apg_action_rate_weight``: a constant action (zero kernel) pays nothing; a network of the observation pays
    weight * the mean over the horizon's steps of mean((a_t - a_(t-1))^2), the first step zero, as an env stepped by
    hand gives it, and the window's end starts the count again."""
    config = ppo.PPOConfig(algo="apg", num_envs=1, apg_horizon_steps=25, policy_hidden=(16, 16))
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = apg.initial_params(env, config, jax.random.PRNGKey(0))
    last = policy["params"]["Dense_0"]
    constant = {**policy, "params": {**policy["params"], "Dense_0": {**last, "bias": last["bias"].at[:6].set(jnp.float32(0.02))}}}
    es = env._fresh(jax.random.PRNGKey(1))
    rated = config.replace(apg_action_rate_weight=40.0)
    assert float(apg.env_cost(constant, normalizer, es, env, networks, rated)[1][1]["action_rate"]) == 0.0
    kernel = 0.05 * jax.random.normal(jax.random.PRNGKey(2), last["kernel"].shape, last["kernel"].dtype)
    moving = {**policy, "params": {**policy["params"], "Dense_0": {**last, "kernel": kernel}}}
    es = dataclasses.replace(es, window_len=jnp.asarray(10, es.window_len.dtype))  # the episode restarts after 10 steps
    actions, s = [], es
    for _ in range(config.apg_horizon_steps):
        obs = env._observe(s)
        actions.append(np.asarray(ppo_action(networks, normalizer, moving, obs[None].astype(jnp.float32))[0], np.float64))
        s = env.transition(s, jnp.asarray(actions[-1], obs.dtype)).next
    changes = [np.mean(np.square(actions[t] - actions[t - 1])) for t in range(1, len(actions)) if t != 10]
    expected = sum(changes) / config.apg_horizon_steps
    assert expected > 0.0
    plain = float(apg.env_cost(moving, normalizer, es, env, networks, config)[0])
    paid, (_, figures) = apg.env_cost(moving, normalizer, es, env, networks, rated)
    assert float(figures["action_rate"]) == pytest.approx(expected, rel=1e-4)
    assert float(paid) - plain == pytest.approx(40.0 * expected, rel=1e-4)
    with pytest.raises(ValueError, match="'apg_action_rate_weight'"):
        ppo.preset("smoke", algo="apg", apg_action_rate_weight=-1.0)


def test_the_joint_jerk_weight_pays_for_the_change_of_the_joints_acceleration(env):
    """``apg_joint_jerk_weight``: the cost grows by weight * the mean over the horizon's steps of the mean over the
    joints of (qdd after the step - qdd before it)^2, as an env stepped by hand gives it (a constant action, so the
    platform's own response is all that changes)."""
    config = ppo.PPOConfig(algo="apg", num_envs=1, apg_horizon_steps=25, policy_hidden=(16, 16))
    networks = ppo.networks(config, env.robot)
    normalizer, policy, _ = apg.initial_params(env, config, jax.random.PRNGKey(0))
    last = policy["params"]["Dense_0"]
    policy = {**policy, "params": {**policy["params"], "Dense_0": {**last, "bias": last["bias"].at[:6].set(jnp.float32(0.02))}}}
    es, changes = env._fresh(jax.random.PRNGKey(1)), []
    s = es
    for _ in range(config.apg_horizon_steps):
        obs = env._observe(s)
        step = env.transition(s, ppo_action(networks, normalizer, policy, obs[None].astype(jnp.float32))[0].astype(obs.dtype))
        changes.append(np.mean(np.square(np.asarray(step.platform.qdd_rad_s2) - np.asarray(s.platform.qdd_rad_s2))))
        s = step.next
    expected = float(np.mean(changes))
    assert expected > 0.0
    plain = float(apg.env_cost(policy, normalizer, es, env, networks, config)[0])
    paid, (_, figures) = apg.env_cost(policy, normalizer, es, env, networks, config.replace(apg_joint_jerk_weight=30.0))
    assert float(figures["joint_jerk"]) == pytest.approx(expected, rel=1e-6)
    assert float(paid) - plain == pytest.approx(30.0 * expected, rel=1e-4)


def ppo_action(networks, normalizer, policy, obs):
    from brax.training.agents.ppo import networks as ppo_networks

    return ppo_networks.make_inference_fn(networks)((normalizer, policy), deterministic=True)(obs, jax.random.PRNGKey(0))[0]


def test_a_policy_file_becomes_the_networks_it_came_from(rng):
    """``export.start_params`` of the shipped policy: Brax's policy network answers any observation as the
    deployed NumPy policy does; exporting those params gives back the same file's network."""
    policy = policy_file.read(SHIPPED_POLICY)
    config = ppo.PPOConfig.from_dict(policy.metadata["training"]["ppo"])
    params = export.start_params(policy, config, policy.robot, policy.platform, jax.random.PRNGKey(0))
    obs = rng.normal(0.0, 1.0, (200, cueing.OBSERVATION_SIZE)) * policy.obs_std + policy.obs_mean
    brax_action = np.asarray(ppo_action(ppo.networks(config, policy.robot), params[0], params[1], jnp.asarray(obs, jnp.float32)))
    np.testing.assert_allclose(brax_action, policy.action(obs), atol=2e-5)  # float32 network against float64
    again = export.network_policy(params, config, policy.robot, policy.platform)
    for (k0, b0), (k1, b1) in zip(policy.layers, again.layers):
        np.testing.assert_allclose(k1, k0, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(b1, b0, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(again.obs_mean, policy.obs_mean, rtol=1e-6)
    np.testing.assert_allclose(again.obs_std, policy.obs_std, rtol=1e-6)
    with pytest.raises(ValueError, match="layer sizes"):
        export.start_params(policy, config.replace(policy_hidden=(64, 64)), policy.robot, policy.platform, jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="platform"):
        export.start_params(policy, config, policy.robot, policy.platform.replace(jerk_scale_m_s3=400.0), jax.random.PRNGKey(0))


@pytest.mark.parametrize("distribution", ["normal", "tanh_normal"])
def test_both_distributions_go_from_params_to_file_and_back(rng, robot, config, distribution):
    """Brax params of either distribution, exported and read back by ``start_params``: the same deterministic action."""
    settings = ppo.PPOConfig(policy_hidden=(16, 16), distribution=distribution)
    normalizer, policy_params, value = ppo.fresh_params(settings, robot, jax.random.PRNGKey(3))
    policy_params = jax.tree_util.tree_map(lambda x: x + 0.1 * jax.random.normal(jax.random.PRNGKey(4), x.shape, x.dtype), policy_params)
    filed = export.network_policy((normalizer, policy_params, value), settings, robot, config)
    back = export.start_params(filed, settings, robot, config, jax.random.PRNGKey(5))
    obs = jnp.asarray(rng.normal(0.0, 1.0, (50, cueing.OBSERVATION_SIZE)), jnp.float32)
    networks = ppo.networks(settings, robot)
    np.testing.assert_allclose(np.asarray(ppo_action(networks, back[0], back[1], obs)),
                               np.asarray(ppo_action(networks, normalizer, policy_params, obs)), atol=1e-6)
    np.testing.assert_allclose(filed.action(np.asarray(obs, np.float64)), np.asarray(ppo_action(networks, back[0], back[1], obs)), atol=1e-5)


def test_the_learning_rate_decays_to_its_final_value(env):
    """``apg_final_learning_rate``: Adam's steps shrink with the cosine decay over the run's updates (4 here:
    the last at 15 % of the first's rate): each step is the constant rate's, times the schedule."""

    def update_sizes(**settings):
        config = ppo.PPOConfig(algo="apg", num_envs=2, apg_horizon_steps=10, policy_hidden=(16, 16), num_evals=5, **settings)
        kept = []
        apg.train(env, config, 80, 0, lambda *_: None, lambda step, make, params: kept.append(params[1]))
        moves = [optax.global_norm(jax.tree_util.tree_map(jnp.subtract, b, a)) for a, b in zip(kept[:-1], kept[1:])]
        return [float(m) for m in moves]

    constant, decayed = update_sizes(learning_rate=1e-3), update_sizes(learning_rate=1e-3, apg_final_learning_rate=1e-9)
    assert len(decayed) == 4 and decayed[0] == pytest.approx(constant[0], rel=1e-6)  # the same first step
    cosine = 0.5 * (1.0 + np.cos(np.pi * np.arange(4) / 4))  # 1, 0.85, 0.5, 0.15
    np.testing.assert_allclose(np.array(decayed) / np.array(constant), cosine, rtol=0.1)
    late = update_sizes(learning_rate=1e-3, apg_final_learning_rate=1e-9, apg_decay_start_fraction=0.5)  # 2 updates held, then 2 of cosine
    np.testing.assert_allclose(np.array(late[:2]) / np.array(constant[:2]), 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.array(late[2:]) / np.array(constant[2:]), [1.0, 0.5], rtol=0.1)


def test_the_weight_average_is_what_the_checkpoints_hold(env):
    """``apg_weight_average``: Adam moves the same weights as without it, and each checkpoint (one per update
    here) is their exponential moving average from the start, which a run without it checkpoints as they are."""

    def checkpoints(**settings):
        config = ppo.PPOConfig(algo="apg", num_envs=2, apg_horizon_steps=10, policy_hidden=(16, 16), num_evals=5, learning_rate=1e-3, **settings)
        kept = []
        _, returned, _ = apg.train(env, config, 80, 0, lambda *_: None, lambda step, make, params: kept.append(params[1]))
        return kept, returned[1]

    plain, _ = checkpoints()
    averaged, returned = checkpoints(apg_weight_average=0.7)
    assert len(plain) == len(averaged) == 5
    expected = plain[0]
    for raw, got in zip(plain, averaged):
        expected = jax.tree_util.tree_map(lambda a, p: 0.7 * a + 0.3 * p, expected, raw)
        for e, g in zip(jax.tree_util.tree_leaves(expected), jax.tree_util.tree_leaves(got)):
            np.testing.assert_allclose(np.asarray(g), np.asarray(e), rtol=1e-5, atol=1e-9)
    assert float(optax.global_norm(jax.tree_util.tree_map(jnp.subtract, averaged[-1], plain[-1]))) > 0.1 * float(
        optax.global_norm(jax.tree_util.tree_map(jnp.subtract, plain[-1], plain[0])))  # the average lags the weights
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree_util.tree_leaves(returned), jax.tree_util.tree_leaves(averaged[-1])))
    with pytest.raises(ValueError, match="'apg_weight_average'"):
        ppo.preset("smoke", algo="apg", apg_weight_average=1.0)


def test_the_critic_targets_are_td_lambda_as_written_by_hand():
    """``critic_targets``: y_t = (1 - g) c_t + g ((1 - l) W_(t+1) + l y_(t+1)) from y_h = W_h, computed by a loop here;
    lambda 0 is the one-step target, lambda 1 the discounted costs bootstrapped at the horizon's end; where a step
    ends its episode, the target bootstraps from that step's own W."""
    rng = np.random.default_rng(3)
    values, costs = rng.normal(size=7), rng.uniform(0.0, 2.0, size=6)
    restarts = np.array([False, False, True, False, False, False])
    gamma = 0.9

    def by_hand(lam):
        targets, following = np.zeros(6), values[6]
        for t in reversed(range(6)):
            value_next = values[t] if restarts[t] else values[t + 1]
            following = values[t] if restarts[t] else following
            following = (1 - gamma) * costs[t] + gamma * ((1 - lam) * value_next + lam * following)
            targets[t] = following
        return targets

    for lam in (0.0, 0.6, 1.0):
        got = np.asarray(apg.critic_targets(jnp.asarray(values), jnp.asarray(costs), jnp.asarray(restarts), gamma, lam))
        np.testing.assert_allclose(got, by_hand(lam), rtol=1e-12)
    one_step = np.asarray(apg.critic_targets(jnp.asarray(values), jnp.asarray(costs), jnp.asarray(restarts), gamma, 0.0))
    np.testing.assert_allclose(one_step[3:], (1 - gamma) * costs[3:] + gamma * values[4:], rtol=1e-12)
    none = np.zeros(6, bool)
    monte_carlo = np.asarray(apg.critic_targets(jnp.asarray(values), jnp.asarray(costs), jnp.asarray(none), gamma, 1.0))
    expected = (1 - gamma) * sum(gamma**k * costs[k] for k in range(6)) + gamma**6 * values[6]
    assert monte_carlo[0] == pytest.approx(expected, rel=1e-12)


def test_the_critics_objective_is_the_discounted_cost_and_its_value_of_the_last_observation(env):
    """With ``apg_critic_discount`` an env's objective is (1 - g) sum_t g^t c_t + g^h W(o_h), from the same
    per-step costs as the plain mean and the critic's value of the observation the horizon ends in; the policy's
    gradient reaches through that observation (it differs from the discounted costs' alone)."""
    config = ppo.PPOConfig(algo="apg", num_envs=1, apg_horizon_steps=20, policy_hidden=(16, 16), value_hidden=(16, 16))
    networks = ppo.networks(config, env.robot)
    normalizer, policy, value = apg.initial_params(env, config, jax.random.PRNGKey(0))
    last = policy["params"]["Dense_0"]
    policy = {**policy, "params": {**policy["params"], "Dense_0": {**last, "kernel": 0.05 * jax.random.normal(jax.random.PRNGKey(2), last["kernel"].shape)}}}
    es = env._fresh(jax.random.PRNGKey(1))
    plain, (_, _, trace) = apg.horizon_trace(policy, normalizer, es, env, networks, config)
    costs = np.asarray(trace["costs"], np.float64)
    assert float(plain) == pytest.approx(costs.mean(), rel=1e-9)
    critic = config.replace(apg_critic_discount=0.9)
    objective, (final, _) = apg.env_cost(policy, normalizer, es, env, networks, critic, value)
    terminal = float(apg.critic_value(networks, normalizer, value, env._observe(final)))
    expected = 0.1 * sum(0.9**t * c for t, c in enumerate(costs)) + 0.9**20 * terminal
    assert float(objective) == pytest.approx(expected, rel=1e-5)
    np.testing.assert_array_equal(np.asarray(trace["observations"][-1]), np.asarray(env._observe(final)))

    def gradient(value_params):
        return jax.grad(lambda p: apg.env_cost(p, normalizer, es, env, networks, critic, value_params)[0])(policy)

    zero_value = jax.tree_util.tree_map(jnp.zeros_like, value)  # W = 0 everywhere: the discounted costs alone
    difference = optax.global_norm(jax.tree_util.tree_map(jnp.subtract, gradient(value), gradient(zero_value)))
    assert float(difference) > 1e-3 * float(optax.global_norm(gradient(zero_value)))


def test_the_critic_learns_the_mean_cost_of_a_constant_cost(env):
    """``fit_critic`` on horizons whose every step costs c (no episode ends): the discounted mean cost is c from
    every observation, and the critic's loss falls towards it."""
    config = ppo.PPOConfig(algo="apg", apg_horizon_steps=10, value_hidden=(16, 16), apg_critic_discount=0.9,
                           apg_critic_learning_rate=1e-2, apg_critic_iterations=200)
    networks = ppo.networks(config, env.robot)
    normalizer, _, value = apg.initial_params(env, config, jax.random.PRNGKey(0))
    obs = jax.vmap(lambda k: env._observe(env._fresh(k)))(jax.random.split(jax.random.PRNGKey(4), 22)).reshape(2, 11, -1)
    traces = {"observations": obs, "costs": jnp.full((2, 10), 3.0), "restarts": jnp.zeros((2, 10), bool)}
    optimizer = optax.adam(config.apg_critic_learning_rate)
    state = optimizer.init(value)
    fit = jax.jit(lambda v, s: apg.fit_critic(v, s, optimizer, networks, normalizer, traces, config))
    value, state, first = fit(value, state)
    assert float(first["critic_loss_after"]) < 0.1 * float(first["critic_loss"])  # fitted to its targets
    for _ in range(9):  # each call's targets come from the critic before it: they contract onto c
        value, state, figures = fit(value, state)
    assert float(figures["critic_target"]) == pytest.approx(3.0, abs=0.05)
    np.testing.assert_allclose(np.asarray(apg.critic_value(networks, normalizer, value, obs)), 3.0, atol=0.05)


def test_a_critic_run_trains_the_critic_and_holds_the_policy_while_it_warms_up(env):
    """``apg.train`` with a critic: during ``apg_critic_warmup_updates`` the checkpointed policy stays the start
    while the value network moves; after it the policy moves too."""
    config = ppo.PPOConfig(algo="apg", num_envs=2, apg_horizon_steps=10, policy_hidden=(16, 16), value_hidden=(16, 16), num_evals=5,
                           learning_rate=1e-3, apg_critic_discount=0.9, apg_critic_warmup_updates=2)
    kept, logged = [], []
    apg.train(env, config, 80, 0, lambda step, metrics: logged.append(metrics), lambda step, make, params: kept.append(params))
    assert len(kept) == 5 and "training/critic_loss" in logged[0]

    def moved(a, b):
        return float(optax.global_norm(jax.tree_util.tree_map(jnp.subtract, a, b)))

    assert moved(kept[1][1], kept[0][1]) == 0.0 and moved(kept[2][1], kept[0][1]) == 0.0  # updates 1, 2: the critic's alone
    assert moved(kept[1][2], kept[0][2]) > 0.0 and moved(kept[3][1], kept[2][1]) > 0.0
    with pytest.raises(ValueError, match="'apg_critic_discount'"):
        ppo.preset("smoke", algo="apg", apg_critic_discount=1.0)
    with pytest.raises(ValueError, match="'apg_critic_iterations'"):
        ppo.preset("smoke", algo="apg", apg_critic_discount=0.9, apg_critic_iterations=0)


def test_bad_apg_settings_fail_by_name():
    with pytest.raises(ValueError, match="'algo'"):
        ppo.preset("smoke", algo="sgd")
    with pytest.raises(ValueError, match="'apg_barrier_margin'"):
        ppo.preset("smoke", algo="apg", apg_barrier_margin=0.0)
    with pytest.raises(ValueError, match="'start_policy'"):
        ppo.preset("smoke", start_policy="shipped", warm_start="feedback_washout")
    with pytest.raises(ValueError, match="'apg_final_learning_rate'"):
        ppo.preset("smoke", algo="apg", apg_final_learning_rate=0.0)
    with pytest.raises(ValueError, match="'apg_decay_start_fraction'"):
        ppo.preset("smoke", algo="apg", apg_decay_start_fraction=1.0)
    assert ppo.preset("apg").algo == "apg" and ppo.PRESET_REWARD_WEIGHTS["apg"]["perceived"] > 0


def test_an_apg_run_trains_selects_exports_and_resumes(tmp_path):
    """``--set algo=apg`` on the smoke preset: checkpoints and their scores at every evaluation, the policy
    exported, a killed run resumed to the same evaluations; from a start policy that does not fit the run,
    a clear error before any training."""
    out = tmp_path / "apg"
    apg_cmd = train_cmd(out, "--set", 'algo="apg"', "--set", "apg_horizon_steps=16", "--set", "bank_every=45")
    subprocess.run(apg_cmd, check=True, cwd=ROOT, timeout=900, capture_output=True)
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(records) >= 3 and records[0]["step"] == 0 and all(np.isfinite(r["test_J"]) for r in records)
    training = [json.loads(line) for line in (out / "training_metrics.jsonl").read_text().splitlines()]
    assert training and all(np.isfinite(r["training/cost"]) and "training/reward/perceived" in r for r in training)
    assert (out / "policy.npz").exists()
    steps = sorted(r["step"] for r in records)
    # A run killed after its second evaluation: the later checkpoints and records gone; resumed, it trains on
    # from the last checkpoint to the full step count (its evaluations spread over the steps left, as PPO's).
    import shutil

    from jaxmca import run_folder, training

    kept = [r for r in records if r["step"] <= steps[1]]
    for step in steps[2:]:
        shutil.rmtree(run_folder.checkpoint_path(str(out), step))
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    run_folder.write_best(str(out), min(kept, key=training.selection_key))
    resumed = subprocess.run([sys.executable, "-m", "jaxmca.train", "--out", str(out), "--resume", "--no-progress"], cwd=ROOT, timeout=900,
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    again = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert again[:2] == kept and again[-1]["step"] == steps[-1] and all(np.isfinite(r["test_J"]) for r in again)
    assert [r["step"] for r in again] == sorted({r["step"] for r in again}) and len(again) > 2
    bad = subprocess.run(train_cmd(tmp_path / "bad", "--set", 'algo="apg"', "--set", 'start_policy="shipped"'), cwd=ROOT, timeout=600,
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "start_policy" in bad.stderr and "layer sizes" in bad.stderr


def test_ppo_starts_from_the_shipped_policy(tmp_path):
    """``start_policy="shipped"`` with PPO (the shipped network, the float64 platform as it was trained): the
    run's step-0 checkpoint scores on the test drive as the deployed NumPy MCA of the shipped file does."""
    from jaxmca import metrics
    from jaxmca.deploy import NumpyMCA
    from jaxmca.reference import datasets

    started = tmp_path / "started"
    done = subprocess.run(train_cmd(started, "--set", "bank_every=45", "--set", "policy_hidden=[256, 256]", "--set", "mirror_symmetric=true",
                                    "--set", 'start_policy="shipped"', "--set", "float64_platform=true", "--set", "adaptive_kl=null",
                                    "--set", "num_evals=2"), cwd=ROOT, timeout=900, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    first = json.loads((started / "metrics.jsonl").read_text().splitlines()[0])
    _, test = datasets.split_arrays(None, 0)
    _, felt = NumpyMCA.load(SHIPPED_POLICY).run_drive(test[0, :, :3], test[0, :, 3:])
    assert first["step"] == 0 and first["test_J"] == pytest.approx(float(metrics.objective(test[0], felt)), abs=1e-3)


def test_a_residual_apg_run_starts_at_its_base_washout(tmp_path):
    """``residual`` with APG (``--preset apg_residual``'s method on the smoke preset): no clone, the network's
    zero output is the base, so the run's step-0 checkpoint scores on the test drive as the deployed NumPy
    feedback washout alone does, and the exported file is a residual policy whose base is that washout."""
    from jaxmca import metrics, warm_start
    from jaxmca.deploy import NumpyMCA
    from jaxmca.reference import datasets

    out = tmp_path / "residual"
    done = subprocess.run(train_cmd(out, "--set", 'algo="apg"', "--set", "apg_horizon_steps=16", "--set", "bank_every=45",
                                    "--set", "residual=true", "--set", 'warm_start="feedback_washout_felt"', "--set", "float64_platform=true",
                                    "--set", "adaptive_kl=null", "--set", "num_evals=2"), cwd=ROOT, timeout=900, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((out / "warm_start.json").read_text())["clone"] is None
    first = json.loads((out / "metrics.jsonl").read_text().splitlines()[0])
    export.export_run(str(out), step=0, out=str(tmp_path / "start.npz"))
    start = policy_file.read(str(tmp_path / "start.npz"))
    assert start.variant == "residual" and start.base == warm_start.load_teacher(warm_start.TEACHER_FELT)
    _, test = datasets.split_arrays(None, 0)
    _, felt = NumpyMCA.load(str(tmp_path / "start.npz")).run_drive(test[0, :, :3], test[0, :, 3:])
    assert first["step"] == 0 and first["test_J"] == pytest.approx(float(metrics.objective(test[0], felt)), abs=1e-3)
