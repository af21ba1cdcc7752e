"""The shaped washout (``jaxmca.shaped_washout``, ``jaxmca.shaped_mca``) against the washout's own scan, and its
NumPy MCA against the training env."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import export, ppo
from jaxmca import shaped_washout as sw
from jaxmca.baselines import tune_washout, washout
from jaxmca.env import MotionCueingEnv, rollout_drives


@pytest.fixture(scope="module")
def drives():
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    logs = simulate_split("validation")
    return np.stack([ReferencePreprocessing().apply(logs[i]).cues[:900] for i in (5, 9)])  # a harsh braking, a slalom


@pytest.fixture(scope="module")
def env(drives):
    return sw.ShapedWashoutEnv(MotionCueingEnv(drives, window_steps=400), tune_washout.load_tuned(tune_washout.TUNED_FELT))


def test_a_zero_shaping_is_the_washout_and_a_constant_one_the_washout_of_shifted_cues(env, drives):
    zero = lambda obs: jnp.zeros(obs.shape[:-1] + (6,))  # noqa: E731
    felt = jax.jit(lambda r: rollout_drives(env, zero, r)[0])(jnp.asarray(drives))
    own = jax.jit(jax.vmap(lambda r: washout.rollout(env.robot, env.platform_config, env.params, r)[0]))(jnp.asarray(drives))
    np.testing.assert_allclose(np.asarray(felt), np.asarray(own), atol=1e-9)
    assert np.ptp(np.asarray(felt)[..., :2]) > 1.0  # the washout moves the driver on these drives

    action = np.array([0.5, -0.25, 0.0, 0.0, 0.0, 2.0])  # the last entry clips to 1
    shift = np.concatenate([env.shaping.f_scale_m_s2 * action[:3], env.shaping.omega_scale_rad_s * np.minimum(action[3:], 1.0)])
    constant = lambda obs: jnp.broadcast_to(jnp.asarray(action), obs.shape[:-1] + (6,))  # noqa: E731
    felt = jax.jit(lambda r: rollout_drives(env, constant, r)[0])(jnp.asarray(drives))
    own = jax.jit(jax.vmap(lambda r: washout.rollout(env.robot, env.platform_config, env.params, r)[0]))(jnp.asarray(drives + shift))
    np.testing.assert_allclose(np.asarray(felt), np.asarray(own), atol=1e-9)


def test_a_smoothed_constant_action_shapes_the_cues_by_its_step_response(env, drives):
    """``Shaping.action_smoothing`` b: a constant action c, from zero at the drive's start, shapes step t's cues by
    c (1 - b^(t+1)) (a first-order low-pass's step response), so the felt cues are the washout's of the cues shifted
    so; and a network that alternates its action from step to step shapes them by (1 - b) / (1 + b) of it once settled."""
    smooth = sw.ShapedWashoutEnv(env, env.params, dataclasses.replace(env.shaping, action_smoothing=0.7))
    action = np.array([0.5, -0.25, 0.0, 0.2, 0.0, -2.0])  # the last entry clips to -1
    constant = lambda obs: jnp.broadcast_to(jnp.asarray(action), obs.shape[:-1] + (6,))  # noqa: E731
    felt = jax.jit(lambda r: rollout_drives(smooth, constant, r)[0])(jnp.asarray(drives))
    scale = np.repeat([env.shaping.f_scale_m_s2, env.shaping.omega_scale_rad_s], 3)
    response = 1.0 - 0.7 ** np.arange(1, drives.shape[1] + 1)
    shifted = drives + response[:, None] * scale * np.clip(action, -1.0, 1.0)
    own = jax.jit(jax.vmap(lambda r: washout.rollout(env.robot, env.platform_config, env.params, r)[0]))(jnp.asarray(shifted))
    np.testing.assert_allclose(np.asarray(felt), np.asarray(own), atol=1e-6)  # the shift's rounding, through the limiter's clamps
    unsmoothed = jax.jit(lambda r: rollout_drives(env, constant, r)[0])(jnp.asarray(drives))
    assert np.abs(np.asarray(unsmoothed) - np.asarray(felt)).max() > 0.05  # the step response is felt at the start

    counter = {"sign": 1.0}
    steps = 60
    (filters, applied), state = smooth.drive_start(jnp.float64), smooth._rest
    for t in range(steps):  # a network answering +1, -1, +1, ...: the applied action settles to +-(1 - b) / (1 + b)
        (filters, applied), state, _ = smooth.drive_step((filters, applied), state, jnp.asarray(drives[0, t]), None,
                                                         jnp.full(6, counter["sign"]))
        counter["sign"] *= -1.0
    assert np.abs(np.asarray(applied)) == pytest.approx(np.full(6, 0.3 / 1.7), rel=1e-6)
    with pytest.raises(ValueError, match="'action_smoothing'"):
        sw.Shaping(action_smoothing=1.0)
    with pytest.raises(ValueError, match="'shaping_action_smoothing'"):
        ppo.preset("smoke", shaping_action_smoothing=-0.1)


def test_the_env_steps_as_the_rollout_and_restarts_the_filters_with_the_window(env, drives):
    """From a fresh state at a drive's start, ``transition`` under zero action follows the washout's own run."""
    start = env._fresh(jax.random.PRNGKey(0))
    es = dataclasses.replace(start.env, t=jnp.zeros((), jnp.int32), window_len=jnp.asarray(400, jnp.int32))
    state = sw.ShapedState(es, start.filters, start.applied_action)
    step = jax.jit(lambda s: env.transition(s, jnp.zeros(6)))
    felt = []
    for _ in range(400):
        out = step(state)
        felt.append(np.concatenate([out.felt.specific_force_m_s2, out.felt.omega_rad_s]))
        state = out.next
    stored = drives[int(es.drive), :400].astype(np.float32).astype(np.float64)  # the env keeps its drives in float32
    own = np.asarray(washout.rollout(env.robot, env.platform_config, env.params, jnp.asarray(stored))[0])
    np.testing.assert_allclose(np.array(felt), own, atol=1e-9)
    assert int(state.env.window_step) == 0 and all(np.all(np.asarray(x) == 0) for x in jax.tree_util.tree_leaves(state.filters))


def test_a_network_blind_to_accelerations_sees_zeros_there_in_the_env_and_the_deployed_mca(robot, config, drives, rng):
    """``Shaping.observe_accelerations`` 0: the env's and the NumPy MCA's observations of one moving platform are
    the same, with the joints' and the head's accelerations zero and every other entry as a seeing network's."""
    from jaxmca import cueing
    from jaxmca.shaped_mca import ShapedWashoutMCA

    seeing = small_shaped_policy(robot, config, rng, perceived=True)
    *hidden, (weights, bias) = seeing.layers
    seeing = dataclasses.replace(seeing, layers=[*hidden, (np.zeros_like(weights), np.zeros_like(bias))])  # both move as the washout alone
    blind = dataclasses.replace(seeing, shaping=sw.Shaping(observe_perceived=1, observe_accelerations=0).to_dict())
    mcas = [ShapedWashoutMCA(p) for p in (blind, seeing)]
    for mca in mcas:
        for t in range(120):  # the washout moves the platform on the braking's first 1.4 s
            mca.step(drives[0, t, :3], drives[0, t, 3:])
    ref = drives[0, 120]
    obs_blind, obs_seeing = (mca.observation(ref[:3], ref[3:]) for mca in mcas)
    parts_blind, parts_seeing = (cueing.observation_parts(robot, o[:cueing.OBSERVATION_SIZE]) for o in (obs_blind, obs_seeing))
    for name, _ in cueing.OBSERVATION_FIELDS:
        if name in ("qdd", "head_acc"):
            assert np.abs(parts_seeing[name]).max() > 1e-3 and np.all(parts_blind[name] == 0.0)
        else:
            np.testing.assert_array_equal(parts_blind[name], parts_seeing[name])
    np.testing.assert_array_equal(obs_blind[cueing.OBSERVATION_SIZE:], obs_seeing[cueing.OBSERVATION_SIZE:])
    env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400),
                              washout.WashoutParams.from_dict(blind.washout), sw.Shaping.from_dict(blind.shaping))
    state = jax.tree_util.tree_map(jnp.asarray, mcas[0].state)
    obs_env = env.drive_observation(state, jax.tree_util.tree_map(jnp.asarray, mcas[0].felt), jnp.asarray(ref),
                                    jnp.asarray(mcas[0].perceived_state))
    np.testing.assert_allclose(np.asarray(obs_env), obs_blind, atol=1e-12)
    with pytest.raises(ValueError, match="'observe_accelerations'"):
        sw.Shaping(observe_accelerations=2)


