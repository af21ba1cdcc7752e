"""The warm start: its teacher file, the cloning, and a training run that starts from the clone."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import cueing, kinematics, metrics, ppo, warm_start
from jaxmca.env import MotionCueingEnv, objective_per_drive
from jaxmca.reference.datasets import simulate_split

ROOT = os.path.join(os.path.dirname(__file__), "..")


@pytest.fixture(scope="module")
def drives():
    return np.stack([log.cues for log in simulate_split("validation")])[[0, 4, 8, 12, 1, 13]].astype(np.float32)


def test_the_shipped_teacher_loads_within_its_bounds_and_a_bad_file_is_named(tmp_path):
    for path, objective in ((warm_start.TEACHER, "J"), (warm_start.TEACHER_FELT, "perceived")):
        teacher = warm_start.load_teacher(path)
        for name, (lo, hi) in warm_start.TEACHER_BOUNDS.items():
            assert lo <= getattr(teacher, name) <= hi
        assert json.loads(open(path).read())["tuning"].get("objective", "J") == objective
    bad = tmp_path / "teacher.json"
    bad.write_text('{"params": {"k_tilt": "steep"}}')
    with pytest.raises(ValueError, match="teacher.json: not a tuned-teacher file"):
        warm_start.load_teacher(str(bad))
    with pytest.raises(ValueError, match="warm_start"):
        ppo.preset("smoke", warm_start="washout")


def test_each_warm_start_name_has_its_teacher_and_a_fresh_run_takes_the_one_its_config_names(tmp_path):
    from jaxmca import run_folder

    assert set(warm_start.TEACHER_FILES) | {"nmpc"} == set(ppo.WARM_START_TEACHERS)  # "nmpc": the NMPC expert (imitation.nmpc_expert), no file
    for name, path in warm_start.TEACHER_FILES.items():
        run_dir = tmp_path / name
        run_dir.mkdir()
        run_folder.write_config(str(run_dir), run_folder.RunConfig(ppo.preset("smoke", warm_start=name)))
        assert warm_start.run_teacher(str(run_dir)) == warm_start.load_teacher(path)  # no warm_start.json yet
    assert warm_start.load_teacher(warm_start.TEACHER) != warm_start.load_teacher(warm_start.TEACHER_FELT)


def test_the_clone_acts_and_drives_like_its_teacher(drives):
    """Cloned from four drives (with DART noise), on two others: the same actions, and the same J in closed
    loop through the platform model, far below zero motion's."""
    train, test = drives[:4], drives[4:]
    config = ppo.preset("smoke", policy_hidden=(256, 256), warm_start="feedback_washout", warm_start_updates=1500, warm_start_batch=1024,
                        warm_start_noise=0.01)
    env = MotionCueingEnv(train, window_steps=200)
    teacher = warm_start.load_teacher()
    params, figures = warm_start.clone(env, config, warm_start.demonstrations(env, teacher, train, config.warm_start_noise), seed=0)
    assert figures["action_mse_after"] < 0.05 * figures["action_variance"]
    network = ppo.networks(config, env.robot)
    policy = lambda obs: jnp.clip(warm_start._mean(network.policy_network.apply(params[0], params[1], obs), 6), -1, 1)  # noqa: E731
    clone_j, _, _ = jax.jit(lambda r: objective_per_drive(env, policy, r))(jnp.asarray(test))
    teacher_j = warm_start.teacher_objective(env, test)(teacher)
    zero_j, _, _ = objective_per_drive(env, lambda obs: jnp.zeros(obs.shape[:-1] + (6,)), jnp.asarray(test))
    demo = warm_start.demonstrations(env, teacher, test)
    assert np.allclose(metrics.objective(test, demo.felt, np), teacher_j, atol=1e-4)
    assert np.all(np.abs(np.asarray(clone_j) - teacher_j) < 0.5), (clone_j, teacher_j)
    assert np.all(teacher_j < np.asarray(zero_j) - 1.0), (teacher_j, zero_j)


