"""The feedback washout (the warm start's teacher): analytic steady states through the platform model,
rest at rest, NumPy/JAX parity."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import cueing
from jaxmca import platform as P
from jaxmca.baselines import feedback_washout as F
from jaxmca.so3 import rot_zyx

G = np.array([0.0, 0.0, 9.81])


def run(robot, config, params, f_ref, seconds, omega_ref=np.zeros(3)):
    state = P.initial_state(robot, config)
    felt = cueing.rest_output(robot, state)
    origin = state.head_pos_m.copy()
    for _ in range(int(round(seconds / config.dt_s))):
        action = F.action(params, config.jerk_scale_m_s3, config.ang_acc_scale_rad_s2, f_ref - G, omega_ref, state.head_pos_m - origin,
                          state.head_vel_m_s, state.head_acc_m_s2, felt.euler_rad, felt.omega_rad_s)
        state, felt = P.step_jerk(robot, config, state, action)
    return state, felt, origin


def test_at_rest_it_holds_still():
    action = F.action(F.FeedbackWashoutParams(), 20.0, 1.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.array_equal(action, np.zeros(6))


def test_a_sustained_force_settles_to_the_tilt_and_offset_of_its_gains(robot, config):
    """Constant f_x = 2 m/s^2: pitch -> -asin(k_tilt_pitch f / g) (gravity renders k_tilt_pitch f), and the head
    rests where the position spring balances the wanted acceleration, p = acc_rate a* / pos_gain."""
    params = F.FeedbackWashoutParams(k_tilt_roll=0.05)  # the roll's gain does not act on f_x
    state, felt, origin = run(robot, config, params, G + [2.0, 0.0, 0.0], 25.0)
    pitch = -np.arcsin(params.k_tilt_pitch * 2.0 / 9.81)
    assert felt.euler_rad[1] == pytest.approx(pitch, abs=1e-3)
    assert felt.specific_force_m_s2[0] == pytest.approx(params.k_tilt_pitch * 2.0, abs=0.01)
    wanted_acc = rot_zyx(felt.euler_rad, np) @ (np.array([params.k_f_x, params.k_f_y, params.k_f_z]) * [2.0, 0.0, 0.0])
    np.testing.assert_allclose(state.head_pos_m - origin, params.acc_rate_1_s * wanted_acc / params.pos_gain_1_s3, atol=2e-3)
    assert np.abs(state.head_vel_m_s).max() < 1e-3


def test_a_sustained_yaw_rate_settles_where_the_cubic_return_balances_it(robot, config):
    """Constant omega_z = 0.3 rad/s (a steady turn): the yaw settles at the real root of
    ``(yaw_return + cubic psi^2) psi = k_omega_yaw omega_z``, and the felt yaw rate goes back to 0."""
    params = F.FeedbackWashoutParams(k_tilt_pitch=0.0, k_tilt_roll=0.0, k_f_x=0.0, k_f_y=0.0, k_f_z=0.0, k_omega_yaw=0.3, yaw_return_1_s=0.2, yaw_return_cubic_1_s_rad2=4.0)
    _, felt, _ = run(robot, config, params, G, 30.0, omega_ref=np.array([0.0, 0.0, 0.3]))
    roots = np.roots([4.0, 0.0, 0.2, -0.3 * 0.3])
    psi = float(roots[np.abs(roots.imag) < 1e-12].real[0])
    assert felt.euler_rad[2] == pytest.approx(psi, abs=2e-3)
    assert abs(felt.omega_rad_s[2]) < 1e-3


def test_numpy_and_jax_agree(rng):
    params = F.FeedbackWashoutParams()
    parts = [rng.normal(size=(50, 3)) * s for s in (3.0, 0.3, 0.2, 0.3, 2.0, 0.2, 0.3)]
    a_np = F.action(params, 20.0, 1.0, *parts)
    a_jax = F.action(params, 20.0, 1.0, *(jnp.asarray(p) for p in parts), xp=jnp)
    np.testing.assert_allclose(np.asarray(a_jax), a_np, atol=1e-9)
    assert np.abs(a_np).max() <= 1.0


def test_each_axis_has_its_own_gains_and_old_files_shared_them():
    """A lateral force rolls by k_tilt_roll alone; a roll rate is followed by k_omega_roll alone; a file
    from before the split (one k_tilt, k_f_xy, k_omega) sets both axes."""
    params = F.FeedbackWashoutParams(k_tilt_roll=0.2, k_tilt_pitch=0.0, k_omega_roll=0.5, k_omega_pitch=0.0, tilt_gain_1_s=100.0,
                                     tilt_rate_max_rad_s=10.0, ang_acc_max_rad_s2=1e3)  # no rate or acceleration bound binds
    zeros = np.zeros(3)
    lateral = F.action(params, 20.0, 100.0, np.array([3.0, 3.0, 0.0]), zeros, zeros, zeros, zeros, zeros, zeros)
    roll_rate_wanted = params.tilt_gain_1_s * np.arcsin(0.2 * 3.0 / 9.81)
    assert lateral[3] * 100.0 == pytest.approx(params.omega_rate_1_s * roll_rate_wanted, rel=1e-9)
    assert lateral[4] == 0.0  # no pitch for f_x: its tilt gain is 0
    turning = F.action(params, 20.0, 100.0, zeros, np.array([0.1, 0.1, 0.0]), zeros, zeros, zeros, zeros, zeros)
    np.testing.assert_allclose(turning[3:5] * 100.0, [params.omega_rate_1_s * 0.5 * 0.1, 0.0], atol=1e-12)
    old = F.FeedbackWashoutParams.from_dict({"k_f_xy": 0.1, "k_tilt": 0.2, "k_omega": 0.4})
    assert (old.k_f_x, old.k_f_y, old.k_tilt_pitch, old.k_tilt_roll, old.k_omega_roll, old.k_omega_pitch) == (0.1, 0.1, 0.2, 0.2, 0.4, 0.4)
