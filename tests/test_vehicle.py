"""Vehicle physics against analytic cases: circles, friction-limited braking, standstill, top speed."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from jaxmca.constants import GRAVITY_M_S2
from jaxmca.reference.vehicle import DriverTargets, VehicleParams, rest_state, simulate

PARAMS = VehicleParams()
run = jax.jit(simulate)


def steady(n, speed, curvature=0.0, throttle=-1.0, brake=-1.0):
    full = lambda x: jnp.full(n, x, dtype=jnp.float64)  # noqa: E731
    return DriverTargets(full(speed), full(curvature), full(throttle), full(brake))


@pytest.mark.parametrize("speed, radius, side", [(15.0, 40.0, 1), (10.0, 20.0, -1), (20.0, 80.0, 1)])
def test_steady_circle(speed, radius, side):
    out = {k: np.asarray(v) for k, v in run(PARAMS, steady(2500, speed, side / radius), rest_state(speed)).items()}
    v = out["speed"][-1]
    assert v == pytest.approx(speed, rel=0.01)
    assert out["ay"][-1] == pytest.approx(side * v**2 / radius, rel=0.05)
    assert out["yaw_rate"][-1] == pytest.approx(side * v / radius, rel=0.05)
    assert np.sign(out["roll"][-1]) == side  # outward: right side down in a left turn (positive roll)
    # At the head, in the rolled body frame, gravity adds g sin(roll) to the lateral specific force.
    expected_fy = out["ay"][-1] * np.cos(out["roll"][-1]) + GRAVITY_M_S2 * np.sin(out["roll"][-1])
    assert out["f"][-1, 1] == pytest.approx(expected_fy, rel=0.03)
    assert out["omega"][-1, 2] == pytest.approx(out["yaw_rate"][-1], rel=0.01)


def test_an_active_body_leans_into_the_turn_and_pitches_nose_up_under_braking():
    """Gain 2: the load-transfer moment reversed, so the steady roll and the braking pitch are the passive
    body's mirrored (the same stiffness against the same moment, up to the small gravity term)."""
    active = PARAMS.replace(active_roll_gain=2.0, active_pitch_gain=2.0)
    turn = steady(2500, 15.0, 1 / 40.0)
    passive_roll, active_roll = (float(run(p, turn, rest_state(15.0))["roll"][-1]) for p in (PARAMS, active))
    assert passive_roll > 0 > active_roll and abs(active_roll) == pytest.approx(passive_roll, rel=0.1)
    braking = steady(500, 0.0, brake=1.0)
    passive_pitch, active_pitch = (np.asarray(run(p, braking, rest_state(25.0))["pitch"][20:50]) for p in (PARAMS, active))
    assert np.all(passive_pitch > 0) and np.all(active_pitch < 0)
    np.testing.assert_allclose(-active_pitch, passive_pitch, rtol=0.1)


def test_friction_limited_braking_and_nose_dive():
    out = {k: np.asarray(v) for k, v in run(PARAMS, steady(500, 0.0, brake=1.0), rest_state(25.0)).items()}
    moving = out["speed"] > 2.0
    decel = -np.mean(out["ax"][moving][10:])
    assert decel == pytest.approx(PARAMS.friction_mu * GRAVITY_M_S2, rel=0.05)
    assert np.all(out["pitch"][20:50] > 0)  # positive pitch about y (left) = nose down
    assert np.all(out["f"][20:50, 0] < -8.0)
    assert out["speed"][-1] == 0.0


def test_standstill_feels_gravity_only():
    out = run(PARAMS, steady(300, 0.0, curvature=0.05, brake=0.3), rest_state(0.0))
    np.testing.assert_allclose(np.asarray(out["f"]), np.tile([0.0, 0.0, GRAVITY_M_S2], (300, 1)), atol=1e-12)
    np.testing.assert_allclose(np.asarray(out["omega"]), 0.0, atol=1e-12)


def test_full_throttle_launch_and_top_speed_plateau():
    out = {k: np.asarray(v) for k, v in run(PARAMS, steady(25000, 100.0, throttle=1.0), rest_state(0.0)).items()}
    assert out["ax"][20] > 4.0  # traction-limited launch
    p = PARAMS
    resist = lambda v: 0.5 * p.air_density_kg_m3 * p.drag_area_m2 * v**2 + p.rolling_resistance * p.mass_kg * GRAVITY_M_S2  # noqa: E731
    v_max = brentq(lambda v: p.engine_power_w / v - resist(v), 10.0, 100.0)
    assert out["speed"][-1] == pytest.approx(v_max, rel=0.02)
    assert abs(out["speed"][-1] - out["speed"][-1000]) < 0.2  # plateau: under 0.2 m/s in the last 12 s
    assert np.all(np.diff(out["speed"]) >= -1e-9)


def test_vmapped_drives_match_single_drives():
    targets = DriverTargets(
        jnp.array([[12.0] * 200, [20.0] * 200]), jnp.array([[0.02] * 200, [-0.01] * 200]), -jnp.ones((2, 200)), -jnp.ones((2, 200))
    )
    batch = jax.jit(jax.vmap(simulate, in_axes=(None, 0)))(PARAMS, targets)
    for i in range(2):
        single = run(PARAMS, jax.tree_util.tree_map(lambda x: x[i], targets))
        np.testing.assert_allclose(np.asarray(batch["f"][i]), np.asarray(single["f"]), atol=1e-12)
