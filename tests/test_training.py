"""The training pipeline: the env's windows, smoke training, kill and resume, export, the NumPy MCA."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from safety import limit_violations

from jaxmca import cueing, run_folder
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.cueing import RewardWeights
from jaxmca.deploy import NumpyMCA, PolicyFileError
from jaxmca.env import MotionCueingEnv, rollout_drives, wrap_for_training
from jaxmca.reference.datasets import simulate_split
from jaxmca.run_folder import checkpoint_steps

ROOT = os.path.join(os.path.dirname(__file__), "..")


@pytest.fixture(scope="module")
def validation_refs():
    return np.stack([log.cues for log in simulate_split("validation")])


def test_consecutive_episodes_see_different_windows(validation_refs):
    env = wrap_for_training(MotionCueingEnv(validation_refs, window_steps=50))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(3), 4))
    step = jax.jit(env.step)
    windows = [(np.asarray(state.pipeline_state.drive), np.asarray(state.pipeline_state.t))]
    for k in range(1, 151):
        state = step(state, jnp.zeros((4, 6)))
        assert bool(np.all(np.asarray(state.done) == (k % 50 == 0)))
        if k % 50 == 0:
            windows.append((np.asarray(state.pipeline_state.drive), np.asarray(state.pipeline_state.t)))
            np.testing.assert_allclose(np.asarray(state.pipeline_state.platform.qd_rad_s), 0.0)  # back at rest
    starts = {(int(d), int(t)) for drives, times in windows for d, t in zip(drives, times)}
    assert len(starts) == 4 * len(windows)  # every env, every episode: a new window
    assert np.all(np.isfinite(np.asarray(state.obs)))
    total = sum(np.asarray(state.metrics[f"reward/{k}"]) for k in ("f", "omega", "r"))
    np.testing.assert_allclose(np.asarray(state.reward), total, rtol=1e-6)


def test_zero_policy_holds_still_and_scores_the_zero_motion_j(validation_refs):
    from jaxmca import metrics
    from jaxmca.env import objective_per_drive

    env = MotionCueingEnv(validation_refs, window_steps=50)
    zero = lambda obs: jnp.zeros((obs.shape[0], 6))  # noqa: E731
    felt, q, _, _ = rollout_drives(env, zero, validation_refs[:2, :500])
    np.testing.assert_allclose(np.asarray(q), np.broadcast_to(env.robot.q_neutral_rad, q.shape), atol=1e-12)
    np.testing.assert_allclose(np.asarray(felt)[..., :3], np.broadcast_to([0, 0, 9.81], felt[..., :3].shape), atol=1e-9)
    j, _, exited = objective_per_drive(env, zero, validation_refs)  # all 15 validation drives at once
    expected = [float(metrics.objective(r, zero_motion(r))) for r in validation_refs]
    np.testing.assert_allclose(np.asarray(j), expected, atol=1e-6)
    assert not np.any(exited)  # holding still never leaves the envelope
    _, _, _, outside = rollout_drives(env, lambda obs: jnp.ones((obs.shape[0], 6)), validation_refs[:2, :800])
    assert np.all(np.asarray(outside)[:, -1]) and not np.any(np.asarray(outside)[:, 0])  # full jerk for 9.6 s: out


def train_cmd(out, *extra):
    return [sys.executable, "-m", "jaxmca.train", "--preset", "smoke", "--out", str(out), "--no-progress", *extra]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    subprocess.run(train_cmd(out), check=True, cwd=ROOT, timeout=600, capture_output=True)
    return out


def test_smoke_training_writes_run_folder_and_policy(smoke_run):
    summary = json.loads((smoke_run / "summary.json").read_text())
    assert summary["total_steps"] >= 6144
    records = [json.loads(line) for line in (smoke_run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in records] == sorted({r["step"] for r in records}) and len(records) >= 3
    assert all(np.isfinite(r["test_J"]) and np.isfinite(r["bank_J"]) for r in records)
    assert all(r["bank_drives"] == 3 and r["selection_J"] == pytest.approx((r["test_J"] + r["bank_J"]) / 2) for r in records)
    assert all(r["selection_perceived_error"] == pytest.approx((r["test_perceived_error"] + r["bank_perceived_error"]) / 2) for r in records)
    assert all(r["selection"] == r["selection_J"] and 0.0 <= r["test_perceived_error"] for r in records)  # the default: select on J
    assert (summary["envelope_exits"], summary["selection_J"]) == min((r["envelope_exits"], r["selection_J"]) for r in records)
    mca = NumpyMCA.load(smoke_run / "policy.npz")
    assert mca.metadata["step"] == summary["step"]


def test_numpy_mca_matches_the_jax_policy_rollout(smoke_run, validation_refs):
    """Same policy, same drive, JAX rollout vs NumPy MCA. The untrained smoke policy drives the platform
    into a chaotic regime (joints swinging over 1.4 rad) after about 200 steps, where float64 rounding
    (1e-16) then grows a million-fold within 50 steps, so the horizon here is 200 steps (agreement 6e-11
    there on 2026-12-16); a trained, stable policy is compared over 1000 (the shipped-policy test)."""
    from brax.training.agents.ppo import checkpoint as brax_checkpoint

    from jaxmca import ppo

    config = run_folder.read_config(str(smoke_run))
    step = run_folder.read_best(str(smoke_run))["step"]
    policy = brax_checkpoint.load_policy(run_folder.checkpoint_path(str(smoke_run), step), ppo.network_factory(config.ppo, config.robot))
    refs = validation_refs[:1, :200]
    env = MotionCueingEnv(validation_refs, window_steps=50)
    _, q_jax, _, _ = rollout_drives(env, lambda obs: policy(obs, jax.random.PRNGKey(0))[0], refs)
    mca = NumpyMCA.load(smoke_run / "policy.npz")
    q_np, _ = mca.run_drive(refs[0, :, :3], refs[0, :, 3:])
    assert np.abs(np.asarray(q_jax[0]) - q_np).max() <= 1e-4
    assert np.ptp(q_np, axis=0).max() > 1e-3  # the policy really moves the platform


def test_a_mirror_symmetric_policy_trains_exports_and_answers_left_as_right(tmp_path, validation_refs, rng):
    """``mirror_symmetric``: Brax's policy and the exported NumPy MCA agree along a drive, and the exported
    policy answers every mirrored observation with the mirrored action (exactly, not only where trained)."""
    from brax.training.agents.ppo import checkpoint as brax_checkpoint

    from jaxmca import ppo

    out = tmp_path / "mirror"
    subprocess.run(train_cmd(out, "--set", "mirror_symmetric=true"), check=True, cwd=ROOT, timeout=600, capture_output=True)
    config = run_folder.read_config(str(out))
    step = run_folder.read_best(str(out))["step"]
    policy = brax_checkpoint.load_policy(run_folder.checkpoint_path(str(out), step), ppo.network_factory(config.ppo, config.robot))
    refs = validation_refs[:1, :200]
    _, q_jax, _, _ = rollout_drives(MotionCueingEnv(validation_refs, window_steps=50), lambda obs: policy(obs, jax.random.PRNGKey(0))[0], refs)
    mca = NumpyMCA.load(out / "policy.npz")
    q_np, _ = mca.run_drive(refs[0, :, :3], refs[0, :, 3:])
    assert np.abs(np.asarray(q_jax[0]) - q_np).max() <= 1e-4
    obs_signs, action_signs = mca.policy.mirror
    obs = rng.normal(0.0, 1.0, (100, cueing.OBSERVATION_SIZE))
    actions = mca.policy.action(obs)
    np.testing.assert_allclose(mca.policy.action(obs * obs_signs), actions * action_signs, atol=1e-12)
    assert np.abs(actions).max() > 1e-6  # not symmetric by being zero
    with pytest.raises(ValueError, match="mirror image"):
        ppo.network_factory(config.ppo, config.robot.replace(q_neutral_rad=config.robot.q_neutral_rad + np.array([0.3, 0, 0, 0, 0, 0])))


def test_numpy_mca_is_safe_for_any_reference(smoke_run, rng):
    mca = NumpyMCA.load(smoke_run / "policy.npz")
    q = [mca.state.q_rad]
    for k in range(600):
        f = rng.normal(size=3) * 10.0 ** rng.uniform(0, 30)
        w = rng.normal(size=3)
        if k % 7 == 0:
            f[k % 3] = [np.nan, np.inf, -np.inf][k % 3]
        q.append(mca.step(f, w).q_rad)
    assert limit_violations(mca.robot, mca.config.dt_s, np.array(q)) == 0


def test_bad_policy_files_are_refused_clearly(smoke_run, tmp_path):
    good = (smoke_run / "policy.npz").read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(PolicyFileError, match="truncated.npz: not a readable policy file"):
        NumpyMCA.load(truncated)
    with np.load(smoke_run / "policy.npz") as z:
        files = dict(z)
    np.savez(tmp_path / "old.npz", **(files | {"layout_version": np.array(cueing.OBSERVATION_LAYOUT_VERSION + 1)}))
    with pytest.raises(PolicyFileError, match="old.npz: observation layout version"):
        NumpyMCA.load(tmp_path / "old.npz")
    np.savez(tmp_path / "partial.npz", **{k: v for k, v in files.items() if k != "obs_std"})
    with pytest.raises(PolicyFileError, match="missing entry 'obs_std'"):
        NumpyMCA.load(tmp_path / "partial.npz")


def test_killed_run_resumes_to_the_full_step_count(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(train_cmd(out, "--steps", "12288"), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 900  # a loaded 2-core machine needs minutes for two checkpoints
    # Count finished checkpoints only: orbax writes into "<step>.orbax-checkpoint-tmp" and renames when done.
    while time.time() < deadline and proc.poll() is None and len(checkpoint_steps(str(out))) < 2:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    steps_before = checkpoint_steps(str(out))
    assert len(steps_before) >= 2 and steps_before[-1] < 12288
    resumed = subprocess.run(train_cmd(out, "--resume"), cwd=ROOT, timeout=600, capture_output=True, text=True)
    assert resumed.returncode == 0, (steps_before, sorted(os.listdir(out / "checkpoints")), resumed.stderr[-3000:])  # what a rare failure needs
    summary = json.loads((out / "summary.json").read_text())
    assert summary["total_steps"] >= 12288
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    steps = [r["step"] for r in records]
    assert steps == sorted(set(steps))  # nothing evaluated twice
    wall = [r["wall_s"] for r in records]
    assert wall == sorted(wall) and summary["wall_s"] >= wall[-1]  # the resumed run's clock goes on from the killed one's
    assert (out / "policy.npz").exists()


def test_a_diverging_run_stops_with_the_reason(tmp_path):
    """A vanishing initial action noise turns the policy's log-probabilities and then its parameters into
    NaN. The platform brakes on NaN actions, so test J stays finite: the run must notice the parameters."""
    out = tmp_path / "run"
    result = subprocess.run(train_cmd(out, "--set", "init_noise_std=1e-30"), cwd=ROOT, timeout=600, capture_output=True, text=True)
    assert result.returncode != 0
    assert "FloatingPointError: training diverged: non-finite network or normaliser parameters" in result.stderr
    assert not (out / "policy.npz").exists()


def test_bad_ppo_settings_fail_before_training(tmp_path):
    for setting, message in (("learning_rate=NaN", "'learning_rate': must be a finite number > 0"), ("num_envs=0", "'num_envs': must be an int >= 1"),
                             ("gae_lambda=1.5", r"'gae_lambda': must be a finite number in \[0, 1\]"), ("discounting=abc", "VALUE must be JSON")):
        result = subprocess.run(train_cmd(tmp_path / "run", "--set", setting), cwd=ROOT, timeout=120, capture_output=True, text=True)
        assert result.returncode == 2 and re.search(message, result.stderr), (setting, result.stderr[-500:])
        assert not (tmp_path / "run").exists()


def test_reward_weight_files_are_checked(tmp_path):
    from jaxmca.cueing import RewardWeights
    from jaxmca.training import RewardWeightsError, read_reward_weights

    good = tmp_path / "good.json"
    good.write_text('{"reward_weights": {"f": 2.0, "r": 0.5}, "trial": 3}')
    assert read_reward_weights(str(good)) == RewardWeights(f=2.0, r=0.5)
    for i, (text, message) in enumerate((("{", "cannot read reward weights"), ('[1, 2]', "expected a JSON object"),
                                         ('{"lambda_f": 1}', "unknown reward weight"), ('{"f": "abc"}', "'f' must be a finite number >= 0"),
                                         ('{"omega": NaN}', "'omega' must be"), ('{"r": -1}', "'r' must be"))):
        path = tmp_path / f"bad{i}.json"
        path.write_text(text)
        with pytest.raises(RewardWeightsError, match=f"bad{i}.json: .*{re.escape(message)}"):
            read_reward_weights(str(path))


def test_export_and_evaluate_refuse_bad_input_by_name(smoke_run, tmp_path, capsys):
    from jaxmca import export
    from jaxmca.validation import evaluate

    with pytest.raises(run_folder.RunFolderError, match="missing/config.json: not a training run's config"):
        export.export_run(str(tmp_path / "missing"), out=str(tmp_path / "p.npz"))
    assert export.main([str(tmp_path / "missing"), "--out", str(tmp_path / "p.npz")]) == 2
    assert "missing/config.json: not a training run's config" in capsys.readouterr().err
    assert export.main([str(smoke_run), "--step", "7", "--out", str(tmp_path / "p.npz")]) == 2
    assert "no checkpoint at step 7" in capsys.readouterr().err
    assert not (tmp_path / "p.npz").exists()
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([str(tmp_path / "missing.npz")])
    assert exit_info.value.code == 2


def test_export_writes_where_the_checkpoint_came_from(smoke_run, tmp_path):
    """``export --provenance``: the command and preset the run was started with, its seed, the exported
    checkpoint's own evaluation line, and the run's PPO config, all as the run folder recorded them."""
    policy, record_path = tmp_path / "p.npz", tmp_path / "p.json"
    subprocess.run([sys.executable, "-m", "jaxmca.export", str(smoke_run), "--out", str(policy), "--provenance", str(record_path)],
                   check=True, cwd=ROOT, timeout=300, capture_output=True)
    record = json.loads(record_path.read_text())
    summary = json.loads((smoke_run / "summary.json").read_text())
    evaluation = next(json.loads(line) for line in (smoke_run / "metrics.jsonl").read_text().splitlines() if json.loads(line)["step"] == summary["step"])
    assert record["command"] == " ".join(["python -m jaxmca.train", *train_cmd(smoke_run)[3:]]) and record["preset"] == "smoke"
    assert record["step"] == NumpyMCA.load(policy).metadata["step"] == summary["step"] and record["seed"] == 0
    assert record["selection"]["test_J"] == evaluation["test_J"] and record["wall_s_to_step"] == evaluation["wall_s"]
    assert record["total_steps"] == summary["total_steps"] and record["date"] and record["machine"]
    assert record["ppo"] == json.loads((smoke_run / "config.json").read_text())["ppo"]


def test_readme_main_chain_export_then_evaluate(smoke_run, tmp_path):
    """The README's main job after training, as a user runs it: export the run, evaluate the policy file
    with --out (on two validation drives written as a dataset folder, and comma2k19); what it writes is
    checked against an independent computation of zero motion's J from the same files."""
    from jaxmca import metrics
    from jaxmca.reference.cuelog import read_csv, resample, write_csv
    from jaxmca.reference.datasets import real_drive
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.validation import evaluate

    data = tmp_path / "data"
    for log in simulate_split("validation")[::7][:2]:
        write_csv(data / "validation" / log.name, log)
    policy = tmp_path / "policy.npz"
    subprocess.run([sys.executable, "-m", "jaxmca.export", str(smoke_run), "--out", str(policy)], check=True, cwd=ROOT, timeout=300, capture_output=True)
    out = tmp_path / "validation"
    result = subprocess.run([sys.executable, "-m", "jaxmca.evaluate", str(policy), "--data", str(data), "--out", str(out)], check=True, cwd=ROOT,
                            timeout=600, capture_output=True, text=True)
    rows = json.loads((out / "evaluation.json").read_text())
    prep = ReferencePreprocessing()
    logs = [prep.apply(resample(read_csv(path))) for path in sorted((data / "validation").iterdir())] + [real_drive(prep)]
    assert [r["drive"] for r in rows] == [log.name for log in logs]
    for row, log in zip(rows, logs):
        assert np.isfinite(row["J"]) and row["supervised_steps"] == 0 and row["envelope_exits"] >= 0
        assert row["J_zero_motion"] == pytest.approx(float(metrics.objective(log.cues, zero_motion(log.cues))))
        assert (out / log.name.replace(".csv", ".png")).stat().st_size > 5_000
        assert f"| {row['drive']} | {row['J']:.3f} |" in result.stdout
    assert evaluate.table(rows).count("\n") == len(rows) + 3
    exited = sum(r["envelope_exits"] > 0 for r in rows)
    assert f"the cockpit left its envelope on {exited}." in result.stdout