def test_value_targets_end_at_exits_and_skip_returns_cut_short_by_a_window():
    """By hand: rewards 1, discount 0.5 (horizon 2), an exit after step 2, a window end after step 5."""
    done = np.array([[0, 0, 1, 0, 0, 1, 0, 0]], bool)
    truncated = np.array([[0, 0, 0, 0, 0, 1, 0, 0]], bool)
    demo = warm_start.Demonstrations(np.zeros((1, 8, 42)), np.zeros((1, 8, 6)), np.ones((1, 8)), np.zeros((1, 8, 6)), done, truncated)
    returns, usable = warm_start.value_targets(demo, 0.5, 2.0)
    np.testing.assert_allclose(returns, 2.0 * np.array([1.75, 1.5, 1.0, 1.75, 1.5, 1.0, 1.5, 1.0]))
    # usable: not within 2 steps before the window's end (steps 4, 5) or the row's end (6, 7); the exit's are exact
    np.testing.assert_array_equal(usable, [True, True, True, True, False, False, False, False])


def test_env_demonstrations_follow_the_envs_episodes(drives):
    env = MotionCueingEnv(drives, window_steps=150, min_window_steps=50, perturbed_start_fraction=0.5)
    demo = warm_start.env_demonstrations(env, warm_start.load_teacher(), n_envs=8, steps=400, noise_std=0.01, seed=1)
    assert demo.observations.shape == (8, 400, 42) and demo.actions.shape == (8, 400, 6) and demo.done.shape == (8, 400)
    assert np.all(np.isfinite(demo.observations)) and np.all(np.abs(demo.actions) <= 1.0)
    assert np.all(demo.done[demo.truncated]) and demo.truncated.sum(axis=1).min() >= 2  # windows of <= 150 steps end
    starts = np.argwhere(demo.done[:, :-1]) + [0, 1]  # the step after an episode's end starts the next one
    at_neutral = np.all(demo.observations[starts[:, 0], starts[:, 1], 6:12] == 0.0, axis=1)  # q - q_neutral
    assert 0 < at_neutral.sum() < len(starts), "half the episodes start at a perturbed pose, the rest at neutral"


def test_a_run_with_the_warm_start_records_it_and_starts_from_the_clone(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "jaxmca.train", "--preset", "smoke", "--out", str(out), "--no-progress",
           "--set", 'warm_start="feedback_washout"', "--set", "warm_start_updates=50", "--set", "warm_start_batch=256",
           "--set", "imitation_coef=0.5"]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=900, capture_output=True)
    figures = json.loads((out / "warm_start.json").read_text())
    assert figures["teacher"] == "feedback_washout" and figures["updates"] == 50
    assert figures["action_mse_after"] < figures["action_mse_before"]
    assert (out / "policy.npz").exists()
    logged = [json.loads(line) for line in (out / "training_metrics.jsonl").read_text().splitlines()]
    imitation = [row["training/imitation_loss"] for row in logged if "training/imitation_loss" in row]
    assert imitation and all(np.isfinite(imitation)) and max(imitation) > 0


def test_the_imitation_term_is_the_mean_part_of_a_kl_to_the_teacher(drives):
    env = MotionCueingEnv(drives[:2], window_steps=100)
    config = ppo.preset("smoke", init_noise_std=0.05, warm_start="feedback_washout")
    network = ppo.networks(config, env.robot)
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo.losses import PPONetworkParams

    normaliser = running_statistics.init_state(specs.Array((env.observation_size,), jnp.dtype("float32")))
    params = PPONetworkParams(policy=network.policy_network.init(jax.random.PRNGKey(0)), value=None)
    obs = jax.random.normal(jax.random.PRNGKey(1), (7, env.observation_size))
    target = jnp.array([0.01, -0.02, 0.0, 0.03, 0.0, -0.05])
    mean = network.policy_network.apply(normaliser, params.policy, obs)[0]  # near zero at initialisation
    expected = 0.5 * np.mean(np.sum(((np.asarray(mean) - np.asarray(target)) / 0.05) ** 2, axis=-1))
    got = ppo.imitation_loss(network, params, normaliser, obs, lambda o: jnp.broadcast_to(target, o.shape[:-1] + (6,)), "normal")
    assert np.isclose(float(got), expected, rtol=1e-4)
    assert float(ppo.imitation_loss(network, params, normaliser, obs, lambda o: mean, "normal")) < 1e-10
    with pytest.raises(ValueError, match="imitation_coef"):
        ppo.preset("smoke", imitation_coef=1.0)


