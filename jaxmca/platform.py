"""One 12 ms step of the motion platform model (the constraint model), for numpy and jax.numpy.

Three entry points share the joint limiting, forward kinematics and Euler differentiation:

- ``step_jerk``: the DRL action (jerk and angular acceleration in the cockpit frame C, in [-1, 1]);
- ``step_pose``: a suggested head pose in W (the classical washout baseline);
- ``step_joint_acc``: joint accelerations (the NMPC baseline).

Safety: the emitted joint trajectory never leaves q, qdot, qddot limits (qdot, qddot as Euler
differences of the emitted q). A non-finite input (NaN or inf anywhere in an action, pose or joint
acceleration) is a safe input: every joint brakes towards zero velocity at its acceleration limit
(the platform holds as soon as it has stopped), and the input is recorded in ``StepOutput.input_rejected``.

Frames: W world (robot base, z up, gravity (0, 0, -9.81) m/s^2); C cockpit at the driver's head.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca.arrays import matmul, matvec, sum_squares
from jaxmca.constants import DT_S, GRAVITY_M_S2
from jaxmca.kinematics import dls_pseudo_inverse, head_pose, head_pose_and_jacobian, inverse_kinematics, pose_error
from jaxmca.records import NumberRecord
from jaxmca.robot import Robot
from jaxmca.so3 import euler_zyx, exp_map, log_map

_GRAVITY_W = np.array([0.0, 0.0, -GRAVITY_M_S2])


@dataclasses.dataclass(frozen=True)
class PlatformConfig(NumberRecord):
    """Settings of the platform model other than the robot."""

    record_name = "platform config"

    dt_s: float = DT_S
    jerk_scale_m_s3: float = 20.0
    """Suggested jerk in C per unit action (actions 0..2)."""
    ang_acc_scale_rad_s2: float = 1.0
    """Suggested angular acceleration in C per unit action (actions 3..5)."""
    ik_damping: float = 0.005
    """DLS damping lambda (mixed m / rad: the pose error is unweighted)."""
    ik_iterations: int = dataclasses.field(default=2, metadata={"static": True})
    """DLS steps per platform step (>= 1), each starting where the last ended (the first from q_{t-1})."""

    def __post_init__(self):
        if not isinstance(self.ik_iterations, int) or self.ik_iterations < 1:
            raise ValueError(f"platform config 'ik_iterations': must be an int >= 1, got {self.ik_iterations!r}")


@dataclasses.dataclass(frozen=True)
class PlatformState:
    """The platform after a step: joints, and the head frame C in W with its Euler derivatives."""

    q_rad: np.ndarray  # (..., 6)
    qd_rad_s: np.ndarray  # (..., 6)
    qdd_rad_s2: np.ndarray  # (..., 6)
    head_pos_m: np.ndarray  # (..., 3) r^W
    head_vel_m_s: np.ndarray  # (..., 3) v^W
    head_acc_m_s2: np.ndarray  # (..., 3) a^W
    head_rot: np.ndarray  # (..., 3, 3) T^W, C to W
    head_omega_rad_s: np.ndarray  # (..., 3) omega^W
    ik_pinv: np.ndarray  # (..., 6, 6) DLS pseudo-inverse at q or at the last IK iterate (next IK's first step)

    def replace(self, **changes) -> "PlatformState":
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class StepOutput:
    """What the driver feels after a step, and what the limiter did."""

    specific_force_m_s2: np.ndarray  # (..., 3) f^C = T^T (a^W - g^W)
    omega_rad_s: np.ndarray  # (..., 3) omega^C
    euler_rad: np.ndarray  # (..., 3) roll, pitch, yaw of T^W (Rz Ry Rx)
    joint_limited: np.ndarray  # (..., 6) bool: the limiter changed this joint's velocity
    input_rejected: np.ndarray  # (...) bool: the input was not finite; the platform brakes


def initial_state(robot: Robot, config: PlatformConfig, q_rad=None, xp=np) -> PlatformState:
    """The platform at rest at ``q_rad`` (default: the robot's neutral pose)."""
    q = xp.asarray(robot.q_neutral_rad if q_rad is None else q_rad)
    pos, rot, jac = head_pose_and_jacobian(robot, q, xp)
    zeros6, zeros3 = xp.zeros_like(q), xp.zeros_like(pos)
    return PlatformState(q, zeros6, zeros6, pos, zeros3, zeros3, rot, zeros3, dls_pseudo_inverse(jac, config.ik_damping, xp))


def specific_force(head_rot, head_acc_m_s2, xp=np):
    """f^C = T^T (a^W - g^W) in m/s^2: (0, 0, +9.81) at rest with C upright."""
    return matvec(head_rot.mT, head_acc_m_s2 - _GRAVITY_W, xp)


_BOTH_WAYS = np.concatenate([np.eye(6), -np.eye(6)], axis=1)  # x @ _BOTH_WAYS = (x, -x), (..., 12)


def limit_constants(robot: Robot, xp):
    """The joint limits for both directions at once, each (12,): upper bounds on (q, -q) in rad, on
    (qd, -qd) in rad/s, and qdd_max twice in rad/s^2."""
    lim = robot.limits
    qdd_max = xp.concatenate([lim.qdd_max_rad_s2, lim.qdd_max_rad_s2])
    return xp.concatenate([lim.q_max_rad, -lim.q_min_rad]), xp.concatenate([lim.qd_max_rad_s, lim.qd_max_rad_s]), qdd_max


def _limit_constants(robot: Robot, xp):
    return robot.constants(limit_constants, xp)


def limit_joint_velocity(robot: Robot, dt_s, q_prev, qd_prev, qd_wanted, xp=np):
    """The velocity for this step, closest to ``qd_wanted``, that keeps every joint limit.

    Per joint, in the spec's order, with h = dt_s and A = qdd_max: acceleration
    (|qd - qd_prev| <= A h), velocity (|qd| <= qd_max), position and braking distance: after
    ``q = q_prev + qd h`` the joint must still stop before its limit at deceleration A, i.e.
    ``qd h + qd^2 / (2 A) <= q_max - q_prev`` (the continuous bound, which covers the discrete one),
    so ``qd <= -A h + sqrt((A h)^2 + 2 A (q_max - q_prev))``; likewise towards q_min. If the previous
    step kept these rules the bounds never cross (so the clamp is always feasible). The result is
    within the bounds whatever ``qd_wanted`` holds (NaN gives the lower bound); the platform steps
    pass finite values only, replacing a non-finite input by zero (braking) before calling this.

    Both directions are bounded at once, as upper bounds on (qd, -qd) (12 entries, see ``limit_constants``).
    """
    q_bound, qd_bound, qdd_bound = _limit_constants(robot, xp)
    acc_step = qdd_bound * dt_s
    room = q_bound - matmul(q_prev, _BOTH_WAYS, xp)  # (q_max - q_prev, q_prev - q_min) >= 0 after a kept step
    # The largest speed towards each limit from which the joint can still stop before it.
    brake = xp.sqrt(acc_step * acc_step + 2.0 * qdd_bound * xp.maximum(room, 0.0)) - acc_step
    bound = xp.minimum(xp.minimum(matmul(qd_prev, _BOTH_WAYS, xp) + acc_step, qd_bound), brake)
    return xp.fmin(xp.fmax(qd_wanted, -bound[..., 6:]), bound[..., :6])  # fmin/fmax: a NaN gives the lower bound


def limited_joint_step(robot: Robot, dt_s, q_prev, qd_prev, qd_wanted, xp=np):
    """The joints after one step towards ``qd_wanted`` (rad/s) from ``q_prev`` moving at ``qd_prev``:
    the velocity limited by ``limit_joint_velocity``, integrated, clamped to the range (against
    rounding). Returns q (rad), the emitted velocity ``(q - q_prev) / dt_s`` (the next step's
    ``qd_prev``) and the limited velocity."""
    qd = limit_joint_velocity(robot, dt_s, q_prev, qd_prev, qd_wanted, xp)
    q = xp.minimum(xp.maximum(q_prev + qd * dt_s, robot.limits.q_min_rad), robot.limits.q_max_rad)
    return q, (q - q_prev) / dt_s, qd


def _advance(robot: Robot, config: PlatformConfig, state: PlatformState, qd_wanted, input_ok, ik_pinv, xp):
    """Limit, integrate the joints, run FK and Euler-differentiate: the shared end of every step.

    ``ik_pinv``: the DLS pseudo-inverse the IK's last step used (kept for the next step's first IK
    step; it is within one IK iteration of the new q); None computes it at the new q.
    """
    dt = config.dt_s
    input_ok = xp.logical_and(input_ok, _all_finite(qd_wanted, xp, -1))
    qd_wanted = xp.where(input_ok[..., None], qd_wanted, 0.0)
    q, qd_emitted, qd = limited_joint_step(robot, dt, state.q_rad, state.qd_rad_s, qd_wanted, xp)
    if ik_pinv is None:
        pos, rot, jac = head_pose_and_jacobian(robot, q, xp)
        ik_pinv = dls_pseudo_inverse(jac, config.ik_damping, xp)
    else:
        pos, rot = head_pose(robot, q, xp)
    vel = (pos - state.head_pos_m) / dt
    acc = (vel - state.head_vel_m_s) / dt
    omega_c = log_map(matmul(state.head_rot.mT, rot, xp), xp) / dt
    new_state = PlatformState(
        q_rad=q,
        qd_rad_s=qd_emitted,
        qdd_rad_s2=(qd_emitted - state.qd_rad_s) / dt,
        head_pos_m=pos,
        head_vel_m_s=vel,
        head_acc_m_s2=acc,
        head_rot=rot,
        head_omega_rad_s=matvec(rot, omega_c, xp),
        ik_pinv=ik_pinv,
    )
    output = StepOutput(
        specific_force_m_s2=specific_force(rot, acc, xp),
        omega_rad_s=omega_c,
        euler_rad=euler_zyx(rot, xp),
        joint_limited=qd != qd_wanted,  # the clamp returns qd_wanted itself when within bounds
        input_rejected=xp.logical_not(input_ok),
    )
    return new_state, output


def _all_finite(x, xp, axes):
    return xp.isfinite(x).all(axis=axes)


def _ik_velocity(robot: Robot, config: PlatformConfig, state: PlatformState, target_pos, target_rot, first_error, xp):
    """Joint velocity that reaches the target in one step (DLS IK from q_{t-1}), and the last DLS
    pseudo-inverse the IK computed (None with one iteration: then ``_advance`` computes it at the new q,
    so the cached one never goes stale). The first DLS step uses the state's pseudo-inverse and
    ``first_error``, the pose error at q_{t-1}; the others evaluate FK and Jacobian afresh."""
    q_ik, pinv = inverse_kinematics(
        robot,
        state.q_rad,
        target_pos,
        target_rot,
        config.ik_iterations,
        config.ik_damping,
        xp,
        start=(state.ik_pinv, first_error),
    )
    return (q_ik - state.q_rad) / config.dt_s, pinv


def suggested_pose(config: PlatformConfig, state: PlatformState, action, xp=np):
    """Integrate a (finite) action in [-1, 1]^6 once: the suggested head position (..., 3) and
    rotation (..., 3, 3) in W, and the 6-vector from the current head pose to it (position change in
    W, then rotation vector in W: the IK's pose error at q_{t-1})."""
    dt = config.dt_s
    rates_w = matmul(action.reshape(action.shape[:-1] + (2, 3)), state.head_rot.mT, xp)  # jerk, angular acc. in W per unit
    acc = state.head_acc_m_s2 + rates_w[..., 0, :] * (config.jerk_scale_m_s3 * dt)
    vel = state.head_vel_m_s + acc * dt
    pos = state.head_pos_m + vel * dt
    rotation_step = state.head_omega_rad_s * dt + rates_w[..., 1, :] * (config.ang_acc_scale_rad_s2 * dt * dt)
    # T_{t-1} comes from FK every step, so no drift accumulates and no re-orthonormalisation is needed.
    rot = matmul(exp_map(rotation_step, xp), state.head_rot, xp)
    return pos, rot, xp.concatenate([vel * dt, rotation_step], axis=-1)


def action_for_rates(config: PlatformConfig, state: PlatformState, head_acc_m_s2, head_omega_rad_s, xp=np):
    """The action (..., 6), not clipped to [-1, 1], whose ``suggested_pose`` from ``state`` moves the head
    with the acceleration (..., 3) m/s^2 and the angular velocity (..., 3) rad/s given (both in W): the
    jerk and angular acceleration in C that reach them in one step. It turns another controller's next
    motion (the NMPC's, ``step_joint_acc``) into the DRL action that asks for it; position and velocity
    errors are left to that controller's next plan (matching the pose itself would ask for jerks that
    grow with the cube of the step rate)."""
    dt = config.dt_s
    jerk_w = (head_acc_m_s2 - state.head_acc_m_s2) / (config.jerk_scale_m_s3 * dt)
    ang_acc_w = (head_omega_rad_s - state.head_omega_rad_s) / (config.ang_acc_scale_rad_s2 * dt)
    rates_c = matmul(xp.concatenate([jerk_w[..., None, :], ang_acc_w[..., None, :]], axis=-2), state.head_rot, xp)  # rows: T^T x
    return rates_c.reshape(jerk_w.shape[:-1] + (6,))


def step_jerk(robot: Robot, config: PlatformConfig, state: PlatformState, action, xp=np):
    """One step from a DRL action (..., 6) in [-1, 1]: jerk (0..2) and angular acceleration (3..5) in C."""
    input_ok = _all_finite(action, xp, -1)
    action = xp.fmin(xp.fmax(action, -1.0), 1.0)  # finite (NaN -> -1); a rejected input brakes in _advance
    target_pos, target_rot, displacement = suggested_pose(config, state, action, xp)
    qd_wanted, pinv = _ik_velocity(robot, config, state, target_pos, target_rot, displacement, xp)
    return _advance(robot, config, state, qd_wanted, input_ok, pinv, xp)


def step_pose(robot: Robot, config: PlatformConfig, state: PlatformState, head_pos_m, head_rot, head_vel_m_s=None,
              head_omega_rad_s=None, xp=np, joint_weights=None, task_weights=None, stop_deceleration_rad_s2=None):
    """One step towards a suggested head pose in W: position (..., 3) m, rotation (..., 3, 3), and
    optionally the pose's own velocity (..., 3) m/s and angular velocity (..., 3) rad/s in W (default:
    a target at rest).

    The follower is braking-aware towards its target, as the limiter is towards the joint limits: the
    IK gives each joint's distance to the target, the target's twist (through the DLS pseudo-inverse)
    its speed, and each joint closes the remaining distance no faster than it can still stop from at
    its own deceleration (``approach_velocity``). A target the joints cannot follow is approached
    without overshoot; an unreachable one ends at rest in the pose the IK converges to.

    ``joint_weights`` (6,), optional: the IK's joint weighting (``dls_pseudo_inverse``; ``follower_joint_weights``).
    ``task_weights`` (6,), optional: the IK's weights on the pose error's position (m) and rotation (rad) entries
    (``follower_task_weights``), which decide what the follower gives up where the joints cannot reach the pose.
    ``stop_deceleration_rad_s2`` (6,), optional: the follower's own braking towards the joints' position limits
    (``soft_stop_velocity``; ``follower_stop_deceleration``), gentler than the limiter's at ``qdd_max``.
    """
    input_ok = xp.logical_and(_all_finite(head_pos_m, xp, -1), _all_finite(head_rot, xp, (-2, -1)))
    target_pos = xp.where(input_ok[..., None], head_pos_m, state.head_pos_m)
    target_rot = xp.where(input_ok[..., None, None], head_rot, state.head_rot)
    qd_one_step, free_pinv = _pose_ik_velocity(robot, config, state, target_pos, target_rot, xp, joint_weights, task_weights)
    qd_target = xp.zeros_like(qd_one_step)
    if head_vel_m_s is not None or head_omega_rad_s is not None:
        zeros = xp.zeros_like(target_pos)
        twist = xp.concatenate([zeros if head_vel_m_s is None else head_vel_m_s, zeros if head_omega_rad_s is None else head_omega_rad_s], axis=-1)
        twist_ok = _all_finite(twist, xp, -1)
        input_ok = xp.logical_and(input_ok, twist_ok)
        qd_target = matvec(free_pinv, xp.where(twist_ok[..., None], twist, 0.0), xp)
    qd_wanted = approach_velocity(robot, config.dt_s, state.qd_rad_s, qd_one_step, qd_target, xp)
    if stop_deceleration_rad_s2 is not None:
        qd_wanted = soft_stop_velocity(robot, config.dt_s, state.q_rad, qd_wanted, stop_deceleration_rad_s2, xp)
    return _advance(robot, config, state, qd_wanted, input_ok, None, xp)


def _pose_ik_velocity(robot: Robot, config: PlatformConfig, state: PlatformState, target_pos, target_rot, xp, joint_weights=None,
                      task_weights=None):
    """The joint velocity that would reach a (possibly far or unreachable) head pose in one step.

    ``ik_iterations`` Levenberg-Marquardt steps from q_{t-1}, damped by ``lambda^2 = ik_damping^2 + |e|^2``
    (Sugihara 2011), and the last step's pseudo-inverse (of the joints not at a limit; it maps the
    target's twist to the joints' feed-forward, damped like the step). Near the target this is the DLS step; far from it, and at the edge of the
    workspace, the step shrinks instead of swinging the arm through near-singular configurations.
    Each step knows the joint ranges (one active-set pass): joints the step would carry past a limit
    go to that limit, and the others are solved again for the error that remains. So an unreachable
    target pulls the head to the nearest pose the iteration converges to, not into a joint stop
    while the other joints wander. ``task_weights`` (6,): the least squares of the weighted pose error ``S e``
    (``weighted_task``), so that where the free joints cannot reach the pose, a heavier entry keeps closer to its
    target; the returned pseudo-inverse is ``pinv(S J) S``, which still maps an unweighted twist.
    """
    lim = robot.limits
    q = state.q_rad
    for _ in range(config.ik_iterations):
        pos, rot, jac = head_pose_and_jacobian(robot, q, xp)
        err = pose_error(target_pos, target_rot, pos, rot, xp)
        if task_weights is not None:
            task = weighted_task(task_weights, rot, xp)
            err, jac = matvec(task, err, xp), matmul(task, jac, xp)
        damping = xp.sqrt(config.ik_damping * config.ik_damping + sum_squares(err, xp))[..., None]  # (..., 1, 1)
        step = matvec(dls_pseudo_inverse(jac, damping, xp, joint_weights), err, xp)
        reached = q + step
        blocked = xp.logical_or(reached > lim.q_max_rad, reached < lim.q_min_rad)
        to_limit = xp.where(blocked, xp.minimum(xp.maximum(reached, lim.q_min_rad), lim.q_max_rad) - q, 0.0)
        free_jac = xp.where(blocked[..., None, :], 0.0, jac)  # the blocked joints' columns removed
        free_pinv = dls_pseudo_inverse(free_jac, damping, xp, joint_weights)
        q = q + to_limit + matvec(free_pinv, err - matvec(jac, to_limit, xp), xp)
    return (q - state.q_rad) / config.dt_s, free_pinv if task_weights is None else matmul(free_pinv, task, xp)


def weighted_task(task_weights, head_rot, xp=np):
    """The IK's task weighting S (..., 6, 6) of ``task_weights`` (6,): the position error (m, W) times the first three,
    the rotation error (rad, W) times the last three about the cockpit's own axes (roll, pitch, yaw: ``T diag(w)
    T^T``, T the head's rotation ``head_rot``), so that a weight on the pitch stays on the pitch however the cockpit is
    turned. Three equal rotation weights are that weight times the identity."""
    rotation = matmul(head_rot * task_weights[3:], head_rot.mT, xp)  # T diag(w) T^T
    zeros = xp.zeros_like(rotation)
    position = xp.broadcast_to(xp.asarray(np.diag(task_weights[:3])), rotation.shape)
    return xp.concatenate([xp.concatenate([position, zeros], axis=-1), xp.concatenate([zeros, rotation], axis=-1)], axis=-2)


def follower_joint_weights(robot: Robot, power: float) -> np.ndarray | None:
    """The pose follower's IK weights (6,) ``(qdd_max / max(qdd_max)) ** power``: the joints slowest to change their
    speed (the KR 500's A4, 0.56 rad/s^2) move least where the damped IK has a choice, so the follower does not
    wait on them while the others coast (``benchmarks/follower_lag.py --trace``). None for ``power`` 0: unweighted."""
    if not power:
        return None
    a = np.asarray(robot.limits.qdd_max_rad_s2, dtype=float)
    return (a / a.max()) ** power


def soft_stop_velocity(robot: Robot, dt_s, q_prev, qd_wanted, deceleration_rad_s2, xp=np):
    """``qd_wanted`` (..., 6) rad/s capped so that each joint, from ``q_prev``, could still stop before its position
    limits at ``deceleration_rad_s2`` (6,) after this step: the limiter's braking-distance rule at that deceleration
    (``qd <= -a h + sqrt((a h)^2 + 2 a room)``, h = ``dt_s``, ``limit_joint_velocity``). The limiter
    (``limit_joint_velocity``) then keeps its own rules, so a joint already faster than the cap brakes at its
    ``qdd_max``, and one slower brakes at ``deceleration_rad_s2`` from there on: where the washout's pose runs a joint
    into its stop (A5 at +50 deg), the joint slows over a longer way instead of stopping at ``qdd_max`` at the last
    moment, a jolt the driver feels (3 m/s^2 of f_x and f_z in one bank lane change, ``docs/platform.md``). A NaN in
    ``qd_wanted`` stays NaN, so that ``_advance`` still brakes on it."""
    lim = robot.limits
    acc_step = deceleration_rad_s2 * dt_s
    up = xp.sqrt(acc_step * acc_step + 2.0 * deceleration_rad_s2 * xp.maximum(lim.q_max_rad - q_prev, 0.0)) - acc_step
    down = xp.sqrt(acc_step * acc_step + 2.0 * deceleration_rad_s2 * xp.maximum(q_prev - lim.q_min_rad, 0.0)) - acc_step
    return xp.minimum(xp.maximum(qd_wanted, -down), up)  # NaN-propagating, unlike the limiter's fmin / fmax


def follower_stop_deceleration(robot: Robot, fraction: float) -> np.ndarray | None:
    """The follower's braking towards the position limits (6,) rad/s^2, ``fraction`` of each joint's ``qdd_max``
    (``soft_stop_velocity``); None for ``fraction`` 0 or 1: the limiter's braking at ``qdd_max`` alone."""
    if fraction in (0.0, 1.0):
        return None
    return fraction * np.asarray(robot.limits.qdd_max_rad_s2, dtype=float)


def follower_task_weights(rotation_weight_m_per_rad: float, pitch_weight_m_per_rad: float = 0.0) -> np.ndarray | None:
    """The pose follower's IK weights on the pose error (6,): 1 on the position (m), ``rotation_weight_m_per_rad`` on
    the cockpit's roll and yaw and ``pitch_weight_m_per_rad`` on its pitch (0: the rotation weight), so that 1 rad of
    orientation error costs as much as that many metres of head position where the joints cannot reach both (A5's
    stop against the nose-down pitch of a braking, ``docs/platform.md``); a driver feels the tilt (gravity), not
    where the head is. None for 1 on all three: the error unweighted."""
    pitch = pitch_weight_m_per_rad or rotation_weight_m_per_rad
    if rotation_weight_m_per_rad == 1.0 and pitch == 1.0:
        return None
    return np.array([1.0, 1.0, 1.0, float(rotation_weight_m_per_rad), float(pitch), float(rotation_weight_m_per_rad)])


def closing_velocity(qd_max_rad_s, qdd_max_rad_s2, dt_s, qd_one_step, qd_target, xp=np):
    """``approach_velocity``'s wanted velocity (..., 6), before its acceleration limit: ``qd_target + s * closing``
    with the one scale ``s`` at which every joint keeps its top speed (``qd_max_rad_s``) and its braking rule
    towards the target at its deceleration (``qdd_max_rad_s2``)."""
    acc_step = qdd_max_rad_s2 * dt_s
    closing = qd_one_step - qd_target
    magnitude = xp.abs(closing)
    cap = xp.sqrt(acc_step * acc_step + 2.0 * qdd_max_rad_s2 * magnitude * dt_s) - acc_step
    room = xp.minimum(cap, qd_max_rad_s - xp.where(closing < 0.0, -qd_target, qd_target))
    scale = xp.min(xp.where(magnitude > 1e-12, room / xp.maximum(magnitude, 1e-12), 1.0), axis=-1, keepdims=True)
    return qd_target + xp.clip(scale, 0.0, 1.0) * closing


def approach_velocity(robot: Robot, dt_s, qd_prev, qd_one_step, qd_target, xp=np):
    """The joint velocity (..., 6) towards a target that is ``qd_one_step * dt_s`` away at the end of
    this step and moves at ``qd_target`` (rad/s), from joints moving at ``qd_prev``.

    Synchronised, so that the head keeps to the IK's path instead of each joint running its own
    bang-bang profile: the wanted velocity is ``qd_target + s * closing`` (``closing = qd_one_step -
    qd_target``) with one scale ``s`` in [0, 1], the largest at which every joint stays within its top
    speed and closes its remaining distance d no faster than it can still stop at its deceleration A,
    ``|s closing| <= sqrt((A h)^2 + 2 A d) - A h`` (the limiter's braking rule with the target as the
    limit); the change from ``qd_prev`` is then scaled as one vector to the joints' acceleration
    limits. Following a target it keeps up with, this is ``qd_one_step``: the target in one step.
    """
    _, qd_bound, qdd_bound = _limit_constants(robot, xp)
    acc_step = qdd_bound[..., :6] * dt_s
    change = closing_velocity(qd_bound[..., :6], qdd_bound[..., :6], dt_s, qd_one_step, qd_target, xp) - qd_prev
    size = xp.abs(change)
    acc_scale = xp.min(xp.where(size > acc_step, acc_step / xp.maximum(size, 1e-12), 1.0), axis=-1, keepdims=True)
    return qd_prev + acc_scale * change


def step_joint_acc(robot: Robot, config: PlatformConfig, state: PlatformState, qdd_rad_s2, xp=np):
    """One step from suggested joint accelerations (..., 6) in rad/s^2."""
    input_ok = _all_finite(qdd_rad_s2, xp, -1)
    qd_wanted = state.qd_rad_s + xp.where(input_ok[..., None], qdd_rad_s2, 0.0) * config.dt_s
    return _advance(robot, config, state, qd_wanted, input_ok, None, xp)