def test_evaluate_adds_the_robustness_bank_after_the_validation_drives():
    from jaxmca.validation import evaluate

    names = [log.name for log in evaluate.drives(None, bank=True)]
    assert len(names) == 15 + 1 + 45 and names[16] == "bank/normal_0.csv" and names[-1] == "bank/mixed_4.csv"


def test_observation_matches_its_declared_layout(rng):
    """Each declared field sits where OBSERVATION_FIELDS says, in that order, scaled by fixed_scale."""
    from jaxmca.platform import PlatformState, StepOutput
    from jaxmca.robot import kr500

    robot = kr500()
    r = lambda *shape: rng.normal(size=shape)  # noqa: E731
    state = PlatformState(r(6), r(6), r(6), r(3), r(3), r(3), np.eye(3), r(3), np.eye(6))
    felt = StepOutput(r(3), r(3), r(3), np.zeros(6, bool), np.bool_(False))
    origin, f_ref, omega_ref = r(3), r(3), r(3)
    g = np.array(cueing.GRAVITY_C)
    expected = {
        "f_ref": f_ref - g, "omega_ref": omega_ref, "q": state.q_rad - robot.q_neutral_rad, "qd": state.qd_rad_s,
        "qdd": state.qdd_rad_s2, "head_offset": state.head_pos_m - origin, "head_vel": state.head_vel_m_s,
        "head_acc": state.head_acc_m_s2, "euler": felt.euler_rad, "f_felt": felt.specific_force_m_s2 - g, "omega_felt": felt.omega_rad_s,
    }
    assert [name for name, _ in cueing.OBSERVATION_FIELDS] == list(expected)
    obs = cueing.observation(robot, origin, state, felt, f_ref, omega_ref) * cueing.fixed_scale(robot)
    assert obs.shape == (cueing.OBSERVATION_SIZE,) == (42,)
    start = 0
    for name, size in cueing.OBSERVATION_FIELDS:
        np.testing.assert_allclose(obs[start:start + size], expected[name], atol=1e-12, err_msg=name)
        start += size


