"""The pose follower (``platform.step_pose``) under saturation: braking-aware towards its target,
synchronised joints, a far or unreachable target approached without overshoot or oscillation."""

import numpy as np
import pytest
from safety import limit_violations

from jaxmca import kinematics as K
from jaxmca import platform as P

SECONDS = lambda t, dt: int(round(t / dt))  # noqa: E731


def follow(robot, config, offset_fn, seconds, twist_fn=None):
    """Head position offsets (T, 3), felt specific force (T, 3) and joints (T+1, 6) following a target
    pose ``neutral + offset_fn(t)`` at the neutral orientation (and its velocity ``twist_fn(t)``)."""
    state = P.initial_state(robot, config)
    p0, r0 = state.head_pos_m.copy(), state.head_rot
    offsets, forces, qs = [], [], [state.q_rad]
    for k in range(SECONDS(seconds, config.dt_s)):
        t = (k + 1) * config.dt_s
        vel = None if twist_fn is None else twist_fn(t)
        state, out = P.step_pose(robot, config, state, p0 + offset_fn(t), r0, vel, None if vel is None else np.zeros(3))
        offsets.append(state.head_pos_m - p0)
        forces.append(out.specific_force_m_s2)
        qs.append(state.q_rad)
    return np.array(offsets), np.array(forces), np.array(qs)


def rest_to_rest_time(robot, q_start, q_end):
    """The slowest joint's time-optimal rest-to-rest move (bang-bang, or with a cruise at top speed)."""
    lim = robot.limits
    d, a, v = np.abs(q_end - q_start), lim.qdd_max_rad_s2, lim.qd_max_rad_s
    return float(np.max(np.where(d >= v * v / a, d / v + v / a, 2.0 * np.sqrt(d / a))))


def test_a_step_target_settles_without_overshoot_in_the_time_the_limits_allow(robot, config):
    start = P.initial_state(robot, config)
    q = start.q_rad.copy()
    for _ in range(100):  # the target's joints, solved to convergence
        pos, rot, jac = K.head_pose_and_jacobian(robot, q)
        q = q + K.dls_pseudo_inverse(jac, 1e-6) @ K.pose_error(start.head_pos_m + [0.5, 0, 0], start.head_rot, pos, rot)
    t_min = rest_to_rest_time(robot, start.q_rad, q)  # 1.22 s: A2's bang-bang
    offsets, forces, qs = follow(robot, config, lambda t: np.array([0.5, 0.0, 0.0]), 4.0)
    error = np.linalg.norm(offsets - [0.5, 0.0, 0.0], axis=1)
    assert offsets[:, 0].max() <= 0.5 * 1.01  # overshoot below 1 %
    outside = np.nonzero(error > 0.005)[0]
    settle_s = (outside[-1] + 1) * config.dt_s
    assert settle_s <= t_min + 0.25, (settle_s, t_min)
    assert error[-1] < 1e-9 and np.abs(qs[-1] - qs[-2]).max() < 1e-12  # there, at rest
    assert 9.0 < forces[:, 2].min() and forces[:, 2].max() < 10.6  # synchronised joints: no vertical jolt
    assert limit_violations(robot, config.dt_s, qs) == 0


def cosine_ramp(amplitude_m, duration_s=4.0):
    offset = lambda t: np.array([amplitude_m * 0.5 * (1 - np.cos(np.pi * min(t, duration_s) / duration_s)), 0.0, 0.0])
    velocity = lambda t: np.array([amplitude_m * 0.5 * np.pi / duration_s * np.sin(np.pi * t / duration_s) if t < duration_s else 0.0, 0.0, 0.0])
    return offset, velocity


def test_a_reachable_ramp_is_followed_exactly_given_its_velocity(robot, config):
    offset, velocity = cosine_ramp(0.3)
    offsets, forces, qs = follow(robot, config, offset, 5.0, velocity)
    wanted = np.array([offset((k + 1) * config.dt_s) for k in range(len(offsets))])
    assert np.abs(offsets - wanted).max() < 1e-4
    # Without the velocity the follower brakes for a target it takes to be at rest: it lags, within 1 cm.
    offsets, _, _ = follow(robot, config, offset, 5.0)
    assert np.abs(offsets - wanted).max() < 0.01 and np.abs(offsets[-1] - wanted[-1]).max() < 1e-6


