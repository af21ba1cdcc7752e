"""The vestibular model and the perception score (``metrics.perception``) against analytic cases."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import metrics, vestibular
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.reference.datasets import real_drive, simulate_split
from jaxmca.reference.preprocessing import ReferencePreprocessing

REST = metrics.REST_CUES


@pytest.fixture(scope="module")
def comma():
    return real_drive(ReferencePreprocessing()).cues


@pytest.fixture(scope="module")
def braking():
    logs = simulate_split("validation", 0)
    return ReferencePreprocessing().apply(next(log for log in logs if log.name.startswith("braking"))).cues


def sine_gain(channel, hz, seconds=120.0):
    t = np.arange(int(seconds / 0.012)) * 0.012
    cues = np.zeros((len(t), 6))
    cues[:, channel] = np.sin(2 * np.pi * hz * t)
    return np.abs(vestibular.perceived(cues)[len(t) // 2:, channel]).max()


def test_vestibular_models_have_their_published_gains():
    assert sine_gain(3, 0.5) == pytest.approx(1.0, abs=0.01)  # canals: unit gain in the pass band
    assert sine_gain(3, 0.002, 2000.0) < 0.2  # ... and none for a sustained rotation
    assert sine_gain(0, 1.0) == pytest.approx(0.8, abs=0.01)  # otoliths: 0.4 * 10 / 5 between 0.2 and 60 rad/s
    constant = np.tile([1.0, 0.0, 9.81, 0.2, 0.0, 0.0], (3000, 1))
    out = vestibular.perceived(constant)
    np.testing.assert_allclose(out[[0, -1], 0], 0.4, rtol=1e-9)  # otoliths: DC gain 0.4, from the start
    np.testing.assert_allclose(out[:, 3], 0.0, atol=1e-12)  # canals: a constant rate, from rest, is not felt


def test_perceived_thresholds_are_the_step_response_peaks():
    th = vestibular.perceived_thresholds()
    np.testing.assert_allclose(th[:3] / np.array(vestibular.THRESHOLDS[:3]), 0.8, rtol=0.02)  # the otoliths' onset gain
    np.testing.assert_allclose(th[3:] / np.array(vestibular.THRESHOLDS[3:]), 1.0, rtol=0.005)
    assert vestibular.THRESHOLDS[3] == pytest.approx(math.radians(2.04))  # Benson: roll 2.04, pitch 2.07, yaw 1.5 deg/s


def test_numpy_and_jax_agree(comma):
    ref = comma[:2000]
    felt = REST + 0.4 * (ref - REST) + 0.01 * np.sin(np.arange(len(ref)))[:, None]
    ours = metrics.perception(ref, felt)
    theirs = metrics.perception(jnp.asarray(ref), jnp.asarray(felt), xp=jnp)
    for key, value in ours.items():
        np.testing.assert_allclose(np.asarray(theirs[key]), value, rtol=1e-9, atol=1e-12, err_msg=key)


def test_identical_cues_score_zero_and_holding_still_one(comma, braking):
    for ref in (comma, braking):
        assert metrics.perceived_error(ref, ref) == 0.0
        assert metrics.perceived_error(ref, zero_motion(ref)) == pytest.approx(1.0, abs=1e-12)
    batch = np.stack([braking[:3000], comma[:3000]])
    np.testing.assert_allclose(metrics.perceived_error(batch, np.broadcast_to(REST, batch.shape)), 1.0, atol=1e-12)


@pytest.fixture(scope="module")
def validation_drives():
    return [ReferencePreprocessing().apply(log).cues for log in simulate_split("validation", 0)]


@pytest.mark.parametrize("gain", [0.0, 0.25, 0.5, 0.8, 1.0])
def test_a_scaled_copy_scores_one_less_the_gain(validation_drives, comma, gain):
    for ref in validation_drives:  # cues well above the thresholds: within 0.05 of 1 - g
        assert metrics.perceived_error(ref, REST + gain * (ref - REST)) == pytest.approx(1.0 - gain, abs=0.05)
    # a mild real drive: the errors below threshold go unfelt, so the score is lower (never higher) than 1 - g
    score = metrics.perceived_error(comma, REST + gain * (comma - REST))
    assert score <= 1.0 - gain + 1e-12 and score == pytest.approx(1.0 - gain, abs=0.05 if gain <= 0.5 else 0.1)


def test_false_rotation_below_threshold_is_free_and_above_it_shows_in_the_false_cue_part(braking):
    t = np.arange(len(braking)) * 0.012
    matched = braking.copy()
    for amplitude_deg_s, felt_as_false in ((1.5, False), (5.0, True)):
        felt = matched.copy()
        felt[:, 3] += math.radians(amplitude_deg_s) * np.sin(2 * np.pi * 0.5 * t)  # a roll the car does not make
        p = metrics.perception(braking, felt)
        if not felt_as_false:
            assert p["perceived_error"] == 0.0 and p["false_cues"][3] == 0.0 and p["tilt_rate_excess_deg_s"] == 0.0
        else:
            assert p["perceived_error"] > 0.0
            assert p["perceived_error"] < 0.1  # pooled, it hides behind the matched braking ...
            assert p["false_cues"][3] > 0.5  # ... and the false-cue part shows it (1.45 units above threshold at the peak)
            assert p["tilt_rate_excess_deg_s"] > 1.0
            np.testing.assert_array_equal(p["false_cues"][[0, 1, 2, 4, 5]], 0.0)


@pytest.mark.parametrize("dt_s", [0.004, 0.012, 0.03])
def test_a_constant_input_scores_the_same_at_any_sampling(dt_s):
    ref, felt = np.array([2.0, -1.0, 9.81, 0.1, 0.0, 0.0]), np.array([1.0, 0.0, 9.81, 0.0, 0.0, 0.0])
    scores = [metrics.perception(np.tile(ref, (n, 1)), np.tile(felt, (n, 1)), dt_s) for n in (int(5 / dt_s), int(60 / dt_s))]
    expected = metrics.perception(np.tile(ref, (400, 1)), np.tile(felt, (400, 1)), 0.012)
    for p in scores:
        for key in ("perceived_error", "perceived_error_channels", "false_cues"):
            np.testing.assert_allclose(p[key], expected[key], rtol=5e-3, atol=1e-12, err_msg=key)
    # analytically: f_x at 0.4 * 1 m/s^2 (DC) against the threshold 0.8 * 0.063; omega_x constant, not felt
    th = vestibular.perceived_thresholds(dt_s)
    assert scores[0]["perceived_error_channels"][3] == 0.0
    assert scores[0]["perceived_error_channels"][0] == pytest.approx((0.4 - th[0]) / th[0], rel=1e-9)


def test_the_perceived_reward_sums_to_the_score_numerator_squared(validation_drives):
    """Over a drive, the env's per-step perceived term (weight 1, every other term off) adds up to minus the
    drive's length times the squared numerator of the perception score: the reward is the score, step by step."""
    from jaxmca.cueing import RewardWeights
    from jaxmca.env import MotionCueingEnv, rollout_drives

    length = min(len(d) for d in validation_drives[:3])
    drives = np.stack([d[:length] for d in validation_drives[:3]]).astype(np.float32)
    weights = RewardWeights(f=0.0, omega=0.0, r=0.0, envelope_exit=0.0, direction=0.0, perceived=1.0)
    env = MotionCueingEnv(drives, reward_weights=weights, window_steps=100)
    th = vestibular.perceived_thresholds()
    for name, policy, rtol in (("still", lambda obs: jnp.zeros(obs.shape[:-1] + (6,)), 1e-4),
                               ("moving", lambda obs: 0.05 * jnp.tanh(obs[..., :6] * 3.0), 1e-2)):
        felt, _, rewards, _ = rollout_drives(env, policy, drives)
        felt, refs = np.asarray(felt, np.float64), drives.astype(np.float64)
        excess = np.maximum(np.abs(vestibular.perceived(felt - refs)) - th, 0.0) / th
        np.testing.assert_allclose(np.asarray(rewards).sum(axis=1), -np.mean(excess**2, axis=-1).sum(axis=1), rtol=rtol, err_msg=name)