def test_numpy_mca_closed_loop_measured_joints(smoke_run, validation_refs):
    """measured_q moves the model when it is usable (a tracking error larger than one step's motion
    shows up in the next state), and is ignored otherwise."""
    ref = validation_refs[0, :60]
    open_loop, closed = NumpyMCA.load(smoke_run / "policy.npz"), NumpyMCA.load(smoke_run / "policy.npz")
    for f, w in zip(ref[:, :3], ref[:, 3:]):
        a = open_loop.step(f, w)
        b = closed.step(f, w, measured_q=closed.command_q_rad.copy())  # the platform reached the command
    np.testing.assert_allclose(b.q_rad, a.q_rad, atol=1e-9)
    for bad in (np.full(6, np.nan), closed.robot.limits.q_max_rad + 0.1, np.zeros(3)):
        before = closed.state.q_rad.copy()
        closed._resync(np.asarray(bad))
        np.testing.assert_array_equal(closed.state.q_rad, before)
    lim = closed.robot.limits
    step_motion = lim.qd_max_rad_s * closed.config.dt_s  # the most a joint moves in one step
    error = np.where(np.arange(6) == 0, 5 * step_motion, 0.0)  # A1 lags 5 steps' worth of motion
    measured = closed.command_q_rad - error
    open_loop.step(ref[0, :3], ref[0, 3:])
    closed.step(ref[0, :3], ref[0, 3:], measured_q=measured)
    assert np.all(np.abs(closed.state.q_rad - measured) <= step_motion + 1e-12)  # continues from the measurement
    assert abs(closed.state.q_rad[0] - open_loop.state.q_rad[0]) > 3 * step_motion[0]  # which open loop does not