def small_shaped_policy(robot, config, rng, references_only=False, perceived=False, gate=(0.0, 0.0), follower_weight_power=0.0,
                        action_smoothing=0.0, follower_rotation_weight=1.0, follower_stop_fraction=0.0):
    """A shaped-washout policy with a small random network whose actions are of order 0.3; ``references_only``:
    blind to the platform's entries of the observation (no feedback through it, so no rounding grows);
    ``perceived``: it also observes the perceived error (``Shaping.observe_perceived``); ``gate``: the
    authority gate's (full, zero) margins and optionally its look-ahead (s) and the tilt's own (full, zero) margins; ``follower_weight_power``: the
    follower's IK weighting; ``action_smoothing``: the low-pass on its action; ``follower_rotation_weight``: the
    follower's IK weight on the orientation error (m/rad); ``follower_stop_fraction``: its braking towards the joint
    limits, a fraction of ``qdd_max``."""
    from jaxmca.deploy.policy_file import Policy

    shaping = sw.Shaping(observe_perceived=int(perceived), gate_full_margin=gate[0], gate_zero_margin=gate[1],
                         follower_weight_power=follower_weight_power, gate_lookahead_s=gate[2] if len(gate) > 2 else 0.0,
                         gate_tilt_full_margin=gate[3] if len(gate) > 3 else 0.0, gate_tilt_zero_margin=gate[4] if len(gate) > 4 else 0.0,
                         action_smoothing=action_smoothing, follower_rotation_weight_m_per_rad=follower_rotation_weight,
                         follower_stop_deceleration_fraction=follower_stop_fraction)
    n_in = shaping.observation_size
    sizes = [n_in, 16, 6]
    layers = [(rng.normal(0.0, 0.6 / np.sqrt(n), (n, m)), rng.normal(0.0, 0.05, m)) for n, m in zip(sizes[:-1], sizes[1:])]
    if references_only:
        layers[0][0][6:42] = 0.0
    return Policy(layers, "tanh", "mean", np.zeros(n_in), np.ones(n_in), robot, config,
                  washout=tune_washout.load_tuned(tune_washout.TUNED_FELT).to_dict(), shaping=shaping.to_dict())