def test_the_teacher_acts_on_the_observation_alone(drives):
    env = MotionCueingEnv(drives[:2], window_steps=100)
    teacher = warm_start.load_teacher()
    demo = warm_start.demonstrations(env, teacher, drives[:2, :300], noise_std=0.02, seed=3)
    parts = cueing.observation_parts(env.robot, jnp.asarray(demo.observations), jnp)
    assert np.allclose(parts["f_ref"], drives[:2, :300, :3] - np.array(cueing.GRAVITY_C), atol=1e-5)  # unscaled, as observed
    assert np.allclose(parts["f_felt"][:, 1:] + np.array(cueing.GRAVITY_C), demo.felt[:, :-1, :3], atol=1e-4)  # felt on the last step
    again = warm_start.teacher_from_observation(env, teacher)(jnp.asarray(demo.observations))
    assert np.allclose(again, demo.actions, atol=1e-6) and np.abs(demo.actions).max() > 0.01


def test_stressed_drives_scale_the_deviation_from_rest_and_keep_rest():
    rest = np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0])
    drive = np.stack([rest, rest + [1.0, -2.0, 0.5, 0.1, 0.0, -0.2]])
    out = warm_start.stressed(drive, 1.5)
    np.testing.assert_allclose(out[0], rest)
    np.testing.assert_allclose(out[1], rest + 1.5 * np.array([1.0, -2.0, 0.5, 0.1, 0.0, -0.2]))


def test_teacher_scores_agree_with_the_env_rollout_and_the_penalties_count_exits(drives):
    """J and envelope exits from ``teacher_scores`` are the env rollout's; a teacher that tilts to 0.6 rad
    (past the envelope's 30 deg) is penalised for it in ``tune_teacher``'s objective."""
    env = MotionCueingEnv(drives[:2], window_steps=100)
    teacher = warm_start.load_teacher()
    scores = warm_start.teacher_scores(env, drives[:3, :1500])(teacher)
    j, exited, limited = scores["J"], scores["exits"], scores["limited"]
    policy = warm_start.teacher_from_observation(env, teacher)
    j_env, _, exited_env = objective_per_drive(env, policy, jnp.asarray(drives[:3, :1500]))
    np.testing.assert_allclose(j, j_env, atol=1e-4)
    np.testing.assert_array_equal(exited, exited_env)
    assert np.all((limited >= 0) & (limited <= 1))
    tilting = teacher.replace(k_tilt_pitch=1.0, k_tilt_roll=1.0, tilt_max_rad=0.6, tilt_rate_max_rad_s=0.2, tilt_gain_1_s=10.0)
    steady = np.tile([6.0, 0.0, 9.81, 0.0, 0.0, 0.0], (1, 600, 1))  # a sustained 6 m/s^2: tilt coordination goes to 0.6 rad
    exited = warm_start.teacher_scores(env, steady)(tilting)["exits"]
    assert exited.all()
    value, figures = warm_start.tuning_objective(env, steady, warm_start.TeacherTuning(10.0, 2.0, 1.5))(tilting)
    assert figures["drives"]["exits"] == 1 and figures["stressed"]["exits"] == 1
    limited = figures["drives"]["limited_fraction"] + figures["stressed"]["limited_fraction"]
    assert np.isclose(value, figures["drives"]["J"] + 2 * 10.0 + 2.0 * limited)