def test_leaving_the_envelope_ends_the_episode_without_truncation_and_pays_the_penalty(validation_refs):
    """Full action forever drives the cockpit out of its envelope before a window of 2000 steps ends:
    that step is done, not truncated, and pays ``envelope_exit``."""
    env = wrap_for_training(MotionCueingEnv(validation_refs, window_steps=2000))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(env.step)
    for _ in range(1999):
        state = step(state, jnp.ones((2, 6)))
        if bool(np.asarray(state.done).any()):
            break
    exited = np.asarray(state.metrics["envelope_exit"]) > 0
    assert exited.any()
    np.testing.assert_array_equal(np.asarray(state.done)[exited], 1.0)
    np.testing.assert_array_equal(np.asarray(state.info["truncation"])[exited], 0.0)
    np.testing.assert_allclose(np.asarray(state.metrics["reward/envelope"])[exited], -RewardWeights().envelope_exit)
    np.testing.assert_array_equal(np.asarray(state.pipeline_state.window_step)[exited], 0)  # a fresh window follows
    total = sum(np.asarray(state.metrics[f"reward/{k}"]) for k in ("f", "omega", "r", "envelope"))
    np.testing.assert_allclose(np.asarray(state.reward), total, rtol=1e-6)


def test_the_direction_term_pays_for_changes_the_same_way_and_is_logged(validation_refs):
    """Hand cases: every channel changing far past its scale the reference's way pays the full weight,
    the opposite way the full penalty, a still reference or no previous step nothing; in the env the
    term is logged and is part of the reward."""
    from jaxmca.platform import StepOutput

    weights = RewardWeights(direction=2.0)
    scales = np.asarray(cueing.DIRECTION_SCALES)

    def felt(cues):
        return StepOutput(np.asarray(cues[:3]), np.asarray(cues[3:]), np.zeros(3), np.zeros(6, bool), np.asarray(False))

    env = MotionCueingEnv(validation_refs, window_steps=50)
    rest = env._rest
    ref0 = np.array([0.0, 0.0, 9.81, 0.0, 0.0, 0.0])
    step = 100 * scales  # far past tanh's unit: tanh = 1
    cases = {"same way": (ref0 + step, ref0 + step, 2.0), "opposite": (ref0 + step, ref0 - step, -2.0),
             "still reference": (ref0, ref0 + step, 0.0), "one channel moves, the same way: a sixth of the weight": (ref0 + step * [1, 0, 0, 0, 0, 0], ref0 + step, 2.0 / 6)}
    for name, (ref, felt_now, expected) in cases.items():
        terms = cueing.reward_terms(weights, np.zeros(3), rest, felt(felt_now), ref[:3], ref[3:], previous=(felt(ref0), ref0))
        assert terms["direction"] == pytest.approx(expected, abs=1e-9), name
    assert cueing.reward_terms(weights, np.zeros(3), rest, felt(ref0 + step), ref0[:3] + step[:3], ref0[3:])["direction"] == 0.0
    small = cueing.reward_terms(weights, np.zeros(3), rest, felt(ref0 + 0.01 * scales), (ref0 + step)[:3], (ref0 + step)[3:], previous=(felt(ref0), ref0))
    assert small["direction"] == pytest.approx(2.0 * np.tanh(0.01), rel=1e-6)  # a faint change counts in proportion

    env = wrap_for_training(MotionCueingEnv(validation_refs, window_steps=50, reward_weights=weights))
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
    step_fn = jax.jit(env.step)
    for _ in range(20):
        state = step_fn(state, 0.3 * jnp.ones((4, 6)))
    direction = np.asarray(state.metrics["reward/direction"])
    assert np.all(np.abs(direction) <= 2.0) and np.any(direction != 0.0)
    total = sum(np.asarray(state.metrics[f"reward/{k}"]) for k in cueing.REWARD_TERMS)
    np.testing.assert_allclose(np.asarray(state.reward), total, rtol=1e-6)