@pytest.mark.parametrize("perceived, gate, power, smoothing, rotation, stop", [
    (False, (0.0, 0.0), 0.0, 0.0, 1.0, 0.0), (True, (0.0, 0.0), 0.0, 0.0, 1.0, 0.0), (False, (0.95, 0.7), 0.0, 0.0, 1.0, 0.0),
    (False, (0.95, 0.7, 0.5), 0.0, 0.0, 1.0, 0.0), (False, (0.0, 0.0), 2.0, 0.0, 1.0, 0.0), (False, (0.95, 0.7), 0.0, 0.7, 1.0, 0.0),
    (False, (0.95, 0.7, 0.5, 0.99, 0.9), 0.0, 0.0, 1.0, 0.0), (False, (0.0, 0.0), 2.0, 0.0, 10.0, 0.0), (False, (0.0, 0.0), 2.0, 0.0, 10.0, 0.02)],
    ids=["platform", "perceived", "gated", "gated_lookahead", "weighted_follower", "gated_smoothed", "gated_tilt_band", "rotation_weighted_follower",
         "stop_braking_follower"])
def test_the_numpy_mca_of_a_shaped_policy_steps_as_the_training_env(robot, config, drives, rng, tmp_path, perceived, gate, power, smoothing, rotation,
                                                                     stop):
    """The deployed NumPy MCA (no JAX) and the JAX env's whole-drive rollout, one policy: the same felt cues (a
    policy blind to the platform's entries, whose action the platform's rounding cannot change; ``perceived``: it
    sees the perceived error's memory besides, which the MCA and the env each track; ``gated``: an authority gate
    that acts on most steps of these drives, each computing it from its own platform and filters;
    ``gated_lookahead``: the gate also on the platform's pose 0.5 s ahead, which fades the network otherwise;
    ``weighted_follower``: the follower's IK weighted, which moves the platform otherwise than the unweighted one;
    ``gated_smoothed``: the gate and the low-pass on the action, which each carries from step to step;
    ``gated_tilt_band``: the tilt with a band of its own, which fades the network otherwise; ``rotation_weighted_follower``:
    the follower's IK paying for the orientation error 10 times the position's; ``stop_braking_follower``: besides, the
    follower braking towards the joint limits at 0.02 of ``qdd_max`` (so gently that it acts on these short drives), which
    slows the harsh braking's pitch otherwise)."""
    from jaxmca.deploy.policy_file import write
    from jaxmca.shaped_mca import load_mca

    policy = small_shaped_policy(robot, config, rng, references_only=True, perceived=perceived, gate=gate, follower_weight_power=power,
                                 action_smoothing=smoothing, follower_rotation_weight=rotation, follower_stop_fraction=stop)
    env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400),
                              washout.WashoutParams.from_dict(policy.washout), sw.Shaping.from_dict(policy.shaping))
    felt_jax = np.asarray(rollout_drives(env, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
    zero = np.asarray(rollout_drives(env, lambda obs: jnp.zeros(obs.shape[:-1] + (6,)), jnp.asarray(drives))[0])
    assert np.abs(felt_jax - zero).max() > 0.1  # the network changes what the driver feels
    path = str(tmp_path / "shaped.npz")
    write(path, policy)
    mca = load_mca(path)
    assert type(mca).__name__ == "ShapedWashoutMCA" and mca.policy.variant == "shaped"
    # The memory closes a loop through the platform, where rounding grows about tenfold per 100 steps, from 1e-12 at
    # first: 2e-6 by step 250 on one machine's XLA (benchmarks/jax_numpy_parting.py measures the growth).
    steps, atol = (400, 1e-5) if perceived else (None, 1e-6)
    for i, drive in enumerate(drives):
        q, felt = mca.run_drive(drive[:, :3], drive[:, 3:])
        np.testing.assert_allclose(felt[:steps], felt_jax[i, :steps], atol=atol)
        assert np.all(np.isfinite(q))
    if gate[0]:  # the gate acts: without it the same network moves the driver otherwise
        ungated = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params, sw.Shaping())
        felt_ungated = np.asarray(rollout_drives(ungated, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_ungated - felt_jax).max() > 0.05
    if len(gate) > 2:  # the look-ahead acts: the gate on the present poses alone moves the driver otherwise
        present = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                      dataclasses.replace(env.shaping, gate_lookahead_s=0.0))
        felt_present = np.asarray(rollout_drives(present, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_present - felt_jax).max() > 1e-3
    if len(gate) > 3:  # the tilt's band acts: the gate's one band for all bounds moves the driver otherwise
        one_band = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                       dataclasses.replace(env.shaping, gate_tilt_full_margin=0.0, gate_tilt_zero_margin=0.0))
        felt_one_band = np.asarray(rollout_drives(one_band, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_one_band - felt_jax).max() > 1e-3
    if smoothing:  # the low-pass acts: the same network unsmoothed moves the driver otherwise
        sharp = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                    dataclasses.replace(env.shaping, action_smoothing=0.0))
        felt_sharp = np.asarray(rollout_drives(sharp, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_sharp - felt_jax).max() > 1e-3
    if power:  # the weighting acts: the unweighted follower moves the same platform otherwise
        unweighted = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                         dataclasses.replace(env.shaping, follower_weight_power=0.0))
        felt_unweighted = np.asarray(rollout_drives(unweighted, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_unweighted - felt_jax).max() > 1e-3
    if rotation != 1.0:  # the orientation's weight acts: the follower weighting the pose error evenly moves the platform otherwise
        even = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                   dataclasses.replace(env.shaping, follower_rotation_weight_m_per_rad=1.0))
        felt_even = np.asarray(rollout_drives(even, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_even - felt_jax).max() > 1e-3
    if stop:  # the follower's own braking acts: the same follower braking at qdd_max alone moves the platform otherwise
        hard = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), env.params,
                                   dataclasses.replace(env.shaping, follower_stop_deceleration_fraction=0.0))
        felt_hard = np.asarray(rollout_drives(hard, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_hard - felt_jax).max() > 1e-3
    if perceived:  # the memory matters: the same network blind to it moves the driver otherwise
        blind = dataclasses.replace(policy, layers=[(policy.layers[0][0] * (np.arange(54) < 42)[:, None], policy.layers[0][1])] + policy.layers[1:])
        felt_blind = np.asarray(rollout_drives(env, lambda obs: blind.action(obs, jnp), jnp.asarray(drives))[0])
        assert np.abs(felt_blind - felt_jax).max() > 0.05


def test_the_numpy_mca_of_a_learnt_washout_steps_as_the_env_that_trained_it(robot, config, drives, rng, tmp_path):
    """``shaping_washout_rate``: the washout a policy's parameters hold (``learned_washout``), as the env trains with
    it (``for_policy``) and as export writes it into the policy file, moves the deployed NumPy MCA as it moved the env;
    its parameters are the start's times exp(rate * θ), and the gradient reaches most θs (a clip's
    limit only where it clips, a zero parameter never)."""
    from jaxmca import apg, run_folder
    from jaxmca.deploy.policy_file import write
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.shaped_mca import load_mca

    start = tune_washout.load_tuned(tune_washout.TUNED_FELT)
    ppo_config = ppo.PPOConfig(algo="apg", shaped_washout="washout_felt", shaping_washout_rate=30.0, num_envs=2, apg_horizon_steps=20,
                               policy_hidden=(16, 16), num_evals=2, learning_rate=1e-2, float64_platform=True, adaptive_kl=None)
    env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400), start, washout_rate=30.0)
    _, params, _ = apg.train(env, ppo_config, 80, 0, lambda *_: None, lambda *_: None)
    theta = {k: float(v) for k, v in params[1][sw.LEARNED_WASHOUT].items()}
    assert sum(abs(v) > 1e-3 for v in theta.values()) >= 8, theta  # Adam moves each θ by about the rate per update
    run_config = run_folder.RunConfig(ppo_config, env.reward_weights, 0, None, robot, config, ReferencePreprocessing())
    exported = export.policy_from_params(params, run_config, {}, shaped=(start, sw.Shaping()))
    for name, value in exported.washout.items():
        assert value == pytest.approx(getattr(start, name) * np.exp(30.0 * theta[name]), rel=1e-6)
    policy = dataclasses.replace(small_shaped_policy(robot, config, rng, references_only=True), washout=exported.washout)
    felt_jax = np.asarray(rollout_drives(env.for_policy(params[1]), lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
    felt_start = np.asarray(rollout_drives(env, lambda obs: policy.action(obs, jnp), jnp.asarray(drives))[0])
    assert np.abs(felt_jax - felt_start).max() > 1e-3  # the learnt washout moves the driver otherwise
    write(str(tmp_path / "learnt.npz"), policy)
    mca = load_mca(str(tmp_path / "learnt.npz"))
    for i, drive in enumerate(drives):
        np.testing.assert_allclose(mca.run_drive(drive[:, :3], drive[:, 3:])[1], felt_jax[i], atol=1e-6)
    with pytest.raises(ValueError, match="'shaping_washout_rate'"):
        ppo.preset("smoke", shaping_washout_rate=1.0)


def test_the_authority_gate_fades_the_network_out_between_its_margins_on_the_platform_and_the_suggested_pose(robot, config, tmp_path):
    """``authority`` against pose margins set by hand: the envelope's roll bound is 30 deg, so a roll of 30 (1 - m)
    deg has the relative margin m; the gate (0.4, 0.2) gives 1 above 0.4, 0 below 0.2 and the line between, on the
    smaller margin of the platform's pose and the washout's suggested one; with a look-ahead of 0.5 s, also on the
    pose that the platform's roll rate (about the cockpit's x axis) reaches in 0.5 s."""
    from jaxmca import platform
    from jaxmca.shaped_mca import authority
    from jaxmca.so3 import rot_zyx

    gate = sw.Shaping(gate_full_margin=0.4, gate_zero_margin=0.2)
    start = platform.initial_state(robot, config)
    origin, rot0 = start.head_pos_m, start.head_rot
    roll = lambda m: np.radians(30.0) * (1.0 - m)  # noqa: E731
    filters = lambda m: dataclasses.replace(washout.initial_state(), tilt_rad=np.array([roll(m), 0.0]))  # noqa: E731
    rolled = lambda m: start.replace(head_rot=rot_zyx(np.array([roll(m), 0.0, 0.0]), np) @ rot0)  # noqa: E731
    assert authority(gate, origin, rot0, start, washout.initial_state()) == pytest.approx(1.0)
    for m, share in [(0.5, 1.0), (0.3, 0.5), (0.25, 0.25), (0.1, 0.0)]:
        assert authority(gate, origin, rot0, start, filters(m)) == pytest.approx(share, abs=1e-9)
        assert authority(gate, origin, rot0, rolled(m), washout.initial_state()) == pytest.approx(share, abs=1e-9)
        assert authority(gate, origin, rot0, rolled(0.35), filters(m)) == pytest.approx(min(share, 0.75), abs=1e-9)
        # At neutral, rolling at the rate that reaches margin m in 0.5 s: only the look-ahead sees it.
        rolling = start.replace(head_omega_rad_s=rot0 @ np.array([roll(m) / 0.5, 0.0, 0.0]))
        assert authority(gate, origin, rot0, rolling, washout.initial_state()) == pytest.approx(1.0)
        ahead = dataclasses.replace(gate, gate_lookahead_s=0.5)
        assert authority(ahead, origin, rot0, rolling, washout.initial_state()) == pytest.approx(share, abs=1e-9)
        assert authority(ahead, origin, rot0, rolled(m), washout.initial_state()) == pytest.approx(share, abs=1e-9)  # at rest: as before
    shifted = start.replace(head_pos_m=origin + np.array([0.0, 0.7, 0.0]))  # the head box's 1 m laterally: margin 0.3
    assert authority(gate, origin, rot0, shifted, washout.initial_state()) == pytest.approx(0.5, abs=1e-9)
    sliding = start.replace(head_vel_m_s=np.array([0.0, 1.4, 0.0]))  # 0.7 m in 0.5 s
    assert authority(dataclasses.replace(gate, gate_lookahead_s=0.5), origin, rot0, sliding, washout.initial_state()) == pytest.approx(0.5, abs=1e-9)
    assert authority(sw.Shaping(), origin, rot0, shifted.replace(head_rot=rolled(0.0).head_rot), filters(0.0)) == 1.0  # no gate
    with pytest.raises(ValueError, match="gate_zero_margin < gate_full_margin"):
        sw.Shaping(gate_full_margin=0.2, gate_zero_margin=0.3)
    with pytest.raises(ValueError, match="gate_lookahead_s"):
        sw.Shaping(gate_full_margin=0.4, gate_zero_margin=0.2, gate_lookahead_s=-0.1)
    with pytest.raises(ValueError, match="shaping_gate_zero_margin"):
        ppo.PPOConfig(shaping_gate_full_margin=0.2, shaping_gate_zero_margin=0.2)
    run = ppo.PPOConfig(algo="apg", shaped_washout="washout_felt", shaping_gate_full_margin=0.4, shaping_gate_zero_margin=0.2,
                        shaping_gate_lookahead_s=0.3)
    assert sw.run_parts(str(tmp_path), run)[1] == dataclasses.replace(gate, f_scale_m_s2=3.0, gate_lookahead_s=0.3)  # the run's shaping


def test_the_gate_gives_the_tilt_and_the_head_box_bands_of_their_own(robot, config, tmp_path):
    """With ``gate_tilt_full_margin`` (0.2, 0.1) beside the gate's (0.4, 0.2): a roll to relative margin m (30 (1 - m)
    deg of the 30 deg bound) fades the network on the tilt's band alone, a lateral head shift to margin 0.3 (0.7 m of
    the 1 m box) still on the gate's, and the two together on the smaller share; with the head box's own band (0.25,
    0.15) too, the head on it; the run's config carries the bands to the shaping it writes, and a half-set or
    reversed band is refused."""
    from jaxmca import platform
    from jaxmca.shaped_mca import authority, gate_bands
    from jaxmca.so3 import rot_zyx

    banded = sw.Shaping(gate_full_margin=0.4, gate_zero_margin=0.2, gate_tilt_full_margin=0.2, gate_tilt_zero_margin=0.1)
    full, zero = gate_bands(banded)
    np.testing.assert_array_equal(full, [0.2, 0.2, 0.4, 0.4, 0.4, 0.4])
    np.testing.assert_array_equal(zero, [0.1, 0.1, 0.2, 0.2, 0.2, 0.2])
    start = platform.initial_state(robot, config)
    origin, rot0 = start.head_pos_m, start.head_rot
    rolled = lambda m, pitch=False: start.replace(head_rot=rot_zyx(np.radians(30.0) * (1.0 - m)  # noqa: E731
                                                                  * np.array([0.0, 1.0, 0.0] if pitch else [1.0, 0.0, 0.0]), np) @ rot0)
    for m, share in [(0.3, 1.0), (0.2, 1.0), (0.15, 0.5), (0.12, 0.2), (0.05, 0.0)]:
        assert authority(banded, origin, rot0, rolled(m), washout.initial_state()) == pytest.approx(share, abs=1e-9)
        assert authority(banded, origin, rot0, rolled(m, pitch=True), washout.initial_state()) == pytest.approx(share, abs=1e-9)
    shifted = start.replace(head_pos_m=origin + np.array([0.0, 0.7, 0.0]))
    assert authority(banded, origin, rot0, shifted, washout.initial_state()) == pytest.approx(0.5, abs=1e-9)
    assert authority(banded, origin, rot0, rolled(0.12).replace(head_pos_m=shifted.head_pos_m), washout.initial_state()) == pytest.approx(0.2, abs=1e-9)
    one_band = sw.Shaping(gate_full_margin=0.4, gate_zero_margin=0.2)
    assert authority(one_band, origin, rot0, rolled(0.3), washout.initial_state()) == pytest.approx(0.5, abs=1e-9)
    head_band = dataclasses.replace(banded, gate_head_full_margin=0.25, gate_head_zero_margin=0.15)  # the head box's own band too
    np.testing.assert_array_equal(gate_bands(head_band)[0], [0.2, 0.2, 0.4, 0.25, 0.25, 0.25])
    assert authority(head_band, origin, rot0, shifted, washout.initial_state()) == pytest.approx(1.0, abs=1e-9)
    lifted = start.replace(head_pos_m=origin + np.array([0.0, 0.0, 0.6 * 0.8]))  # 0.48 m of the 0.6 m box: margin 0.2
    assert authority(head_band, origin, rot0, lifted, washout.initial_state()) == pytest.approx(0.5, abs=1e-9)
    assert authority(banded, origin, rot0, lifted, washout.initial_state()) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="gate_head_full_margin"):
        dataclasses.replace(banded, gate_head_full_margin=0.1, gate_head_zero_margin=0.1)
    with pytest.raises(ValueError, match="shaping_gate_head_full_margin"):
        ppo.PPOConfig(shaping_gate_full_margin=0.4, shaping_gate_zero_margin=0.2, shaping_gate_head_zero_margin=0.1)
    with pytest.raises(ValueError, match="gate_tilt_full_margin"):
        sw.Shaping(gate_full_margin=0.4, gate_zero_margin=0.2, gate_tilt_full_margin=0.1, gate_tilt_zero_margin=0.2)
    with pytest.raises(ValueError, match="gate_tilt_full_margin"):
        sw.Shaping(gate_tilt_full_margin=0.2, gate_tilt_zero_margin=0.1)  # no gate to give a band to
    with pytest.raises(ValueError, match="shaping_gate_tilt_full_margin"):
        ppo.PPOConfig(shaping_gate_full_margin=0.4, shaping_gate_zero_margin=0.2, shaping_gate_tilt_full_margin=0.2)
    with pytest.raises(ValueError, match="shaping_gate_tilt_full_margin"):
        ppo.PPOConfig(shaping_gate_full_margin=0.4, shaping_gate_zero_margin=0.2, shaping_gate_tilt_full_margin=0.1,
                      shaping_gate_tilt_zero_margin=0.1)
    run = ppo.PPOConfig(algo="apg", shaped_washout="washout_felt", shaping_gate_full_margin=0.4, shaping_gate_zero_margin=0.2,
                        shaping_gate_tilt_full_margin=0.2, shaping_gate_tilt_zero_margin=0.1, shaping_gate_head_full_margin=0.25,
                        shaping_gate_head_zero_margin=0.15)
    assert sw.run_parts(str(tmp_path), run)[1] == dataclasses.replace(head_band, f_scale_m_s2=3.0)


def test_the_run_carries_the_followers_orientation_weights_to_its_shaping_and_refuses_bad_ones(tmp_path):
    """``shaping_follower_rotation_weight_m_per_rad``, ``shaping_follower_pitch_weight_m_per_rad`` and
    ``shaping_follower_stop_deceleration_fraction`` reach the shaping a run writes (what its export and the deployed MCA
    follow); a weight of 0 or less on every rotation, a negative one on the pitch, or a braking fraction outside [0, 1]
    is refused by name."""
    run = ppo.PPOConfig(algo="apg", shaped_washout="washout_felt", shaping_follower_rotation_weight_m_per_rad=2.0,
                        shaping_follower_pitch_weight_m_per_rad=3.0, shaping_follower_stop_deceleration_fraction=0.3)
    shaping = sw.run_parts(str(tmp_path), run)[1]
    assert (shaping.follower_rotation_weight_m_per_rad, shaping.follower_pitch_weight_m_per_rad) == (2.0, 3.0)
    assert shaping.follower_stop_deceleration_fraction == 0.3
    for bad in (-0.1, 1.5):
        with pytest.raises(ValueError, match="follower_stop_deceleration_fraction"):
            sw.Shaping(follower_stop_deceleration_fraction=bad)
        with pytest.raises(ValueError, match="shaping_follower_stop_deceleration_fraction"):
            ppo.PPOConfig(shaping_follower_stop_deceleration_fraction=bad)
    with pytest.raises(ValueError, match="follower_rotation_weight_m_per_rad"):
        sw.Shaping(follower_rotation_weight_m_per_rad=0.0)
    with pytest.raises(ValueError, match="follower_pitch_weight_m_per_rad"):
        sw.Shaping(follower_pitch_weight_m_per_rad=-1.0)
    with pytest.raises(ValueError, match="shaping_follower_rotation_weight_m_per_rad"):
        ppo.PPOConfig(shaping_follower_rotation_weight_m_per_rad=0.0)
    with pytest.raises(ValueError, match="shaping_follower_pitch_weight_m_per_rad"):
        ppo.PPOConfig(shaping_follower_pitch_weight_m_per_rad=-1.0)


def test_the_gate_keeps_a_network_that_tilts_the_cockpit_out_of_its_envelope_inside(env, drives):
    """A network at full authority (6 m/s^2, 0.6 rad/s) that always adds lateral force and roll rate takes the
    cockpit out of its envelope on the harsh braking and the slalom; with the gate (0.4, 0.2) the same network
    leaves it nowhere, while it still moves the driver (the gate does not simply switch it off)."""
    action = jnp.array([0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    push = lambda obs: jnp.broadcast_to(action, obs.shape[:-1] + (6,))  # noqa: E731
    zero = lambda obs: jnp.zeros(obs.shape[:-1] + (6,))  # noqa: E731
    results = {}
    for gate in [(0.0, 0.0), (0.4, 0.2)]:
        shaped = sw.ShapedWashoutEnv(MotionCueingEnv(drives, window_steps=400), env.params, sw.Shaping(6.0, 0.6, 0, *gate))
        results[gate] = [np.asarray(x) for x in jax.jit(lambda r: rollout_drives(shaped, push, r))(jnp.asarray(drives))]
    washout_alone = np.asarray(jax.jit(lambda r: rollout_drives(env, zero, r)[0])(jnp.asarray(drives)))
    assert np.all(results[(0.0, 0.0)][3].sum(axis=1) > 100)
    assert not results[(0.4, 0.2)][3].any()
    assert np.abs(results[(0.4, 0.2)][0][..., 1] - washout_alone[..., 1]).mean() > 0.3  # m/s^2 of lateral force it adds


def test_the_perceived_entries_mirror_with_their_channels():
    """``cueing.mirror_signs(..., perceived=True)``'s last 12 signs are those of the perceived error's channels,
    state by state: the vestibular model (linear, per channel) of a mirrored error is the mirrored memory."""
    from jaxmca import cueing, vestibular

    error = np.random.default_rng(3).normal(0.0, 0.5, (200, 6))
    obs_signs, action_signs = cueing.mirror_signs(np.ones(6), perceived=True)
    assert obs_signs.shape == (54,) and np.array_equal(obs_signs[:42], cueing.mirror_signs(np.ones(6))[0])

    def memory(e):
        state = vestibular.filter_start(e[0])
        for x in e:
            state = vestibular.perceived_step(state, x)[1]
        return cueing.perceived_observation(state)

    mirrored = memory(error * action_signs)  # the action's signs are the cues' (f, then omega)
    np.testing.assert_allclose(mirrored, obs_signs[42:] * memory(error), atol=1e-12)
    assert np.abs(memory(error)).max() > 1e-3


def test_a_shaped_policy_file_reads_back_and_is_refused_where_it_cannot_run(robot, config, rng, tmp_path):
    from jaxmca.deploy import NumpyMCA
    from jaxmca.deploy.policy_file import PolicyFileError, read, to_arrays, write

    policy = small_shaped_policy(robot, config, rng)
    write(tmp_path / "shaped.npz", policy)
    back = read(tmp_path / "shaped.npz")
    assert back.variant == "shaped" and back.washout == policy.washout and back.shaping == policy.shaping
    with pytest.raises(ValueError, match="shaped-washout"):
        NumpyMCA(back, backend="numpy")  # its network shapes cues, not jerks
    with pytest.raises(PolicyFileError, match="no compiled step"):
        export.with_compiled_step(back)
    with pytest.raises(PolicyFileError, match="42 -> 6 does not fit 54 -> 6"):  # it would observe what its network has no inputs for
        dataclasses.replace(policy, shaping=sw.Shaping(observe_perceived=1).to_dict())
    with pytest.raises(ValueError, match="observe_perceived"):
        sw.Shaping(observe_perceived=2)
    with pytest.raises(ValueError, match="observe_perceived.*shaped_washout"):
        ppo.PPOConfig(observe_perceived=True)
    entries = {k: v for k, v in to_arrays(policy).items() if not k.startswith("shaping/")}
    np.savez(tmp_path / "half.npz", **entries)
    with pytest.raises(PolicyFileError, match="half.npz.*shaping/"):
        read(tmp_path / "half.npz")


def test_a_shaped_apg_run_starts_at_its_washout_and_exports_a_shaped_policy(tmp_path):
    """``shaped_washout`` on the smoke preset, its network observing the perceived error (54 entries, mirrored):
    the run's step-0 checkpoint, exported, is the perception-tuned washout exactly (the deployed shaped MCA scores
    the test drive as the classical washout MCA does, and as the run's own selection did)."""
    import json
    import subprocess

    from test_training import ROOT, train_cmd

    from jaxmca import metrics
    from jaxmca.baselines.washout import WashoutMCA
    from jaxmca.reference import datasets
    from jaxmca.shaped_mca import load_mca

    out = tmp_path / "shaped"
    done = subprocess.run(train_cmd(out, "--set", 'algo="apg"', "--set", "apg_horizon_steps=16", "--set", "bank_every=45",
                                    "--set", 'shaped_washout="washout_felt"', "--set", "float64_platform=true", "--set", "adaptive_kl=null",
                                    "--set", "num_evals=2", "--set", "observe_perceived=true",
                                    "--set", "mirror_symmetric=true", "--set", "shaping_washout_rate=30", "--set", "learning_rate=3e-3"),
                            cwd=ROOT, timeout=900, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((out / "shaped_washout.json").read_text())["washout"] == tune_washout.load_tuned(tune_washout.TUNED_FELT).to_dict()
    first = json.loads((out / "metrics.jsonl").read_text().splitlines()[0])
    export.export_run(str(out), step=0, out=str(tmp_path / "start.npz"))
    mca = load_mca(str(tmp_path / "start.npz"))
    assert mca.shaping.observe_perceived == 1 and mca.policy.layers[0][0].shape[0] == 54 and mca.policy.mirror[0].shape == (54,)
    _, test = datasets.split_arrays(None, 0)
    _, felt = mca.run_drive(test[0, :, :3], test[0, :, 3:])
    washout_mca = WashoutMCA(mca.params, mca.robot, mca.config, backend="numpy")
    _, own = washout_mca_run(washout_mca, test[0])
    np.testing.assert_allclose(felt, own, atol=1e-9)
    assert first["step"] == 0 and first["test_perceived_error"] == pytest.approx(float(metrics.perceived_error(test[0], felt)), abs=1e-6)
    # The last checkpoint learnt its washout (``shaping_washout_rate``): its file carries it, and the deployed MCA
    # of that file scores the test drive as the run's selection did with the washout it trained.
    last = json.loads((out / "metrics.jsonl").read_text().splitlines()[-1])
    export.export_run(str(out), step=last["step"], out=str(tmp_path / "last.npz"))
    learnt = load_mca(str(tmp_path / "last.npz"))
    start = tune_washout.load_tuned(tune_washout.TUNED_FELT).to_dict()
    ratios = {k: v / start[k] for k, v in learnt.params.to_dict().items() if start[k]}
    assert max(abs(np.log(r)) for r in ratios.values()) > 0.01, ratios
    _, felt = learnt.run_drive(test[0, :, :3], test[0, :, 3:])
    # Within the float32 network's drift through the platform (2e-4 here); the start's washout under the same
    # network scores 0.76 against the learnt one's 1.19 (a smoke run's rate learns nothing good).
    assert last["test_perceived_error"] == pytest.approx(float(metrics.perceived_error(test[0], felt)), abs=2e-3)
    # Its start is still the washout it started from: the zeroed network on the washout the run was given.
    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import washout_alone

    assert washout_alone(policy_file.read(str(tmp_path / "last.npz"))).washout == start
    assert "washout_start" not in policy_file.read(str(tmp_path / "start.npz")).metadata


def washout_mca_run(mca, drive):
    from jaxmca.deploy import run_loop

    report = run_loop(mca, drive[:, :3], drive[:, 3:])
    return report.q_rad, report.felt


def test_the_shipped_shaped_policy_is_felt_safe_and_beats_its_washout_on_a_slalom():
    """On a validation slalom, where the washout's tilt lags (its score 1.08, worse than holding still), the shipped
    shaped policy stays inside every joint limit, renders the lateral force and scores clearly better than the
    washout it started from."""
    from safety import limit_violations

    from jaxmca import metrics
    from jaxmca.baselines.washout import WashoutMCA
    from jaxmca.policies import SHIPPED_SHAPED_POLICY
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.shaped_mca import load_mca

    mca = load_mca(SHIPPED_SHAPED_POLICY)
    start = tune_washout.load_tuned(tune_washout.TUNED_FELT)  # the washout it started from, whose parameters it learnt
    assert mca.policy.variant == "shaped" and mca.policy.metadata["washout_start"] == start.to_dict() and mca.params != start
    log = mca.preprocessing.apply(next(log for log in simulate_split("validation") if log.name == "slalom_3.csv"))
    q, felt = mca.run_drive(log.f_m_s2, log.omega_rad_s)
    _, own = washout_mca_run(WashoutMCA(start, mca.robot, mca.config, backend="numpy"), log.cues)
    assert limit_violations(mca.robot, mca.config.dt_s, np.vstack([mca.robot.q_neutral_rad, q])) == 0
    assert metrics.perceived_error(log.cues, felt) < metrics.perceived_error(log.cues, own) - 0.1
    assert metrics.amplitude_ratio(log.cues, felt)[1] > 0.1


def test_the_washout_alone_of_a_shaped_policy_is_its_washout_on_its_follower(robot, config, drives, rng, tmp_path):
    """``scripts/washout_alone.py``: the file it writes moves the driver as the policy's env under a zero action does
    (the washout on the policy's weighted follower), and it refuses a policy that shapes no washout."""
    import pathlib
    import runpy

    from jaxmca.deploy.policy_file import write
    from jaxmca.shaped_mca import load_mca

    script = runpy.run_path(str(pathlib.Path(__file__).resolve().parent.parent / "scripts" / "washout_alone.py"))
    policy = small_shaped_policy(robot, config, rng, follower_weight_power=2.0)
    write(str(tmp_path / "shaped.npz"), policy)
    assert script["main"]([str(tmp_path / "shaped.npz"), str(tmp_path / "alone.npz")]) == 0
    env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, robot=robot, platform_config=config, window_steps=400),
                              washout.WashoutParams.from_dict(policy.washout), sw.Shaping.from_dict(policy.shaping))
    zero = np.asarray(rollout_drives(env, lambda obs: jnp.zeros(obs.shape[:-1] + (6,)), jnp.asarray(drives[:1]))[0])
    _, felt = load_mca(str(tmp_path / "alone.npz"), backend="numpy").run_drive(drives[0, :, :3], drives[0, :, 3:])
    np.testing.assert_allclose(felt, zero[0], atol=1e-6)
    from jaxmca.shaped_mca import washout_alone

    pure = dataclasses.replace(policy, washout=None, shaping=None, layers=policy.layers[:-1] + [(np.zeros((16, 6)), np.zeros(6))])
    with pytest.raises(ValueError, match="not a shaped-washout one"):
        washout_alone(pure)
    write(str(tmp_path / "pure.npz"), pure)
    assert script["main"]([str(tmp_path / "pure.npz"), str(tmp_path / "none.npz")]) == 2 and not (tmp_path / "none.npz").exists()