def test_an_unreachable_ramp_ends_at_rest_at_the_nearest_pose_without_a_jolt(robot, config):
    """1 m forward is out of reach (A2 stops at -50 deg): the head stops at the edge, gently."""
    offset, _ = cosine_ramp(1.0)
    offsets, forces, qs = follow(robot, config, offset, 7.0)
    after_ramp = offsets[SECONDS(4.5, config.dt_s):]
    assert np.abs(after_ramp - after_ramp[-1]).max() < 1e-3  # no oscillation once the target stops
    assert np.abs(qs[-1] - qs[-2]).max() < 1e-12  # at rest
    assert 0.6 < offsets[-1, 0] < 0.9  # as far forward as the arm reaches
    assert 6.0 < forces[:, 2].min() and forces[:, 2].max() < 14.0  # the shipped code felt -4.2 .. +18
    assert limit_violations(robot, config.dt_s, qs) == 0


def test_a_target_5_m_away_ends_at_rest(robot, config):
    offsets, forces, qs = follow(robot, config, lambda t: np.array([5.0, 0.0, 0.0]), 12.0)
    assert np.abs(qs[-1] - qs[-2]).max() < 1e-12
    assert np.abs(offsets[-SECONDS(4, config.dt_s):] - offsets[-1]).max() < 1e-9  # still for the last 4 s
    assert offsets[-1, 0] > 0.6  # it went towards the target, not around the base
    assert forces[:, 2].min() > 0.0  # the driver stays in the seat
    assert limit_violations(robot, config.dt_s, qs) == 0


@pytest.mark.parametrize("bad", ["pos", "rot", "vel"])
def test_a_non_finite_target_or_twist_brakes(robot, config, bad):
    state = P.initial_state(robot, config)
    pos, rot, vel = state.head_pos_m + [0.1, 0, 0], state.head_rot.copy(), np.zeros(3)
    {"pos": pos, "rot": rot, "vel": vel}[bad][..., 0] = np.nan
    _, out = P.step_pose(robot, config, state, pos, rot, vel, np.zeros(3))
    assert bool(out.input_rejected)


def test_the_follower_weights_are_the_acceleration_limits_to_a_power_and_a_weighted_step_target_still_settles(robot, config):
    """``follower_joint_weights``: (qdd_max / max)^power, None for power 0; the weighted follower still brings the
    head to a reachable target and to rest, inside every joint limit (the weights change the path, not the goal)."""
    assert P.follower_joint_weights(robot, 0.0) is None
    a = robot.limits.qdd_max_rad_s2
    weights = P.follower_joint_weights(robot, 2.0)
    np.testing.assert_allclose(weights, (a / a.max()) ** 2)
    assert weights.max() == 1.0 and int(np.argmin(weights)) == 3  # A4 changes its speed slowest
    state = P.initial_state(robot, config)
    p0, r0 = state.head_pos_m.copy(), state.head_rot
    target_rot = r0 @ np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.2), -np.sin(0.2)], [0.0, np.sin(0.2), np.cos(0.2)]])
    qs = [state.q_rad]
    for _ in range(SECONDS(4.0, config.dt_s)):
        state, out = P.step_pose(robot, config, state, p0 + [0.0, 0.3, 0.0], target_rot, joint_weights=weights)
        qs.append(state.q_rad)
    assert np.linalg.norm(state.head_pos_m - p0 - [0.0, 0.3, 0.0]) < 1e-6
    assert np.abs(K.pose_error(p0 + [0.0, 0.3, 0.0], target_rot, state.head_pos_m, state.head_rot)).max() < 1e-6
    assert np.abs(qs[-1] - qs[-2]).max() < 1e-9
    assert limit_violations(robot, config.dt_s, np.array(qs)) == 0