def test_the_rmse_bound_penalises_a_teacher_that_does_not_move_the_driver(drives):
    """A teacher with every gain 0 holds still: its f_x, f_y RMSE is zero motion's (ratio 1), and a bound
    of 0.5 adds the penalty times the excess 0.5; a bound of 1 adds nothing."""
    env = MotionCueingEnv(drives[:2], window_steps=100)
    still = warm_start.load_teacher().replace(k_f_x=0.0, k_f_y=0.0, k_f_z=0.0, k_tilt_pitch=0.0, k_tilt_roll=0.0, k_omega_roll=0.0,
                                                     k_omega_pitch=0.0, k_omega_yaw=0.0)
    refs = drives[:2, :600]
    bounded = warm_start.TeacherTuning(0.0, 0.0, 1.0, rmse_ratio_max=0.5, rmse_penalty=3.0)
    value, figures = warm_start.tuning_objective(env, refs, bounded)(still)
    assert np.isclose(figures["drives"]["rmse_f_xy_ratio"], 1.0)
    assert np.isclose(value, figures["drives"]["J"] + 3.0 * 0.5)
    value, figures = warm_start.tuning_objective(env, refs, bounded.__class__(0.0, 0.0, 1.0, rmse_ratio_max=1.0, rmse_penalty=3.0))(still)
    assert np.isclose(value, figures["drives"]["J"])


def test_the_perceived_objective_is_the_perception_score_plus_the_false_cue_penalty(drives):
    """Holding still scores 1 with no false cue; a teacher that pitches at 11 deg/s to render a steady
    braking makes a false pitch cue, and the objective adds the penalty per threshold unit above 1."""
    env = MotionCueingEnv(drives[:2], window_steps=100)
    teacher = warm_start.load_teacher()
    still = teacher.replace(k_f_x=0.0, k_f_y=0.0, k_f_z=0.0, k_tilt_pitch=0.0, k_tilt_roll=0.0, k_omega_roll=0.0, k_omega_pitch=0.0, k_omega_yaw=0.0)
    felt = warm_start.TeacherTuning(0.0, 0.0, 1.0, objective="perceived", false_cue_penalty=3.0)
    value, figures = warm_start.tuning_objective(env, drives[:2, :600], felt)(still)
    assert figures["drives"]["perceived_error"] == pytest.approx(1.0, abs=1e-6) and value == pytest.approx(1.0, abs=1e-6)
    tilting = teacher.replace(k_tilt_pitch=0.5, tilt_max_rad=0.4, tilt_rate_max_rad_s=0.2, tilt_gain_1_s=10.0)
    braking = np.tile([-5.0, 0.0, 9.81, 0.0, 0.0, 0.0], (1, 600, 1))
    false_cues = warm_start.teacher_scores(env, braking)(tilting)["false_cues"]
    assert false_cues[0, 4] > 1.0  # the pitch rate the car does not have
    value, figures = warm_start.tuning_objective(env, braking, felt)(tilting)
    assert value == pytest.approx(figures["drives"]["perceived_error"] + 3.0 * np.maximum(false_cues - 1.0, 0.0).sum(), rel=1e-9)
    with pytest.raises(ValueError, match="teacher objective 'felt'"):
        warm_start.tuning_objective(env, braking, warm_start.TeacherTuning(objective="felt"))


def test_the_random_search_keeps_the_best_inside_the_bounds_and_repeats_with_its_seed(drives):
    env = MotionCueingEnv(drives[:2], window_steps=100)
    refs = drives[:2, :300]
    start = warm_start.load_teacher()
    runs = [warm_start.tune_teacher(env, refs, 6, start, progress=False, method="random", seed=seed) for seed in (3, 3)]
    params, before, after, evaluations, _ = runs[0]
    assert after <= before and evaluations == 6
    for name, (low, high) in warm_start.TEACHER_BOUNDS.items():
        assert low <= getattr(params, name) <= high
    assert runs[1][0] == params and runs[1][2] == after
    with pytest.raises(ValueError, match="tuning method 'nelder'"):
        warm_start.tune_teacher(env, refs, 1, start, progress=False, method="nelder")


