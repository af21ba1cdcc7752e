"""Classical washout: its filters against analytic truth, tilt coordination, the NumPy and JAX forms."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from safety import limit_violations

from jaxmca.baselines import tune_washout, washout
from jaxmca.baselines.washout import WashoutMCA, WashoutParams, coefficients, washout_step
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.filters import discrete_filter, filter_step

DT = 0.012
G = np.array([0.0, 0.0, GRAVITY_M_S2])


def run_filters(params, f_ref, omega_ref, steps):
    """The washout's own outputs (no platform) for a constant reference."""
    coeffs, state = coefficients(params, DT), washout.initial_state()
    out = []
    for _ in range(steps):
        state, pose = washout_step(params, coeffs, DT, state, np.asarray(f_ref, float), np.asarray(omega_ref, float))
        out.append((state, pose))
    return out


def test_high_passes_have_dc_gain_zero_and_the_low_pass_one():
    coeffs = coefficients(WashoutParams(), DT)
    for name in ("hp_f", "hp_omega"):
        b, a = coeffs[name]
        assert np.all(np.abs(b.sum(axis=-1)) < 1e-12 * np.abs(b).sum(axis=-1)), name  # B(z = 1) = 0
        assert np.all(a.sum(axis=-1) > 0)  # a stable filter's A(1) > 0
        state, y = np.zeros(b.shape[:-1] + (b.shape[-1] - 1,)), None
        for _ in range(int(120 / DT)):  # a constant input dies out
            y, state = filter_step(b, a, state, np.ones(b.shape[:-1]))
        assert np.abs(y).max() < 1e-6, name
    b, a = coeffs["lp_tilt"]
    np.testing.assert_allclose(b.sum(axis=-1) / a.sum(axis=-1), 1.0, rtol=1e-12)


def test_the_bilinear_transform_matches_a_first_order_high_pass():
    """s / (s + w) under Tustin: b = (1, -1) / (1 + w T / 2), a = (1, (w T / 2 - 1) / (w T / 2 + 1))."""
    w = 2.0
    b, a = discrete_filter(np.array([0.0, 1.0]), np.array([w, 1.0]), DT)
    k = w * DT / 2
    np.testing.assert_allclose(b, [1 / (1 + k), -1 / (1 + k)], rtol=1e-12)
    np.testing.assert_allclose(a, [1.0, (k - 1) / (k + 1)], rtol=1e-12)


@pytest.mark.parametrize("axis, ratio", [(0, 1.0), (1, 1.0), (0, 0.5), (1, 1.5)])
def test_a_sustained_specific_force_ends_in_the_tilt_that_aligns_gravity(axis, ratio):
    params = WashoutParams(k_f_xy=0.5, k_tilt_ratio=ratio)
    force = 2.0
    f_ref = G.copy()
    f_ref[axis] += force
    out = run_filters(params, f_ref, np.zeros(3), int(60 / DT))
    state, (offset, _, attitude, _) = out[-1]
    expected = np.arcsin(ratio * params.k_f_xy * force / GRAVITY_M_S2)
    roll, pitch = state.tilt_rad
    if axis == 0:  # forward acceleration: nose up (negative pitch about y left)
        assert pitch == pytest.approx(-expected, abs=1e-6) and roll == pytest.approx(0.0, abs=1e-12)
    else:  # to the left: positive roll about x forward (left side up)
        assert roll == pytest.approx(expected, abs=1e-6) and pitch == pytest.approx(0.0, abs=1e-12)
    # gravity in the tilted cockpit supplies the scaled force: (T^T g_up)[axis] = ratio * k_f * force
    assert (attitude.T @ G)[axis] == pytest.approx(ratio * params.k_f_xy * force, rel=1e-6)
    assert np.abs(offset).max() < 1e-3  # third-order high-pass: the head is back at neutral


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-12.0, 12.0)] * 3, *[st.floats(-1.5, 1.5)] * 3), min_size=1, max_size=120),
       st.floats(0.2, 10.0))
def test_the_tilt_rate_never_exceeds_its_limit(refs, rate_deg_s):
    params = WashoutParams(tilt_rate_max_rad_s=np.radians(rate_deg_s), lp_tilt_omega_rad_s=8.0)
    coeffs, state = coefficients(params, DT), washout.initial_state()
    for ref in refs:
        ref = np.array(ref)
        new, _ = washout_step(params, coeffs, DT, state, G + ref[:3], ref[3:])
        assert np.abs(new.tilt_rad - state.tilt_rad).max() <= params.tilt_rate_max_rad_s * DT * (1 + 1e-12)
        state = new


