"""Forward kinematics, head Jacobian, pose error and damped-least-squares IK of a DH robot.

Array code: every function takes the array module ``xp`` (``numpy`` for deployment, ``jax.numpy``
for training) and works on a single joint vector q (6,) or on any batch (..., 6). Frames: base
frame W; DH frames 0..6; head (cockpit) frame C. Positions in m, angles in rad.
"""

from __future__ import annotations

import numpy as np

from jaxmca.arrays import matmul, matvec, solve_spd, stack
from jaxmca.robot import FLANGE_IN_DH6_ROT, Robot
from jaxmca.so3 import cross, log_map

_EYE4, _EYE6 = np.eye(4), np.eye(6)


def link_coefficients(robot: Robot, xp):
    """The link transforms as linear functions of (sin theta_i, cos theta_i): ``T_i.flat = (sin, cos)
    @ SC_i + K_i``, from ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``. The sixth link carries the head: it is
    DH frame 6 in frame 5 times ``dh6_to_head``, so the chain of the six ends at the head frame C.

    Returns SC (6, 2, 16) and K (6, 16).
    """
    ca, sa = xp.cos(robot.dh_alpha_rad), xp.sin(robot.dh_alpha_rad)
    a, d = robot.dh_a_m, robot.dh_d_m
    zero, one = xp.zeros_like(ca), xp.ones_like(ca)
    cos_part = [one, zero, zero, a, zero, ca, -sa, zero, zero, zero, zero, zero, zero, zero, zero, zero]
    sin_part = [zero, -ca, sa, zero, one, zero, zero, a, zero, zero, zero, zero, zero, zero, zero, zero]
    const_part = [zero, zero, zero, zero, zero, zero, zero, zero, zero, sa, ca, d, zero, zero, zero, one]
    to_head = dh6_to_head(robot, xp)  # the link transform is linear in its parts: fold into all three of link 6
    sin_m, cos_m, const_m = (
        xp.concatenate([m[:5], (m[5] @ to_head)[None]]).reshape((6, 16))
        for m in (xp.stack(rows, axis=-1).reshape((6, 4, 4)) for rows in (sin_part, cos_part, const_part))
    )
    return xp.stack([sin_m, cos_m], axis=1), const_m


def dh6_to_head(robot: Robot, xp):
    """Homogeneous transform (4, 4) of the head frame in DH frame 6: ``Ry(-90 deg) * head``."""
    flange = xp.asarray(FLANGE_IN_DH6_ROT)
    top = xp.concatenate([flange @ robot.head_in_flange_rot, (flange @ robot.head_in_flange_pos_m)[:, None]], axis=1)
    return xp.concatenate([top, xp.asarray([[0.0, 0.0, 0.0, 1.0]])], axis=0)


def joint_angle_map(robot: Robot, xp):
    """(M (6, 12), b (12,)) with ``q @ M + b = (theta_1, theta_1 + pi/2, ..., theta_6, theta_6 + pi/2)``,
    ``theta_i = s_i q_i + offset_i``: one ``sin`` of it gives every sine and cosine (``cos theta =
    sin(theta + pi/2)`` to within rounding of the sum, 1e-16)."""
    angle_map = xp.repeat(xp.eye(6) * robot.joint_sign, 2, axis=1)
    offsets = xp.repeat(robot.joint_offset_rad, 2) + xp.tile(xp.asarray([0.0, np.pi / 2]), 6)
    return angle_map, offsets


def kinematic_constants(robot: Robot, xp):
    """((SC, K) of ``link_coefficients``, (M, b) of ``joint_angle_map``)."""
    return link_coefficients(robot, xp), joint_angle_map(robot, xp)


def _constants(robot: Robot, xp):
    return robot.constants(kinematic_constants, xp)


def link_transforms(robot: Robot, q, xp=np):
    """Link transforms (..., 6, 4, 4): ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, the sixth
    followed by ``dh6_to_head`` (DH frame 5 to the head frame C)."""
    (sin_cos_part, const_part), (angle_map, offsets) = _constants(robot, xp)
    sin_cos = xp.sin(matmul(q, angle_map, xp) + offsets).reshape(q.shape[:-1] + (6, 1, 2))
    return (matmul(sin_cos, sin_cos_part, xp)[..., 0, :] + const_part).reshape(q.shape[:-1] + (6, 4, 4))


def joint_frames(robot: Robot, q, xp=np):
    """DH frames 1..5 in W (list of five (..., 4, 4)) and the head frame C in W (..., 4, 4)."""
    links = link_transforms(robot, q, xp)
    frames = [links[..., 0, :, :]]
    for i in range(1, 5):
        frames.append(matmul(frames[-1], links[..., i, :, :], xp))
    return frames, matmul(frames[-1], links[..., 5, :, :], xp)


def flange_pose(robot: Robot, q, xp=np):
    """KUKA flange frame in W: position (..., 3) m and rotation (..., 3, 3) (x out of the flange):
    the head frame of the robot with the head at the flange."""
    return head_pose(robot.replace(head_in_flange_pos_m=np.zeros(3), head_in_flange_rot=np.eye(3)), q, xp)