def test_stressed_demonstrations_are_added_to_the_clones_data(drives):
    env = MotionCueingEnv(drives[:2, :300], window_steps=100)
    config = ppo.preset("smoke", warm_start="feedback_washout", warm_start_updates=5, warm_start_batch=64)
    _, plain = warm_start.warm_start_params(env, config)
    _, more = warm_start.warm_start_params(env, config.replace(warm_start_stress_scale=1.3))
    assert plain["transitions"] == 2 * 300 and more["transitions"] == 2 * 2 * 300
    with pytest.raises(ValueError, match="warm_start_stress_scale"):
        config.replace(warm_start_stress_scale=0.0)


def test_another_actor_drives_and_the_teacher_labels_what_it_reaches(drives):
    """With an actor that holds still, the platform stays at rest (the felt cues are gravity and no
    rotation, as zero motion's), and every recorded action is the teacher's at the observation reached."""
    env = MotionCueingEnv(drives[:2], window_steps=100)
    teacher = warm_start.load_teacher()
    still = lambda obs: jnp.zeros(obs.shape[:-1] + (6,))  # noqa: E731
    demo = warm_start.demonstrations(env, teacher, drives[:2, :300], actor=still)
    rest_felt = np.concatenate([np.asarray(cueing.GRAVITY_C), np.zeros(3)])
    np.testing.assert_allclose(demo.felt, np.broadcast_to(rest_felt, demo.felt.shape), atol=1e-4)
    labels = warm_start.teacher_from_observation(env, teacher)(jnp.asarray(demo.observations))
    np.testing.assert_allclose(demo.actions, labels, atol=1e-6)
    assert np.abs(demo.actions).max() > 0.01  # the teacher would have moved
    taught = warm_start.demonstrations(env, teacher, drives[:2, :300])
    assert np.abs(taught.felt - demo.felt).max() > 0.02  # and the teacher's own run goes elsewhere (rest is within 1e-4)
    in_env = warm_start.env_demonstrations(env, teacher, n_envs=3, steps=50, actor=still)
    np.testing.assert_allclose(in_env.actions, warm_start.teacher_from_observation(env, teacher)(jnp.asarray(in_env.observations)), atol=1e-6)


def test_dagger_rounds_add_the_clones_own_states_to_its_data(drives):
    env = MotionCueingEnv(drives[:2, :300], window_steps=100)
    config = ppo.preset("smoke", warm_start="feedback_washout", warm_start_updates=5, warm_start_batch=64, warm_start_env_steps=10)
    _, plain = warm_start.warm_start_params(env, config)
    _, more = warm_start.warm_start_params(env, config.replace(warm_start_dagger_rounds=2))
    per_round = 2 * 300 + config.num_envs * 10
    assert plain["transitions"] == per_round and more["transitions"] == 3 * per_round
    assert plain["dagger"] == [] and [r["round"] for r in more["dagger"]] == [1, 2]
    assert all(np.isfinite(r["clone_train_J"]) and 0 <= r["clone_train_exits"] <= 2 for r in more["dagger"])
    with pytest.raises(ValueError, match="warm_start_dagger_rounds"):
        ppo.preset("smoke", warm_start_dagger_rounds=1)


