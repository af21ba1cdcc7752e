"""Rotation helpers (array code for ``numpy`` and ``jax.numpy``): exp/log maps, Euler angles.

Rotation matrices map frame-local coordinates to the parent frame (``v_parent = R v_local``).
Rotation vectors are axis * angle in rad.
"""

from __future__ import annotations

import numpy as np

from jaxmca.arrays import matmul, stack, sum_squares

_EYE3 = np.eye(3)
_TINY = 1e-12  # floors an angle (rad) before dividing by it: theta^2 stays a normal float32

# The Levi-Civita symbol as small constant matrices, so that cross products, [w]x and vee() are
# one matrix product each (a few NumPy calls; one GEMM under XLA).
_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_j, _i, _k] = 1.0, -1.0
_OUTER_TO_CROSS = _LEVI_CIVITA.transpose(1, 2, 0).reshape(9, 3)  # (a b^T).flat @ this = a x b
_VEC_TO_SKEW = -_LEVI_CIVITA.transpose(2, 0, 1).reshape(3, 9)  # w @ this = [w]x.flat
# rot.flat @ this + offset = (vee(rot - rot^T) / 2, (trace(rot) - 1) / 2) = (sin(theta) axis, cos(theta)).
_FLAT_TO_SIN_AXIS_COS = 0.5 * np.concatenate([-_OUTER_TO_CROSS, np.eye(3).reshape(9, 1)], axis=1)
_SIN_AXIS_COS_OFFSET = np.array([0.0, 0.0, 0.0, -0.5])


def skew(w, xp):
    """The cross-product matrix [w]x of w (..., 3), shape (..., 3, 3)."""
    return matmul(w, _VEC_TO_SKEW, xp).reshape(w.shape[:-1] + (3, 3))


def cross(a, b, xp):
    """a x b over the last axis (..., 3)."""
    outer = (a[..., :, None] * b[..., None, :]).reshape(a.shape[:-1] + (9,))
    return matmul(outer, _OUTER_TO_CROSS, xp)


def exp_map(w, xp):
    """Rodrigues' formula: the rotation matrix of rotation vector w (..., 3).

    ``R = I + (sin(theta) / theta) [w]x + ((1 - cos(theta)) / theta^2) [w]x^2``. No small-angle
    branch is needed: the last term is O(theta^2), so its rounding for tiny theta is negligible, and
    theta = 0 gives exactly the identity.
    """
    theta_sq = xp.maximum(sum_squares(w, xp), _TINY * _TINY)[..., None]
    theta = xp.sqrt(theta_sq)
    k = skew(w, xp)
    return _EYE3 + (xp.sin(theta) / theta) * k + ((1.0 - xp.cos(theta)) / theta_sq) * matmul(k, k, xp)


def log_map(rot, xp):
    """The rotation vector (..., 3) of a rotation matrix, accurate for angles well below pi."""
    sin_axis_cos = matmul(rot.reshape(rot.shape[:-2] + (9,)), _FLAT_TO_SIN_AXIS_COS, xp) + _SIN_AXIS_COS_OFFSET
    sin_axis = sin_axis_cos[..., :3]
    # Floored inside the root: at the identity sqrt's derivative would be infinite (a NaN gradient, for
    # the analytic policy gradient); below the floor the factor is 1, as theta / sin(theta) tends to.
    sin_theta = xp.sqrt(xp.maximum(sum_squares(sin_axis, xp), _TINY * _TINY))
    return (xp.arctan2(sin_theta, sin_axis_cos[..., 3:]) / sin_theta) * sin_axis


def euler_zyx(rot, xp):
    """Roll, pitch, yaw in rad (..., 3) with ``rot = Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll = xp.arctan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = xp.arctan2(-rot[..., 2, 0], xp.sqrt(rot[..., 2, 1] ** 2 + rot[..., 2, 2] ** 2))
    yaw = xp.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    return stack([roll, pitch, yaw], -1, xp)


_AXES = np.eye(3)


def rot_zyx(euler_rad, xp):
    """The rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (..., 3, 3) of roll, pitch, yaw (..., 3) in rad
    (the inverse of ``euler_zyx``)."""
    parts = [exp_map(euler_rad[..., i:i + 1] * _AXES[i], xp) for i in (2, 1, 0)]
    return matmul(matmul(parts[0], parts[1], xp), parts[2], xp)