def test_windows_of_whole_drive_length_and_perturbed_starts_occur(validation_refs):
    from jaxmca import envelope

    env = MotionCueingEnv(validation_refs, window_steps=4000, min_window_steps=50, perturbed_start_fraction=0.5, perturbed_start_rad=0.08)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 400))
    es = states.pipeline_state
    lengths = np.asarray(es.window_len)
    assert lengths.min() >= 50 and lengths.max() <= 4000 and (lengths > 3400).sum() >= 20  # up to 48 s of 51
    assert np.all(np.asarray(es.t) + lengths < validation_refs.shape[1])
    offsets = np.abs(np.asarray(es.platform.q_rad) - env.robot.q_neutral_rad)
    perturbed = offsets.max(axis=1) > 0
    assert 0.35 < perturbed.mean() < 0.65 and offsets.max() <= 0.08 + 1e-12
    np.testing.assert_array_equal(np.asarray(es.platform.qd_rad_s), 0.0)  # at rest
    margin = envelope.margin(env.cockpit, env.head_origin_m, env.head_rot0, np.asarray(es.platform.head_pos_m),
                             np.asarray(es.platform.head_rot), np.asarray(es.felt.specific_force_m_s2))
    assert margin.min() > 0.3  # inside the envelope, with room
    with pytest.raises(ValueError, match="min_window_steps"):
        MotionCueingEnv(validation_refs, window_steps=100, min_window_steps=200)