def test_relabelled_observations_mix_references_and_platform_states_with_the_teachers_labels(drives):
    """Each copy keeps every demonstration step's platform part, takes its reference part from some step
    of the demonstrations, and carries the teacher's action for that observation; the clone fits it
    without value targets."""
    env = MotionCueingEnv(drives[:2], window_steps=200)
    teacher = warm_start.load_teacher()
    demos = [warm_start.demonstrations(env, teacher, drives[:2, :300], 0.01)]
    extra = warm_start.relabelled(env, teacher, demos, copies=2, seed=0)
    obs = demos[0].observations.reshape(-1, 42)
    new = extra.observations.reshape(-1, 42)
    assert new.shape == (2 * len(obs), 42) and extra.rewards is None
    np.testing.assert_array_equal(new[:, 6:], np.concatenate([obs[:, 6:]] * 2))
    references = {tuple(row) for row in obs[:, :6]}
    assert all(tuple(row) in references for row in new[:, :6])
    assert np.mean(np.all(new[:, :6] == np.concatenate([obs[:, :6]] * 2), axis=1)) < 0.05  # mixed, not copied
    labels = np.asarray(jax.jit(warm_start.teacher_from_observation(env, teacher))(jnp.asarray(new)))
    np.testing.assert_allclose(extra.actions.reshape(-1, 6), labels, atol=1e-7)
    jittered = warm_start.relabelled(env, teacher, demos, copies=2, seed=0, jitter=0.5).observations.reshape(-1, 42)
    moved = (jittered - new) / obs.std(axis=0)
    assert np.std(moved[:, 6:]) == pytest.approx(0.5, rel=0.05)  # every entry moved by half its std
    np.testing.assert_allclose(warm_start.relabelled(env, teacher, demos, copies=2, seed=0, jitter=0.5).actions.reshape(-1, 6),
                               np.asarray(jax.jit(warm_start.teacher_from_observation(env, teacher))(jnp.asarray(jittered))), atol=1e-7)
    config = ppo.preset("smoke", warm_start="feedback_washout", warm_start_updates=5, warm_start_batch=64)
    _, figures = warm_start.clone(env, config, demos + [extra])
    assert figures["transitions"] == 3 * len(obs) and np.isfinite(figures["value_mse_after"])


def test_the_standardised_cloning_loss_fits_a_faint_action_entry_as_closely_as_a_strong_one(drives):
    """Actions (synthetic, one row, no rewards) whose last entry is 100 x fainter than the others: the
    plain MSE leaves that entry's error large against its own variance, the standardised loss evens it out."""
    env = MotionCueingEnv(drives[:1], window_steps=100)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(1, 4000, 42)).astype(np.float32)
    actions = np.tanh(obs[..., :6] @ rng.normal(size=(6, 6)) * 0.3) * np.array([0.1] * 5 + [0.001], np.float32)
    demo = warm_start.Demonstrations(obs, actions, None, None)
    config = ppo.preset("smoke", policy_hidden=(64, 64), warm_start="feedback_washout", warm_start_updates=300, warm_start_batch=512)
    relative = {}
    for standardise in (False, True):
        _, figures = warm_start.clone(env, config.replace(warm_start_standardise_actions=standardise), demo)
        relative[standardise] = np.array(figures["action_mse_per_entry_after"]) / np.array(figures["action_variance_per_entry"])
    assert relative[False][5] > 0.4 and relative[False][5] > 20 * relative[False][:5].max()  # the faint entry: barely fitted
    assert relative[True][5] < 0.5 * relative[False][5]
    assert relative[True].max() < 5 * relative[True].min()  # every entry fitted about as closely against its own variance


def test_window_weights_fit_a_faint_window_as_closely_as_a_strong_one(drives):
    """Two windows (synthetic) of the same function of the observation, the second scaled 30 x fainter
    (as the NMPC's labels on a quiet drive against a busy one): the per-entry loss leaves the faint window's
    error large against its own variance; ``window_weights`` (a mean of 1 per entry) evens it out."""
    env = MotionCueingEnv(drives[:1], window_steps=100)
    rng = np.random.default_rng(2)
    obs = rng.normal(size=(2, 2000, 42)).astype(np.float32)
    obs[1, :, 0] += 3.0  # the windows tell themselves apart, as drives do
    actions = np.tanh(obs[..., :6] @ rng.normal(size=(6, 6)) * 0.3) * np.array([[[0.1]], [[0.1 / 30]]], np.float32)
    demo = warm_start.Demonstrations(obs, actions, None, None)
    weights = warm_start.window_weights(actions)
    np.testing.assert_allclose(weights.mean(axis=0), 1.0, rtol=1e-6)
    assert weights[2000:].min() > 100 * weights[:2000].max()  # 30^2, within the floor
    config = ppo.preset("smoke", policy_hidden=(64, 64), warm_start="feedback_washout", warm_start_updates=300, warm_start_batch=512)
    network = ppo.networks(config, env.robot)
    relative = {}
    for name, w in (("entry", None), ("window", weights)):
        params, _ = warm_start.clone(env, config, demo, weights=w)
        mean = np.asarray(warm_start._mean(network.policy_network.apply(params[0], params[1], jnp.asarray(obs[1])), 6))
        relative[name] = np.mean((mean - actions[1]) ** 2) / np.mean(np.var(actions[1], axis=0))
    assert relative["entry"] > 0.3 and relative["window"] < 0.5 * relative["entry"], relative
    with pytest.raises(ValueError, match="weights of shape"):
        warm_start.clone(env, config, demo, weights=weights[:10])