@pytest.fixture(scope="module")
def drive():
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    return ReferencePreprocessing().apply(simulate_split("validation")[5]).cues[:1200]  # harsh braking


def test_numpy_and_jax_washouts_agree_and_keep_the_limits(robot, config, drive):
    params = WashoutParams(k_f_xy=0.3, k_f_z=0.3, k_omega=0.3)
    mca = WashoutMCA(params, robot, config)
    out = [mca.step(ref[:3], ref[3:]) for ref in drive]
    q_np = np.array([c.q_rad for c in out])
    washout.register_jax_pytrees()
    felt_jax, q_jax = jax.jit(lambda r: washout.rollout(robot, config, params, r))(jnp.asarray(drive))
    np.testing.assert_allclose(np.asarray(q_jax), q_np, atol=1e-7)
    felt_np = np.array([np.concatenate([c.specific_force_m_s2, c.omega_rad_s]) for c in out])
    np.testing.assert_allclose(np.asarray(felt_jax), felt_np, atol=1e-5)
    assert np.ptp(q_np, axis=0).max() > 0.01  # it moves
    assert limit_violations(robot, config.dt_s, np.vstack([robot.q_neutral_rad, q_np])) == 0


def test_tilt_coordination_through_the_platform_renders_a_sustained_lateral_force(robot, config):
    """End to end with the platform's sign conventions: a steady 2 m/s^2 to the left is felt, 60 s on,
    as k_f * 2 m/s^2 to the left, from the tilt alone."""
    params = WashoutParams(k_f_xy=0.5)
    mca = WashoutMCA(params, robot, config)
    for _ in range(int(60 / DT)):
        command = mca.step(G + [0.0, 2.0, 0.0], np.zeros(3))
    assert command.specific_force_m_s2[1] == pytest.approx(1.0, abs=0.02)
    assert command.specific_force_m_s2[2] > 9.0


@pytest.mark.parametrize("path", [tune_washout.TUNED, tune_washout.TUNED_FELT])
def test_the_shipped_tuned_washouts_load_inside_their_bounds(path):
    params = tune_washout.load_tuned(path)
    assert isinstance(params, WashoutParams)
    record = json.loads(open(path).read())
    assert set(record["tuned"]) <= set(tune_washout.BOUNDS) and set(record["bounds"]) == set(record["tuned"])
    for name, (lo, hi) in record["bounds"].items():
        assert lo <= getattr(params, name) <= hi
        assert tune_washout.BOUNDS[name][0] <= lo and hi <= tune_washout.BOUNDS[name][1]  # today's box holds the file's


def test_a_bad_washout_file_is_named(tmp_path):
    bad = tmp_path / "cw.json"
    bad.write_text('{"params": {"k_f_xy": "much"}}')
    with pytest.raises(ValueError, match="cw.json: not a tuned-washout file"):
        tune_washout.load_tuned(str(bad))


def test_the_perceived_objective_adds_the_exit_and_false_cue_penalties():
    scores = {"J": np.array([1.0, 3.0]), "perceived_error": np.array([0.5, 0.7]), "exits": np.array([False, True]),
              "false_cues": np.array([[0.5, 2.0, 0, 0, 0, 0], [1.5, 0, 0, 0, 0, 3.0]])}
    assert tune_washout.objective_value(scores, "J") == pytest.approx(2.0)
    penalties = tune_washout.Penalties(exit=10.0, false_cue=2.0)
    # 0.6 + 10 * 1/2 + 2 * mean(1.0, 0.5 + 2.0)
    assert tune_washout.objective_value(scores, "perceived", penalties) == pytest.approx(0.6 + 5.0 + 2.0 * 1.75)
    with pytest.raises(ValueError, match="objective 'felt'"):
        tune_washout.objective_value(scores, "felt")


def test_the_tuning_scores_agree_with_the_numpy_washout(robot, config, drive):
    """``scores_per_drive`` (JAX, vmapped) gives the J, perception score and envelope exit of the NumPy washout run."""
    from jaxmca import envelope, metrics
    from jaxmca.deploy import run_loop

    params = WashoutParams(k_f_xy=0.3, k_f_z=0.3, k_omega=0.3)
    scores = tune_washout.scores_per_drive(robot, config, drive[None])(params)
    report = run_loop(WashoutMCA(params, robot, config), drive[:, :3], drive[:, 3:])
    assert scores["J"][0] == pytest.approx(float(metrics.objective(drive, report.felt)), abs=1e-5)
    assert scores["perceived_error"][0] == pytest.approx(float(metrics.perceived_error(drive, report.felt)), abs=1e-5)
    assert scores["exits"][0] == (envelope.run_check(robot, report.q_rad, report.felt)["envelope_exits"] > 0)