def test_checkpoints_rank_by_envelope_exits_then_selection_j():
    from jaxmca.training import selection_key

    safe_worse = {"test_J": 3.0, "selection_J": 3.0, "envelope_exits": 0}
    unsafe_better = {"test_J": 1.0, "selection_J": 1.0, "envelope_exits": 2}
    safe_better = {"test_J": 2.5, "selection_J": 2.0, "envelope_exits": 0}
    assert sorted([unsafe_better, safe_worse, safe_better], key=selection_key) == [safe_better, safe_worse, unsafe_better]
    assert selection_key({"step": 5, "test_J": 4.0}) == (0, 4.0)  # a best.json from before the bank
    felt_better = {"test_J": 3.0, "selection_J": 3.0, "selection_perceived_error": 0.4, "selection": 0.4, "envelope_exits": 0}
    felt_worse = {"test_J": 2.0, "selection_J": 2.0, "selection_perceived_error": 0.9, "selection": 0.9, "envelope_exits": 0}
    assert sorted([felt_worse, felt_better], key=selection_key) == [felt_better, felt_worse]  # PPOConfig.selection 'perceived'


def test_selection_is_j_or_the_perception_score():
    from jaxmca.ppo import PPOConfig

    assert PPOConfig().selection == "J" and PPOConfig(selection="perceived").selection == "perceived"
    with pytest.raises(ValueError, match="'selection': 'felt'"):
        PPOConfig(selection="felt")



