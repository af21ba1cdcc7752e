"""The platform step: analytic cases, limit safety (hypothesis), safe handling of NaN/inf, JAX/NumPy parity."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_joints
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safety import limit_violations

from jaxmca import jax_backend as jb
from jaxmca import platform as P
from jaxmca import so3
from jaxmca.robot import DEG

G = 9.81


def run_numpy(robot, config, state, inputs, step):
    """Apply step(robot, config, state, x) for each x; return the q trajectory (with the start) and outputs."""
    qs, outs = [state.q_rad], []
    for x in inputs:
        state, out = step(robot, config, state, x)
        qs.append(state.q_rad)
        outs.append(out)
    return np.array(qs), outs, state


def test_rest_stays_at_rest(robot, config):
    state = P.initial_state(robot, config)
    qs, outs, _ = run_numpy(robot, config, state, np.zeros((100, 6)), P.step_jerk)
    np.testing.assert_allclose(qs, np.broadcast_to(robot.q_neutral_rad, qs.shape), atol=1e-12)
    np.testing.assert_allclose(outs[-1].specific_force_m_s2, [0.0, 0.0, G], atol=1e-9)
    np.testing.assert_allclose(outs[-1].omega_rad_s, np.zeros(3), atol=1e-9)
    np.testing.assert_allclose(outs[-1].euler_rad, np.zeros(3), atol=1e-9)


def test_first_step_of_jerk_gives_expected_specific_force(robot, config):
    """From rest, jerk j for one step: a = j dt, so f^C = (j dt, 0, g) (Euler integration and differentiation)."""
    state = P.initial_state(robot, config)
    action = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.0])
    state, out = P.step_jerk(robot, config, state, action)
    expected = action[:3] * config.jerk_scale_m_s3 * config.dt_s + np.array([0.0, 0.0, G])
    np.testing.assert_allclose(out.specific_force_m_s2, expected, atol=1e-6)
    assert not out.joint_limited.any()


def test_angular_acceleration_gives_expected_angular_velocity(robot, config):
    state = P.initial_state(robot, config)
    action = np.array([0.0, 0.0, 0.0, 0.02, -0.03, 0.01])
    for k in range(1, 4):
        state, out = P.step_jerk(robot, config, state, action)
        expected = k * action[3:] * config.ang_acc_scale_rad_s2 * config.dt_s
        np.testing.assert_allclose(out.omega_rad_s, expected, atol=1e-6)


def smooth_pose_path(start_pos, start_rot, goal_pos, goal_rot, n_move, n_hold):
    """Poses from start to goal along a smoothstep blend over n_move steps, then n_hold at the goal."""
    rotvec = so3.log_map(goal_rot @ start_rot.T, np)
    for k in range(n_move + n_hold):
        s = min(k / n_move, 1.0)
        s = s * s * (3 - 2 * s)
        yield start_pos + s * (goal_pos - start_pos), so3.exp_map(s * rotvec, np) @ start_rot


@pytest.mark.parametrize("pitch_deg", [-8.0, 5.0])
def test_static_tilt_gives_gravity_component(robot, config, pitch_deg):
    """Hold the cockpit pitched by theta about its y axis: f^C = Ry(theta)^T (0, 0, g)."""
    state = P.initial_state(robot, config)
    rot = so3.exp_map(np.array([0.0, pitch_deg * DEG, 0.0]), np)
    target_pos = state.head_pos_m.copy()
    for pose in smooth_pose_path(target_pos, state.head_rot, target_pos, rot, 300, 100):
        state, out = P.step_pose(robot, config, state, *pose)
    theta = pitch_deg * DEG
    np.testing.assert_allclose(out.specific_force_m_s2, [-G * np.sin(theta), 0.0, G * np.cos(theta)], atol=1e-6)
    np.testing.assert_allclose(out.euler_rad, [0.0, theta, 0.0], atol=1e-9)
    np.testing.assert_allclose(state.head_pos_m, target_pos, atol=1e-9)


def test_joint_acceleration_entry_brakes_before_the_limit(robot, config):
    """Full acceleration towards the upper limits: every joint stops at (not past) its limit."""
    state = P.initial_state(robot, config)
    push = np.full((2500, 6), 1e3)
    qs, outs, state = run_numpy(robot, config, state, push, P.step_joint_acc)
    assert limit_violations(robot, config.dt_s, qs) == 0
    assert np.all(robot.limits.q_max_rad - state.q_rad < 1.0 * DEG)
    assert np.all(np.abs(state.qd_rad_s) < 0.05)
    assert outs[-1].joint_limited.all()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_brakes_then_holds(robot, config, bad):
    state = P.initial_state(robot, config)
    _, _, state = run_numpy(robot, config, state, np.tile([1.0, -1.0, 1.0, 1.0, -1.0, 1.0], (30, 1)), P.step_jerk)
    moving = np.abs(state.qd_rad_s)
    assert moving.max() > 0.01
    action = np.zeros(6)
    action[3] = bad
    speeds = []
    for _ in range(200):
        state, out = P.step_jerk(robot, config, state, action)
        assert out.input_rejected
        speeds.append(np.abs(state.qd_rad_s))
    speeds = np.array(speeds)
    assert np.all(np.diff(speeds, axis=0) <= 1e-12)  # every joint slows down, never speeds up
    assert np.all(speeds[-1] == 0.0)
    assert np.all(np.isfinite(state.q_rad)) and np.all(np.isfinite(state.ik_pinv))


def test_step_pose_reaches_a_reachable_target(robot, config, rng):
    from jaxmca import kinematics as K

    state = P.initial_state(robot, config)
    q_goal = robot.q_neutral_rad + rng.uniform(-0.1, 0.1, 6)
    target = K.head_pose(robot, q_goal)
    for pose in smooth_pose_path(state.head_pos_m, state.head_rot, *target, 300, 100):
        state, _ = P.step_pose(robot, config, state, *pose)
    np.testing.assert_allclose(state.head_pos_m, target[0], atol=1e-7)
    np.testing.assert_allclose(state.head_rot, target[1], atol=1e-7)


def test_the_follower_weighted_on_orientation_gives_up_head_position_for_the_tilt(robot, config, rng):
    """A nose-down pitch of 24 deg about the neutral head point is out of reach (A5's stop at +50 deg, 25 deg from
    neutral, ``docs/platform.md``): the unweighted follower (``follower_task_weights(1)`` is None) ends short of it,
    the one weighting the orientation error 10 m/rad ends nearer the pitch and farther from the head point, both
    inside the joint limits. A reachable pose both reach alike, however the error is weighted."""
    from jaxmca import kinematics as K

    assert P.follower_task_weights(1.0) is None and P.follower_task_weights(1.0, 1.0) is None
    np.testing.assert_array_equal(P.follower_task_weights(10.0), [1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
    np.testing.assert_array_equal(P.follower_task_weights(1.0, 10.0), [1.0, 1.0, 1.0, 1.0, 10.0, 1.0])
    start = P.initial_state(robot, config)
    goal_rot = start.head_rot @ so3.exp_map(np.array([0.0, np.radians(24.0), 0.0]), np)
    ends = {}
    for weights in ((1.0, 0.0), (10.0, 0.0), (1.0, 10.0)):
        state, qs = start, [start.q_rad]
        for pose in smooth_pose_path(start.head_pos_m, start.head_rot, start.head_pos_m, goal_rot, 300, 200):
            state, _ = P.step_pose(robot, config, state, *pose, task_weights=P.follower_task_weights(*weights))
            qs.append(state.q_rad)
        assert limit_violations(robot, config.dt_s, np.array(qs)) == 0
        err = K.pose_error(start.head_pos_m, goal_rot, state.head_pos_m, state.head_rot)
        ends[weights] = np.linalg.norm(err[:3]), np.degrees(np.linalg.norm(err[3:]))
    unweighted = ends[1.0, 0.0]
    assert unweighted[1] > 5.0  # the unweighted follower stays more than 5 deg short of the pitch
    for weights in ((10.0, 0.0), (1.0, 10.0)):  # on every rotation, or on the pitch alone: the error here is a pitch
        assert ends[weights][1] < 0.5 * unweighted[1] and ends[weights][0] > unweighted[0]

    q_goal = robot.q_neutral_rad + rng.uniform(-0.1, 0.1, 6)
    target = K.head_pose(robot, q_goal)
    for weight in (1.0, 10.0):
        state = start
        for pose in smooth_pose_path(start.head_pos_m, start.head_rot, *target, 300, 100):
            state, _ = P.step_pose(robot, config, state, *pose, task_weights=P.follower_task_weights(weight))
        np.testing.assert_allclose(state.head_pos_m, target[0], atol=1e-7)
        np.testing.assert_allclose(state.head_rot, target[1], atol=1e-7)


def test_the_soft_stop_caps_the_speed_towards_each_limit_at_its_braking_distance(robot, config):
    """``soft_stop_velocity``: towards each limit, the speed from which the joint stops within its room at the given
    deceleration after one step, ``-a h + sqrt((a h)^2 + 2 a room)`` (the limiter's rule at ``a``); slower wanted speeds,
    and speeds away from the nearer limit, pass as they are. ``follower_stop_deceleration`` is that fraction of
    ``qdd_max``, None for 0 and 1."""
    lim, h = robot.limits, config.dt_s
    assert P.follower_stop_deceleration(robot, 0.0) is None and P.follower_stop_deceleration(robot, 1.0) is None
    a = P.follower_stop_deceleration(robot, 0.3)
    np.testing.assert_allclose(a, 0.3 * lim.qdd_max_rad_s2)
    room = np.radians([1.0, 2.0, 0.5, 3.0, 0.2, 4.0])
    near_upper = lim.q_max_rad - room
    expected = -a * h + np.sqrt((a * h) ** 2 + 2.0 * a * room)
    np.testing.assert_allclose(P.soft_stop_velocity(robot, h, near_upper, np.full(6, 10.0), a), expected, rtol=1e-12)
    np.testing.assert_allclose(P.soft_stop_velocity(robot, h, lim.q_min_rad + room, np.full(6, -10.0), a), -expected, rtol=1e-12)
    slow = 0.5 * expected
    np.testing.assert_array_equal(P.soft_stop_velocity(robot, h, near_upper, slow, a), slow)
    away = np.full(6, -0.5)  # away from the upper limit, far from the lower
    np.testing.assert_array_equal(P.soft_stop_velocity(robot, h, near_upper, away, a), away)
    assert np.isnan(P.soft_stop_velocity(robot, h, near_upper, np.full(6, np.nan), a)).all()  # left for _advance to brake on


def test_the_follower_brakes_into_a_stop_at_its_own_deceleration(robot, config):
    """The unreachable 24 deg pitch runs A5 into its +50 deg stop: the follower alone brakes it at its ``qdd_max``
    (1.6 rad/s^2); with ``stop_deceleration_rad_s2`` at 0.3 of it, A5 brakes at that (within a step's rounding of the
    discrete rule), reaches the same stop, and every joint keeps its limits."""
    start = P.initial_state(robot, config)
    goal_rot = start.head_rot @ so3.exp_map(np.array([0.0, np.radians(24.0), 0.0]), np)
    braking = {}
    for fraction in (0.0, 0.3):
        state, qs = start, [start.q_rad]
        for pose in smooth_pose_path(start.head_pos_m, start.head_rot, start.head_pos_m, goal_rot, 300, 200):
            state, _ = P.step_pose(robot, config, state, *pose, stop_deceleration_rad_s2=P.follower_stop_deceleration(robot, fraction))
            qs.append(state.q_rad)
        qs = np.array(qs)
        assert limit_violations(robot, config.dt_s, qs) == 0
        np.testing.assert_allclose(qs[-1, 4], robot.limits.q_max_rad[4], atol=1e-9)  # A5 ends on its stop either way
        braking[fraction] = -np.diff(qs[:, 4], 2).min() / config.dt_s ** 2  # A5's hardest deceleration, rad/s^2
    a5 = robot.limits.qdd_max_rad_s2[4]
    assert braking[0.0] > 0.9 * a5
    assert braking[0.3] < 0.33 * a5


def test_the_task_weighting_is_about_the_cockpit_axes(rng):
    """``weighted_task``: the position rows times their weights; a rotation error about the turned cockpit's y axis
    (its pitch) times the pitch weight, one about its x or z axis times theirs; three equal weights are that weight
    times the identity."""
    head_rot = so3.exp_map(rng.normal(0.0, 1.0, 3), np)
    task = P.weighted_task(np.array([2.0, 3.0, 4.0, 1.0, 10.0, 5.0]), head_rot)
    np.testing.assert_allclose(task[:3, :3], np.diag([2.0, 3.0, 4.0]))
    np.testing.assert_allclose(task[:3, 3:], 0.0)
    np.testing.assert_allclose(task[3:, :3], 0.0)
    for axis, weight in zip(range(3), (1.0, 10.0, 5.0)):
        np.testing.assert_allclose(task[3:, 3:] @ head_rot[:, axis], weight * head_rot[:, axis], atol=1e-12)
    np.testing.assert_allclose(P.weighted_task(np.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0]), head_rot)[3:, 3:], 3.0 * np.eye(3), atol=1e-12)
    batch = np.stack([head_rot, np.eye(3)])
    np.testing.assert_allclose(np.asarray(P.weighted_task(np.array([1.0, 1.0, 1.0, 1.0, 10.0, 5.0]), jnp.asarray(batch), jnp))[0, 3:, 3:],
                               task[3:, 3:], atol=1e-12)


def test_the_weighted_follower_steps_alike_in_jax_and_numpy(robot, config):
    """``step_pose`` with ``task_weights`` (and the joints' weights and the soft stop, which brakes A5 on this path),
    under jax.numpy as under NumPy, float64, at every step (the soft stop acts on the way; the path ends on A5's stop
    with or without it)."""
    state_np = P.initial_state(robot, config)
    state_jax = jb.initial_state(robot, config)
    goal_rot = state_np.head_rot @ so3.exp_map(np.array([0.05, np.radians(24.0), 0.0]), np)
    weights = dict(task_weights=P.follower_task_weights(2.0, 6.0), joint_weights=P.follower_joint_weights(robot, 2.0),
                   stop_deceleration_rad_s2=P.follower_stop_deceleration(robot, 0.3))
    step = jax.jit(lambda s, pos, rot: jb.step_pose(robot, config, s, pos, rot, **weights))
    for pose in smooth_pose_path(state_np.head_pos_m + np.array([0.1, 0.0, -0.05]), state_np.head_rot, state_np.head_pos_m, goal_rot, 150, 50):
        state_np, out_np = P.step_pose(robot, config, state_np, *pose, **weights)
        state_jax, out_jax = step(state_jax, jnp.asarray(pose[0]), jnp.asarray(pose[1]))
        np.testing.assert_allclose(np.asarray(state_jax.q_rad), state_np.q_rad, atol=1e-9)
        np.testing.assert_allclose(np.asarray(out_jax.specific_force_m_s2), out_np.specific_force_m_s2, atol=1e-6)


finite_or_not = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(-1e300, 1e300),
    st.sampled_from([-1.0, 1.0, 0.0, np.nan, np.inf, -np.inf]),
)


@st.composite
def action_sequences(draw):
    n = draw(st.integers(20, 250))
    kind = draw(st.sampled_from(["random", "saturated", "alternating", "mixed"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if kind == "random":
        actions = rng.uniform(-1, 1, (n, 6))
    elif kind == "saturated":
        actions = np.where(rng.random((n, 6)) < 0.5, -1.0, 1.0)
        actions = np.repeat(actions[:: max(1, n // 5)], max(1, n // 5), axis=0)[:n]
    elif kind == "alternating":
        actions = np.where(np.arange(n)[:, None] % 2 == 0, 1.0, -1.0) * np.ones((n, 6))
    else:
        actions = np.array([[draw(finite_or_not) for _ in range(6)] for _ in range(min(n, 40))])
    return actions


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(actions=action_sequences(), start=st.integers(0, 2**31))
def test_any_action_sequence_keeps_limits(robot, config, actions, start):
    rng = np.random.default_rng(start)
    q0 = random_joints(robot, rng, 1, margin_rad=0.0)[0] if start % 2 else robot.q_neutral_rad
    state = P.initial_state(robot, config, q0)
    qs, outs, _ = run_numpy(robot, config, state, actions, P.step_jerk)
    assert limit_violations(robot, config.dt_s, qs) == 0
    for out in outs:
        assert np.all(np.isfinite(out.specific_force_m_s2)) and np.all(np.isfinite(out.omega_rad_s))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), scale=st.sampled_from([0.01, 0.5, 5.0, 1e6]), nan_rate=st.sampled_from([0.0, 0.1]))
def test_any_pose_or_joint_acceleration_keeps_limits(robot, config, seed, scale, nan_rate):
    rng = np.random.default_rng(seed)
    n = 120
    state = P.initial_state(robot, config)
    pos = state.head_pos_m + scale * rng.normal(size=(n, 3))
    rots = [so3.exp_map(w, np) for w in min(scale, 3.0) * rng.normal(size=(n, 3))]
    poses = [(np.where(rng.random(3) < nan_rate, np.nan, p), r) for p, r in zip(pos, rots)]
    qs, _, _ = run_numpy(robot, config, state, poses, lambda r, c, s, x: P.step_pose(r, c, s, *x))
    assert limit_violations(robot, config.dt_s, qs) == 0
    soft = P.follower_stop_deceleration(robot, 0.3)  # the shaped MCA's follower with its own braking into the stops
    qs, _, _ = run_numpy(robot, config, state, poses, lambda r, c, s, x: P.step_pose(r, c, s, *x, stop_deceleration_rad_s2=soft))
    assert limit_violations(robot, config.dt_s, qs) == 0 and np.isfinite(qs).all()
    qdd = scale * rng.normal(size=(n, 6))
    qdd[rng.random((n, 6)) < nan_rate] = np.nan
    qs, _, _ = run_numpy(robot, config, P.initial_state(robot, config), qdd, P.step_joint_acc)
    assert limit_violations(robot, config.dt_s, qs) == 0


def smooth_noise(rng, n, amplitude):
    """Band-limited random signal (n, 6): piecewise-linear between knots 0.3 s apart."""
    knots = rng.uniform(-amplitude, amplitude, (n // 25 + 2, 6))
    t = np.arange(n) / 25
    return np.stack([np.interp(t, np.arange(len(knots)), knots[:, j]) for j in range(6)], axis=1)


def washout_action(config, neutral_pos, state, noise, xp):
    """A stand-in for a trained policy: noise plus linear washout to the neutral pose (poles at -2 rad/s),
    as an action in C. Feedback from the state keeps the platform in its operating region."""
    jerk_w = noise[:3] - (8.0 * (state.head_pos_m - neutral_pos) + 12.0 * state.head_vel_m_s + 6.0 * state.head_acc_m_s2)
    tilt = so3.log_map(state.head_rot, xp)
    ang_acc_w = noise[3:] - (4.0 * tilt + 4.0 * state.head_omega_rad_s)
    rot_t = state.head_rot.T
    return xp.concatenate([rot_t @ jerk_w / config.jerk_scale_m_s3, rot_t @ ang_acc_w / config.ang_acc_scale_rad_s2])


def noise_for(rng, n):
    """Jerk noise up to 1.5 m/s^3, angular acceleration noise up to 0.1 rad/s^2."""
    return np.concatenate([smooth_noise(rng, n, 1.5)[:, :3], smooth_noise(rng, n, 0.1)[:, 3:]], axis=1)


def closed_loop_actions(robot, config, noise):
    """The actions (n, 6) the washout stand-in policy emits along its own NumPy run."""
    state = P.initial_state(robot, config)
    neutral, actions = state.head_pos_m, []
    for x in noise:
        actions.append(washout_action(config, neutral, state, x, np))
        state, _ = P.step_jerk(robot, config, state, actions[-1])
    return np.array(actions)


def test_jax_and_numpy_agree_over_1000_steps_float64(robot, config, rng):
    """One 1000-step action sequence, replayed open loop through both backends."""
    actions = closed_loop_actions(robot, config, noise_for(rng, 1000))
    q_np, outs_np, _ = run_numpy(robot, config, P.initial_state(robot, config), actions, P.step_jerk)
    state = jb.initial_state(robot, config)
    _, (states, outs_jax) = jax.jit(jb.rollout_jerk)(robot, config, state, jnp.asarray(actions))
    assert np.ptp(q_np, axis=0).max() > 0.05  # the platform really moved
    assert np.abs(np.asarray(states.q_rad) - q_np[1:]).max() < 1e-7
    f_np = np.array([o.specific_force_m_s2 for o in outs_np])
    np.testing.assert_allclose(np.asarray(outs_jax.specific_force_m_s2), f_np, atol=1e-5)
    assert limit_violations(robot, config.dt_s, q_np) == 0


def test_vmapped_batch_matches_single_steps(robot, config, rng):
    n = 16
    q0 = random_joints(robot, rng, n, margin_rad=0.2)
    states = jax.vmap(lambda q: jb.initial_state(robot, config, q))(jnp.asarray(q0))
    actions = rng.uniform(-1, 1, (n, 6))
    new_states, outs = jax.jit(jax.vmap(lambda s, a: jb.step_jerk(robot, config, s, a)))(states, jnp.asarray(actions))
    for i in range(n):
        single, out = P.step_jerk(robot, config, P.initial_state(robot, config, q0[i]), actions[i])
        np.testing.assert_allclose(np.asarray(new_states.q_rad[i]), single.q_rad, atol=1e-12)
        np.testing.assert_allclose(np.asarray(outs.specific_force_m_s2[i]), out.specific_force_m_s2, atol=1e-6)


def test_unlimited_steps_reach_the_suggested_pose(robot, config, rng):
    """Wherever the limiter did not intervene, FK of the emitted q is the suggested pose (the IK converged)."""
    from jaxmca import kinematics as K

    state = P.initial_state(robot, config)
    neutral, checked = state.head_pos_m, 0
    for x in noise_for(rng, 1500):
        action = washout_action(config, neutral, state, x, np)
        target_pos, target_rot, _ = P.suggested_pose(config, state, action)
        state, out = P.step_jerk(robot, config, state, action)
        if not out.joint_limited.any():
            err = K.pose_error(target_pos, target_rot, state.head_pos_m, state.head_rot)
            assert np.linalg.norm(err[:3]) < 1e-8 and np.linalg.norm(err[3:]) < 1e-8
            checked += 1
    assert checked > 1000


@pytest.mark.parametrize("iterations", [1, 2])
def test_cached_pseudo_inverse_follows_the_platform(robot, config, rng, iterations):
    """The state's DLS pseudo-inverse (the next IK's first step) is the one at the new q for one IK
    iteration, and the one at the last IK iterate (within one DLS step of q) for more."""
    from jaxmca import kinematics as K

    config = config.replace(ik_iterations=iterations)
    state = P.initial_state(robot, config)
    neutral = state.head_pos_m
    for x in noise_for(rng, 300):
        state, _ = P.step_jerk(robot, config, state, washout_action(config, neutral, state, x, np))
        fresh = K.dls_pseudo_inverse(K.head_pose_and_jacobian(robot, state.q_rad)[2], config.ik_damping)
        if iterations == 1:
            np.testing.assert_allclose(state.ik_pinv, fresh, rtol=0, atol=1e-12)
        else:
            assert np.linalg.norm(state.ik_pinv - fresh) < 0.05 * np.linalg.norm(fresh)
    assert np.linalg.norm(state.q_rad - robot.q_neutral_rad) > 0.01  # the platform moved