def test_the_state_space_model_has_the_transfer_functions_and_follows_the_filters():
    a, b, c, d = vestibular.state_space()
    for w_rad_s in (0.01, 0.3, 3.0, 30.0, 300.0):
        s = 1j * w_rad_s
        response = c @ np.linalg.solve(s * np.eye(12) - a, b) + d
        for i, (num, den) in enumerate([(vestibular.OTOLITH_NUM, vestibular.OTOLITH_DEN)] * 3 + [(vestibular.CANAL_NUM, vestibular.CANAL_DEN)] * 3):
            expected = np.polyval(num[::-1], s) / np.polyval(den[::-1], s)  # the published transfer function, evaluated directly
            assert abs(response[i, i] - expected) < 1e-9 * max(1.0, abs(expected)), (w_rad_s, i)
        assert np.count_nonzero(response - np.diag(np.diag(response))) == 0  # each channel on its own
    # Sampled at 12 ms it follows the score's Tustin filters on smooth cues (the two discretisations part on
    # content near the otoliths' fast pole, 62.5 rad/s, which a driving simulator's cues do not carry).
    t = np.arange(3000) * 0.012
    cues = REST + np.stack([np.sin(0.7 * t + k) * (1.0 + 0.3 * np.sin(3.1 * t)) for k in range(6)], axis=1) * [2.0, 2.0, 1.0, 0.2, 0.2, 0.2]
    ad, bd, cd, dd = vestibular.sampled(0.012)
    x, out = vestibular.held_state(cues[0]), []
    for u in cues:
        x = ad @ x + bd @ u
        out.append(cd @ x + dd @ u)
    tustin = vestibular.perceived(cues)
    assert np.all(np.abs(np.array(out) - tustin).max(axis=0) < 0.01 * np.abs(tustin).max(axis=0))
    np.testing.assert_allclose(out[0], tustin[0], rtol=1e-9, atol=1e-12)  # both start holding the first sample