def test_a_cosine_decayed_cloning_rate_ends_closer_to_the_teacher_than_the_same_rate_held(drives):
    """Synthetic smooth actions, a large rate (5e-2): held, Adam's steps keep the fit noisy at the end;
    decayed to 1e-5 (``warm_start_final_learning_rate``), the last updates settle it; a final rate equal
    to the first is the constant rate exactly."""
    env = MotionCueingEnv(drives[:1], window_steps=100)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(1, 4000, 42)).astype(np.float32)
    actions = (np.tanh(obs[..., :6] @ rng.normal(size=(6, 6)) * 0.3) * 0.1).astype(np.float32)
    demo = warm_start.Demonstrations(obs, actions, None, None)
    config = ppo.preset("smoke", policy_hidden=(64, 64), warm_start="feedback_washout", warm_start_updates=400, warm_start_batch=256,
                        warm_start_learning_rate=5e-2)
    mse = {final: warm_start.clone(env, config.replace(warm_start_final_learning_rate=final), demo)[1]["action_mse_after"]
           for final in (None, 5e-2, 1e-5)}
    assert mse[5e-2] == pytest.approx(mse[None], rel=1e-5)
    assert mse[1e-5] < 0.85 * mse[None], mse
    with pytest.raises(ValueError, match="warm_start_final_learning_rate"):
        config.replace(warm_start_final_learning_rate=0.0)


def test_the_teacher_is_fair_to_left_and_right_and_the_mirrored_demonstrations_say_so(drives):
    """The feedback washout answers a mirrored observation with the mirrored action (on random
    observations, not only reachable ones); ``warm_start_mirrored`` adds each demonstration's mirror
    image, labelled by the teacher, with its rewards and mirrored felt cues."""
    env = MotionCueingEnv(drives[:2, :300], window_steps=100)
    teacher = warm_start.load_teacher()
    act = warm_start.teacher_from_observation(env, teacher)
    obs_signs, action_signs = cueing.mirror_signs(kinematics.mirror_joint_signs(env.robot))
    assert obs_signs.shape == (cueing.OBSERVATION_SIZE,) and action_signs.tolist() == [1, -1, 1, -1, 1, -1]
    random_obs = jnp.asarray(np.random.default_rng(0).normal(0.0, 0.5, (200, cueing.OBSERVATION_SIZE)))
    np.testing.assert_allclose(act(random_obs * obs_signs), act(random_obs) * action_signs, atol=1e-12)
    demo = warm_start.demonstrations(env, teacher, env.references, 0.01)
    (image,) = warm_start.mirrored(env, teacher, [demo])
    np.testing.assert_allclose(image.actions, demo.actions * action_signs, atol=1e-6)
    np.testing.assert_array_equal(image.rewards, demo.rewards)
    np.testing.assert_allclose(image.felt, demo.felt * obs_signs[:6])
    config = ppo.preset("smoke", warm_start="feedback_washout", warm_start_updates=5, warm_start_batch=64)
    _, plain = warm_start.warm_start_params(env, config)
    _, both = warm_start.warm_start_params(env, config.replace(warm_start_mirrored=True))
    assert both["transitions"] == 2 * plain["transitions"]
    leaning = env.robot.replace(q_neutral_rad=env.robot.q_neutral_rad + np.array([0.3, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="mirror image"):
        warm_start.mirrored(MotionCueingEnv(drives[:2, :300], robot=leaning, window_steps=100), teacher, [demo])
