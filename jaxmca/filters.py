"""Linear filters as array code for numpy and jax.numpy: the Tustin (bilinear) transform of a
continuous transfer function, and one sample of the resulting discrete filter. Used by the classical
washout and the vestibular models."""

from __future__ import annotations

import numpy as np

from jaxmca.arrays import matmul


def _bilinear_matrix(order: int, dt_s: float) -> np.ndarray:
    """(order+1, order+1): row k holds ``(2/dt)^k (z-1)^k (z+1)^(order-k)`` in powers of z^-1, so that a
    continuous polynomial ``sum_k c_k s^k`` becomes ``c @ M`` under s = (2/dt) (z-1)/(z+1)."""
    rows = []
    for k in range(order + 1):
        poly = np.array([1.0])
        for factor, times in ((np.array([1.0, -1.0]), k), (np.array([1.0, 1.0]), order - k)):
            for _ in range(times):
                poly = np.convolve(poly, factor)
        rows.append(poly * (2.0 / dt_s) ** k)
    return np.array(rows)


def discrete_filter(num_ascending, den_ascending, dt_s: float, xp=np):
    """Tustin transform of ``N(s) / D(s)``, coefficients in ascending powers of s (..., n+1): returns
    (b, a) in powers of z^-1 (..., n+1) with a[..., 0] = 1."""
    order = num_ascending.shape[-1] - 1
    m = _bilinear_matrix(order, dt_s)
    b, a = matmul(num_ascending, m, xp), matmul(den_ascending, m, xp)
    return b / a[..., :1], a / a[..., :1]


def filter_step(b, a, state, x, xp=np):
    """One sample of the filter (b, a) (..., n+1) in transposed direct form II: state (..., n), input
    x (...). Returns (y, new state)."""
    y = b[..., 0] * x + state[..., 0]
    shifted = xp.concatenate([state[..., 1:], xp.zeros_like(state[..., :1])], axis=-1)
    return y, shifted + b[..., 1:] * x[..., None] - a[..., 1:] * y[..., None]