def head_pose(robot: Robot, q, xp=np):
    """Head frame C in W: position (..., 3) m and rotation T^W (..., 3, 3).

    The six link transforms are multiplied in pairs first: three product calls (the first a batch of
    three) where the frame-by-frame chain of ``joint_frames`` takes five; under NumPy each call costs.
    """
    links = link_transforms(robot, q, xp)
    pairs = matmul(links[..., 0::2, :, :], links[..., 1::2, :, :], xp)  # T_01, T_23, T_45 (to the head)
    head = matmul(matmul(pairs[..., 0, :, :], pairs[..., 1, :, :], xp), pairs[..., 2, :, :], xp)
    return head[..., :3, 3], head[..., :3, :3]


def head_pose_and_jacobian(robot: Robot, q, xp=np):
    """Head position (..., 3), rotation (..., 3, 3) and geometric Jacobian (..., 6, 6).

    Jacobian rows: linear velocity of the head point in W (m/s per rad/s), then angular velocity in
    W; columns: joints q_1..q_6. Column i is ``[w_i x (p_head - p_{i-1}); w_i]`` with ``w_i = s_i z_{i-1}``,
    analytic from the frames, with s_i the joint sign.
    """
    frames, head = joint_frames(robot, q, xp)
    base = _EYE4 if head.ndim == 2 else xp.zeros_like(head) + _EYE4  # frame 0: the base
    parents = stack([base] + frames, -3, xp)  # frames 0..5, (..., 6, 4, 4)
    axes = robot.joint_sign[:, None] * parents[..., :3, 2]  # joint rotation axes in W
    head_pos = head[..., :3, 3]
    linear = cross(axes, head_pos[..., None, :] - parents[..., :3, 3], xp)
    return head_pos, head[..., :3, :3], xp.concatenate([linear, axes], axis=-1).mT


def pose_error(target_pos, target_rot, pos, rot, xp=np):
    """6-vector (..., 6): position error in W (m), then rotation-vector error in W (rad)."""
    rot_err = log_map(matmul(target_rot, rot.mT, xp), xp)
    return xp.concatenate([target_pos - pos, rot_err], axis=-1)


def dls_pseudo_inverse(jac, damping, xp=np, joint_weights=None):
    """The damped pseudo-inverse ``J^T (J J^T + damping^2 I)^-1`` (..., 6, 6).

    ``damping`` mixes m and rad (the pose error is not weighted). ``joint_weights`` (6,), optional: the
    weighted one ``W J^T (J W J^T + damping^2 I)^-1``, W = diag(joint_weights), the least-squares step that
    pays ``sum(dq_j^2 / w_j)``: where the damping acts (far targets, near-singular directions) a joint with a
    small weight moves less and the others take its share.
    """
    weighted = jac if joint_weights is None else jac * xp.asarray(joint_weights)
    gram = matmul(weighted, jac.mT, xp) + (damping * damping) * _EYE6
    return solve_spd(gram, weighted, xp).mT


def inverse_kinematics(
    robot: Robot, q_start, target_pos, target_rot, iterations: int, damping, xp=np, start=None
):
    """``iterations`` damped-least-squares steps ``q += J^+ e`` from ``q_start`` towards the target
    head pose (a fixed count: the loop unrolls under jit).

    ``start``: optionally (J^+, pose error) at ``q_start`` for the first step, when the caller has
    them already. Returns the final q and the last pseudo-inverse computed here (None if none was:
    one iteration from a given ``start``).
    """
    q, computed = q_start, None
    for i in range(iterations):
        if i == 0 and start is not None:
            pinv, err = start
        else:
            pos, rot, jac = head_pose_and_jacobian(robot, q, xp)
            pinv = computed = dls_pseudo_inverse(jac, damping, xp)
            err = pose_error(target_pos, target_rot, pos, rot, xp)
        q = q + matvec(pinv, err, xp)
    return q, computed


MIRROR_W = np.diag([1.0, -1.0, 1.0])
"""The left-right mirror of W (y -> -y): the plane x-z of the base frame."""


def mirror_joint_signs(robot: Robot, samples: int = 8, atol: float = 1e-9):
    """The joint signs s (6,) of +-1 for which the robot is its own mirror image in W's x-z plane about
    its neutral pose: ``head_pose(q0 + s * dq)`` is ``head_pose(q0 + dq)`` mirrored (position S p,
    rotation S R S) for every dq, and the joint limits map onto themselves; None if no signs do (an
    arm whose neutral pose leans sideways). Found from the kinematics (NumPy), checked on ``samples``
    random dq of 0.3 rad std."""
    q0, limits = robot.q_neutral_rad, robot.limits
    dq = np.random.default_rng(0).normal(0.0, 0.3, (samples, 6))
    pos, rot = head_pose(robot, q0 + dq)
    for code in range(64):
        signs = np.array([-1.0 if code >> i & 1 else 1.0 for i in range(6)])
        mirrored_pos, mirrored_rot = head_pose(robot, q0 + signs * dq)
        low, high = signs * (limits.q_min_rad - q0), signs * (limits.q_max_rad - q0)
        if (np.allclose(mirrored_pos, pos @ MIRROR_W, atol=atol) and np.allclose(mirrored_rot, MIRROR_W @ rot @ MIRROR_W, atol=atol)
                and np.allclose(np.minimum(low, high), limits.q_min_rad - q0) and np.allclose(np.maximum(low, high), limits.q_max_rad - q0)):
            return signs
    return None
