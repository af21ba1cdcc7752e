"""The NMPC with its cost on what the driver perceives (the vestibular model as 12 more states, the
perceived error above the thresholds, the tilt rate above the canals'): it plans from the vestibular state
of what it made the driver feel; on a short drive it lowers the perception score against the physical cost
inside the envelope and the limits, and its tilt-rate term keeps tilt coordination below the canals'
threshold; its real-time iteration stays close to IPOPT with the vestibular states."""

import numpy as np
import pytest
from safety import limit_violations
from test_nmpc import short_drive
from test_nmpc_envelope import CONFIG, ENVELOPE, ROBOT, circle, margins_of

from jaxmca import metrics, vestibular
from jaxmca.baselines.nmpc import NMPCMCA, NMPCConfig
from jaxmca.deploy import run_loop

PERCEIVED = ENVELOPE.replace(perceived_weight=0.1)


@pytest.fixture(scope="module")
def runs():
    """Per cost, the NMPC and its run on ``short_drive``."""
    f, omega = short_drive()
    out = {}
    for name, settings in (("physical", ENVELOPE), ("perceived", PERCEIVED), ("tilt", PERCEIVED.replace(tilt_rate_weight=10.0))):
        mca = NMPCMCA(ROBOT, CONFIG, settings)
        out[name] = mca, run_loop(mca, f, omega)
    return out


def test_it_plans_from_the_vestibular_state_of_what_it_made_the_driver_feel(runs):
    mca, report = runs["perceived"]
    f, omega = short_drive()
    ref = np.concatenate([f, omega], axis=1)
    a, b, _, _ = vestibular.sampled(CONFIG.dt_s)
    x = vestibular.held_state(metrics.REST_CUES - ref[0])  # before the first step: at rest, holding the first error
    for felt, r in zip(report.felt[:-1], ref[:-1]):
        x = a @ x + b @ (felt - r)
    np.testing.assert_allclose(mca._vestibular, x, rtol=1e-9, atol=1e-12)  # what the last step planned from


def test_the_perceived_cost_lowers_the_perception_score_inside_the_envelope(runs):
    f, omega = short_drive()
    ref = np.concatenate([f, omega], axis=1)
    scores = {name: metrics.perception(ref, report.felt) for name, (_, report) in runs.items()}
    # Measured 2026-12-20: 0.555 physical, 0.402 perceived, 0.792 with the tilt term at 10.
    assert scores["perceived"]["perceived_error"] < scores["physical"]["perceived_error"] - 0.1
    # The perceived cost tilts faster than the canals' threshold (5.8 -> 10.6 deg/s RMS); the tilt-rate term holds it back (1.4).
    assert scores["tilt"]["tilt_rate_excess_deg_s"] < 0.5 * scores["perceived"]["tilt_rate_excess_deg_s"]
    for name, (mca, report) in runs.items():
        assert margins_of(report).min() >= 0.0, name
        assert limit_violations(ROBOT, CONFIG.dt_s, np.concatenate([ROBOT.q_neutral_rad[None], report.q_rad])) == 0, name
        assert mca.solves.summary()["failed"] == 0, name


def test_rti_stays_close_to_ipopt_with_the_vestibular_states():
    f, omega = circle(seconds=2.0)  # the turn's onset (IPOPT takes about 20 s per simulated second here)
    settings = PERCEIVED.replace(tilt_rate_weight=0.1)
    rti = run_loop(NMPCMCA(ROBOT, CONFIG, settings), f, omega)
    ipopt = NMPCMCA(ROBOT, CONFIG, settings, solver="ipopt")
    converged = run_loop(ipopt, f, omega)
    assert ipopt.solves.summary()["failed"] == 0, ipopt.solves.summary()
    # the tolerances of the other RTI tests (joints 0.03 rad, f 0.4 m/s^2, omega 0.04 rad/s)
    assert np.abs(rti.q_rad - converged.q_rad).max() < 0.03
    assert np.abs(rti.felt[:, :3] - converged.felt[:, :3]).max() < 0.4
    assert np.abs(rti.felt[:, 3:] - converged.felt[:, 3:]).max() < 0.04
    assert np.abs(converged.felt[:, 1]).max() > 1.0  # the turn is rendered: the perceived cost acts


def test_a_negative_weight_is_refused_by_name():
    for name in ("perceived_weight", "tilt_rate_weight", "q_weight"):
        with pytest.raises(ValueError, match=f"'{name}'"):
            NMPCConfig(**{name: -1.0})
