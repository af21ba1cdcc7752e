"""The envelope NMPC as the expert of the warm start: its labels in the DRL action space, its advice to a
platform it does not drive, the labelled rollouts, and a warm start from them."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import export, metrics, platform, ppo, train
from jaxmca.baselines.nmpc import NMPCMCA, NMPCConfig
from jaxmca.cueing import RewardWeights
from jaxmca.deploy import run_loop
from jaxmca.envelope import CockpitEnvelope
from jaxmca.imitation import nmpc_expert
from jaxmca.robot import kr500

ROBOT = kr500()
WIDE = platform.PlatformConfig(**ppo.PRESET_PLATFORMS["nmpc_teacher"])
EXPERT = NMPCConfig(horizon_stages=25, envelope=True, preview="hold")  # 1.2 s: fast, and enough to brake


def braking_and_sway(seconds=6.0, dt=WIDE.dt_s):
    """(T, 6) cues: rest, braking at 3 m/s^2, a left-right sway with yaw."""
    t = np.arange(0.0, seconds, dt)
    cues = np.zeros((len(t), 6))
    cues[:, 2] = 9.81
    cues[:, 0] = -3.0 * ((t > 0.5) & (t < 2.5)) * np.sin(np.pi * np.clip((t - 0.5) / 2.0, 0, 1))
    sway = (t > 3.0) & (t < 5.5)
    cues[:, 1] = np.where(sway, 2.0 * np.sin(2 * np.pi * 0.4 * (t - 3.0)), 0.0)
    cues[:, 5] = np.where(sway, 0.12 * np.sin(2 * np.pi * 0.4 * (t - 3.0)), 0.0)
    return cues


def random_moving_state(rng, steps=30):
    """A platform in motion: 30 steps of smooth random joint accelerations from neutral."""
    state = platform.initial_state(ROBOT, WIDE)
    qdd = rng.uniform(-0.5, 0.5, 6)
    for _ in range(steps):
        state, _ = platform.step_joint_acc(ROBOT, WIDE, state, qdd)
    return state


def test_the_label_asks_step_jerk_for_the_motion_the_joint_accelerations_make():
    rng = np.random.default_rng(0)
    for _ in range(5):
        state = random_moving_state(rng)
        qdd = state.qdd_rad_s2 + rng.uniform(-0.1, 0.1, 6)  # a jerk the action scales cover
        reached, _ = platform.step_joint_acc(ROBOT, WIDE, state, qdd)
        action = nmpc_expert.label(ROBOT, WIDE, state, qdd)
        assert np.all(np.abs(action) < 1.0)
        followed, _ = platform.step_jerk(ROBOT, WIDE, state, action)
        np.testing.assert_allclose(followed.head_acc_m_s2, reached.head_acc_m_s2, atol=2e-3)
        np.testing.assert_allclose(followed.head_omega_rad_s, reached.head_omega_rad_s, atol=1e-5)
        np.testing.assert_allclose(followed.q_rad, reached.q_rad, atol=1e-7)


def test_action_for_rates_inverts_the_suggestion_and_numpy_and_jax_agree():
    rng = np.random.default_rng(1)
    state = random_moving_state(rng)
    action = rng.uniform(-1, 1, 6)
    dt = WIDE.dt_s
    rates_w = action.reshape(2, 3) @ state.head_rot.T  # as suggested_pose rotates them into W
    acc = state.head_acc_m_s2 + rates_w[0] * WIDE.jerk_scale_m_s3 * dt
    omega = state.head_omega_rad_s + rates_w[1] * WIDE.ang_acc_scale_rad_s2 * dt
    np.testing.assert_allclose(platform.action_for_rates(WIDE, state, acc, omega), action, atol=1e-9)
    jstate = platform.PlatformState(**{name: jnp.asarray(value) for name, value in vars(state).items()})  # float64: conftest.py
    from_jax = platform.action_for_rates(WIDE, jstate, jnp.asarray(acc), jnp.asarray(omega), jnp)
    np.testing.assert_allclose(np.asarray(from_jax), action, atol=1e-9)


def test_advice_along_the_nmpcs_own_path_is_what_it_commands():
    cues = braking_and_sway(2.0)
    own, adviser = NMPCMCA(ROBOT, WIDE, EXPERT), NMPCMCA(ROBOT, WIDE, EXPERT)
    for ref in cues:
        before = own.state
        own.step(ref[:3], ref[3:])
        advised, _ = platform.step_joint_acc(ROBOT, WIDE, before, adviser.advise(before, ref[:3], ref[3:]))
        np.testing.assert_array_equal(advised.q_rad, own.state.q_rad)
    np.testing.assert_array_equal(adviser.plan, own.plan)


def test_a_label_replanned_every_step_answers_the_state_it_labels():
    """Inside a stage the NMPC applies the stage's planned input whatever the state (its label blind to where a
    student went); re-planning at every step, its label answers the state, and on the NMPC's own path it still
    drives as the NMPC does."""
    rng = np.random.default_rng(3)
    ref = np.array([-2.0, 1.0, 9.81, 0.0, 0.0, 0.1])
    state = random_moving_state(rng, steps=10)
    moved = state.replace(qd_rad_s=state.qd_rad_s + 0.05)
    labels = {}
    for replan in (False, True):
        for name, second in (("same", state), ("moved", moved)):
            adviser = NMPCMCA(ROBOT, WIDE, EXPERT)
            adviser.advise(state, ref[:3], ref[3:], replan)  # a stage begins: both plan from ``state``
            labels[replan, name] = adviser.advise(second, ref[:3], ref[3:], replan)  # the stage's second step
    np.testing.assert_array_equal(labels[False, "same"], labels[False, "moved"])  # blind within the stage
    assert np.abs(labels[True, "same"] - labels[True, "moved"]).max() > 1e-3
    cues = braking_and_sway(3.0)
    out = nmpc_expert.rollout(nmpc_expert.ExpertJob(cues, ROBOT, WIDE, EXPERT, RewardWeights(), CockpitEnvelope(), replan_every_step=True))
    report = run_loop(NMPCMCA(ROBOT, WIDE, EXPERT), cues[:, :3], cues[:, 3:])
    assert not out["outside"].any() and out["failed_solves"] == 0
    assert abs(metrics.perceived_error(cues, out["felt"]) - metrics.perceived_error(cues, report.felt)) < 0.05


def test_the_labelled_rollout_drives_as_the_nmpc_does_and_a_student_is_labelled_where_it_goes():
    cues = braking_and_sway()
    job = nmpc_expert.ExpertJob(cues, ROBOT, WIDE, EXPERT, RewardWeights(), CockpitEnvelope())
    out = nmpc_expert.rollout(job)
    report = run_loop(NMPCMCA(ROBOT, WIDE, EXPERT), cues[:, :3], cues[:, 3:])
    np.testing.assert_allclose(out["felt"], report.felt, atol=0.05)  # the IK's residual, twice differenced
    assert abs(metrics.perceived_error(cues, out["felt"]) - metrics.perceived_error(cues, report.felt)) < 0.01
    assert not out["outside"].any() and out["failed_solves"] == 0 and np.mean(out["label_excess"] > 0) < 0.01
    assert out["observations"].shape == (len(cues), 42) and np.all(np.isfinite(out["rewards"]))

    class Still:  # a student that never moves: the NMPC's labels then ask for the motion it skipped
        def action(self, obs):
            return np.zeros(6)

    still = nmpc_expert.rollout(dataclasses.replace(job, student=Still()))
    assert np.allclose(still["felt"][:, :3], [0.0, 0.0, 9.81], atol=1e-6)
    np.testing.assert_array_equal(still["actions"][0], out["actions"][0])  # the same state and reference
    braking = np.flatnonzero(cues[:, 0] < -1.0)
    assert np.abs(still["actions"][braking] - out["actions"][braking]).max() > 0.05  # labels of the states the student reached


def test_the_warm_start_from_the_nmpc_clones_its_rollouts_and_runs_a_dagger_round(tmp_path):
    from jaxmca.env import MotionCueingEnv  # float64 throughout, as conftest.py sets for every test

    drives = np.stack([braking_and_sway(3.0), braking_and_sway(3.0)[:, [0, 1, 2, 3, 4, 5]] * [1, -1, 1, -1, 1, -1]])
    config = ppo.preset("smoke", warm_start="nmpc", warm_start_expert_steps=150, warm_start_updates=300, warm_start_dagger_rounds=1,
                        warm_start_mirrored=True)
    env = MotionCueingEnv(drives, platform_config=WIDE, window_steps=100)
    params, figures = nmpc_expert.warm_start_params(env, config, settings=EXPERT, workers=1, demonstrations_path=tmp_path / "demos.npz")
    assert figures["transitions"] == 2 * 2 * 150 * 2  # two drives, mirrored, two rounds
    with np.load(tmp_path / "demos.npz") as saved:
        assert saved["observations"].shape == (8, 150, 42) and saved["actions"].shape == (8, 150, 6)
        np.testing.assert_array_equal(saved["set"], [0, 0, 1, 1, 2, 2, 3, 3])  # round 0, its image, round 1, its image
        np.testing.assert_allclose(saved["observations"][2:4], saved["observations"][:2] * ppo.mirror_signs(env.robot, "x")[0])
    assert figures["action_mse_after"] < 0.5 * figures["action_mse_before"]
    assert figures["teacher_rollouts"]["drives_leaving_envelope"] == 0
    assert figures["dagger"][0]["round"] == 1 and "clone_perceived_error" in figures["dagger"][0]
    assert figures["teacher_settings"]["preview"] == "hold"
    student = export.network_policy(params, config, env.robot, env.platform_config)
    assert np.all(np.isfinite(student.action(np.zeros(42))))


def test_the_nmpc_teacher_takes_no_washout_options_and_the_preset_widens_the_action_scales():
    with pytest.raises(ValueError, match="'nmpc' labels whole drives only"):
        ppo.preset("nmpc_teacher", imitation_coef=0.1)
    _, config, _, platform_config = train.parse_args(["--preset", "nmpc_teacher", "--platform-set", "jerk_scale_m_s3=80"])
    assert config.warm_start == "nmpc" and platform_config.jerk_scale_m_s3 == 80.0 and platform_config.ang_acc_scale_rad_s2 == 20.0
    _, _, weights, default = train.parse_args([])
    assert default == platform.PlatformConfig() and weights == RewardWeights()
    _, _, felt_weights, _ = train.parse_args(["--preset", "nmpc_teacher_felt"])
    assert felt_weights.perceived > 0 and felt_weights.f == 0
    with pytest.raises(SystemExit):
        train.parse_args(["--platform-set", "jerk_scale=80"])