def test_a_float64_platform_run_trains_and_needs_a_fixed_learning_rate(tmp_path):
    from jaxmca import ppo

    with pytest.raises(ValueError, match="float64_platform"):
        ppo.preset("smoke", float64_platform=True)
    assert ppo.preset("smoke", float64_platform=True, adaptive_kl=None).float64_platform
    out = tmp_path / "run64"
    subprocess.run(train_cmd(out, "--set", "float64_platform=true", "--set", "adaptive_kl=null", "--set", "bank_every=45"), check=True, cwd=ROOT,
                   timeout=900, capture_output=True)
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(records) >= 3 and all(np.isfinite(r["test_J"]) for r in records) and (out / "policy.npz").exists()


def test_the_seed_script_resumes_only_a_folder_of_its_own_recipe(tmp_path):
    """``benchmarks/policy_quality.py`` must not report a folder another recipe trained as this one's."""
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    from policy_quality import check_same_recipe

    from jaxmca import ppo
    from jaxmca.warm_start import load_teacher

    recipe = ["--preset", "warm_start", "--seed", "3", "--out", str(tmp_path), "--no-progress"]
    with pytest.raises(SystemExit, match="without a readable provenance.json"):
        check_same_recipe(str(tmp_path), recipe)
    (tmp_path / "provenance.json").write_text(json.dumps({"command": "python -m jaxmca.train " + " ".join(recipe)}))
    with pytest.raises(SystemExit, match="config.json"):
        check_same_recipe(str(tmp_path), recipe)
    today = ppo.preset("warm_start")
    run_folder.write_config(str(tmp_path), run_folder.RunConfig(today, seed=3))
    check_same_recipe(str(tmp_path), recipe)
    with pytest.raises(SystemExit, match="trained with another recipe"):
        check_same_recipe(str(tmp_path), ["--preset", "robust", *recipe[2:]])
    # the same command, but the preset changed since the folder was trained (an older recipe)
    run_folder.write_config(str(tmp_path), run_folder.RunConfig(today.replace(warm_start_dagger_rounds=0), seed=3))
    with pytest.raises(SystemExit, match="differs in warm_start_dagger_rounds"):
        check_same_recipe(str(tmp_path), recipe)
    run_folder.write_config(str(tmp_path), run_folder.RunConfig(today, RewardWeights(f=2.0), seed=3))
    with pytest.raises(SystemExit, match="differs in reward_weights"):
        check_same_recipe(str(tmp_path), recipe)
    run_folder.write_config(str(tmp_path), run_folder.RunConfig(today, seed=3))
    older_teacher = load_teacher().to_dict() | {"k_f_x": 0.5}
    (tmp_path / run_folder.WARM_START).write_text(json.dumps({"teacher_params": older_teacher}))
    with pytest.raises(SystemExit, match="differs in the warm start's teacher"):
        check_same_recipe(str(tmp_path), recipe)
