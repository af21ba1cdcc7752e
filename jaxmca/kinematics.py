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
    """Constant parts of the link transforms: ``T_i = cos(theta_i) C_i + sin(theta_i) S_i + K_i``.

    Returns (C, S, K), each (6, 4, 4), from ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``.
    """
    ca, sa = xp.cos(robot.dh_alpha_rad), xp.sin(robot.dh_alpha_rad)
    a, d = robot.dh_a_m, robot.dh_d_m
    zero, one = xp.zeros_like(ca), xp.ones_like(ca)
    cos_part = [one, zero, zero, a, zero, ca, -sa, zero, zero, zero, zero, zero, zero, zero, zero, zero]
    sin_part = [zero, -ca, sa, zero, one, zero, zero, a, zero, zero, zero, zero, zero, zero, zero, zero]
    const_part = [zero, zero, zero, zero, zero, zero, zero, zero, zero, sa, ca, d, zero, zero, zero, one]
    return tuple(xp.stack(rows, axis=-1).reshape((6, 4, 4)) for rows in (cos_part, sin_part, const_part))


def dh6_to_head(robot: Robot, xp):
    """Homogeneous transform (4, 4) of the head frame in DH frame 6: ``Ry(-90 deg) * head``."""
    flange = xp.asarray(FLANGE_IN_DH6_ROT)
    top = xp.concatenate([flange @ robot.head_in_flange_rot, (flange @ robot.head_in_flange_pos_m)[:, None]], axis=1)
    return xp.concatenate([top, xp.asarray([[0.0, 0.0, 0.0, 1.0]])], axis=0)


def kinematic_constants(robot: Robot, xp):
    """(C, S, K) of ``link_coefficients`` and ``dh6_to_head``."""
    return link_coefficients(robot, xp), dh6_to_head(robot, xp)


def _constants(robot: Robot, xp):
    if xp is np:
        return robot.numpy_constants  # computed once per robot
    return kinematic_constants(robot, xp)


def link_transforms(robot: Robot, q, xp=np):
    """DH link transforms ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, shape (..., 6, 4, 4)."""
    (cos_part, sin_part, const_part), _ = _constants(robot, xp)
    theta = robot.joint_sign * q + robot.joint_offset_rad
    return xp.cos(theta)[..., None, None] * cos_part + xp.sin(theta)[..., None, None] * sin_part + const_part


def joint_frames(robot: Robot, q, xp=np):
    """DH frames 1..6 in W (list of six (..., 4, 4)) and the head frame C in W (..., 4, 4)."""
    _, dh6_to_head = _constants(robot, xp)
    links = link_transforms(robot, q, xp)
    frames = [links[..., 0, :, :]]
    for i in range(1, 6):
        frames.append(matmul(frames[-1], links[..., i, :, :], xp))
    return frames, matmul(frames[-1], dh6_to_head, xp)


def flange_pose(robot: Robot, q, xp=np):
    """KUKA flange frame in W: position (..., 3) m and rotation (..., 3, 3) (x out of the flange)."""
    frames, _ = joint_frames(robot, q, xp)
    return frames[-1][..., :3, 3], matmul(frames[-1][..., :3, :3], xp.asarray(FLANGE_IN_DH6_ROT), xp)


def head_pose(robot: Robot, q, xp=np):
    """Head frame C in W: position (..., 3) m and rotation T^W (..., 3, 3).

    The six link transforms are multiplied in pairs first: four product calls (the first a batch of
    three) where the frame-by-frame chain of ``joint_frames`` takes six; under NumPy each call costs.
    """
    _, dh6_to_head = _constants(robot, xp)
    links = link_transforms(robot, q, xp)
    pairs = matmul(links[..., 0::2, :, :], links[..., 1::2, :, :], xp)  # T_01, T_23, T_45
    head = matmul(matmul(pairs[..., 0, :, :], pairs[..., 1, :, :], xp), matmul(pairs[..., 2, :, :], dh6_to_head, xp), xp)
    return head[..., :3, 3], head[..., :3, :3]


def head_pose_and_jacobian(robot: Robot, q, xp=np):
    """Head position (..., 3), rotation (..., 3, 3) and geometric Jacobian (..., 6, 6).

    Jacobian rows: linear velocity of the head point in W (m/s per rad/s), then angular velocity in
    W; columns: joints q_1..q_6. Column i is ``s_i [z_{i-1} x (p_head - p_{i-1}); z_{i-1}]``, analytic
    from the frames, with s_i the joint sign.
    """
    frames, head = joint_frames(robot, q, xp)
    base = _EYE4 if head.ndim == 2 else xp.zeros_like(head) + _EYE4  # frame 0: the base
    parents = stack([base] + frames[:5], -3, xp)  # frames 0..5, (..., 6, 4, 4)
    z_axes = parents[..., :3, 2]
    origins = parents[..., :3, 3]
    head_pos = head[..., :3, 3]
    linear = cross(z_axes, head_pos[..., None, :] - origins, xp)
    columns = robot.joint_sign[:, None] * xp.concatenate([linear, z_axes], axis=-1)  # (..., 6 joints, 6)
    return head_pos, head[..., :3, :3], columns.mT


def pose_error(target_pos, target_rot, pos, rot, xp=np):
    """6-vector (..., 6): position error in W (m), then rotation-vector error in W (rad)."""
    rot_err = log_map(matmul(target_rot, rot.mT, xp), xp)
    return xp.concatenate([target_pos - pos, rot_err], axis=-1)


def dls_pseudo_inverse(jac, damping, xp=np):
    """The damped pseudo-inverse ``J^T (J J^T + damping^2 I)^-1`` (..., 6, 6).

    ``damping`` mixes m and rad (the pose error is not weighted).
    """
    gram = matmul(jac, jac.mT, xp) + (damping * damping) * _EYE6
    return solve_spd(gram, jac, xp).mT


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
