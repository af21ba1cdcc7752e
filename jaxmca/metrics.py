"""RMSE, PCC and the paper's objective J (lower is better; -6 is a perfect match).

``J = sum_k [w_k RMSE(ref_k, x_k) - PCC(ref_k, x_k)]`` over f_x, f_y, f_z (m/s^2, w = 1) and
omega_x, omega_y, omega_z (deg/s, w = 0.1). Array code for numpy and jax.numpy, over (..., T, 6)
cues (f in m/s^2 then omega in rad/s). A channel with no variance in both signals has PCC 1 (the
signals are constant and compared by the RMSE alone); with no variance in only one, PCC 0. "No
variance" is a standard deviation below ``FLAT`` (1e-6 in the cue's SI unit, m/s^2 or rad/s): far
below what a person feels (about 0.05 m/s^2, 0.05 rad/s), far above the numerical drift of a platform
holding still (1.5e-9 m/s^2 in f_x after 180 s in float64), whose shape PCC would otherwise score.
"""

from __future__ import annotations

import numpy as np

RMSE_WEIGHTS = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
TO_J_UNITS = np.array([1.0, 1.0, 1.0, 180.0 / np.pi, 180.0 / np.pi, 180.0 / np.pi])  # omega: rad/s -> deg/s
FLAT = 1e-6


def rmse(ref, x, xp=np):
    """Root-mean-square error over time, (..., T, C) -> (..., C)."""
    return xp.sqrt(xp.mean((ref - x) ** 2, axis=-2))


def pcc(ref, x, xp=np):
    """Pearson correlation over time, (..., T, C) -> (..., C) (see the module note on flat channels)."""
    a = ref - xp.mean(ref, axis=-2, keepdims=True)
    b = x - xp.mean(x, axis=-2, keepdims=True)
    sa, sb = xp.sqrt(xp.mean(a * a, axis=-2)), xp.sqrt(xp.mean(b * b, axis=-2))
    flat_a, flat_b = sa < FLAT, sb < FLAT
    r = xp.mean(a * b, axis=-2) / xp.maximum(sa * sb, FLAT * FLAT)
    return xp.where(flat_a & flat_b, 1.0, xp.where(flat_a | flat_b, 0.0, r))


def objective_terms(ref_cues, felt_cues, xp=np):
    """RMSE and PCC per channel in J's units, (..., T, 6) -> two (..., 6) arrays."""
    scale = xp.asarray(TO_J_UNITS)
    return rmse(ref_cues * scale, felt_cues * scale, xp), pcc(ref_cues, felt_cues, xp)


def objective(ref_cues, felt_cues, xp=np):
    """The objective J (...,) of felt against reference cues (..., T, 6)."""
    e, r = objective_terms(ref_cues, felt_cues, xp)
    return (xp.asarray(RMSE_WEIGHTS) * e - r).sum(axis=-1)


def amplitude_ratio(ref, x, xp=np):
    """The least-squares gain of felt on reference cue per channel, ``<a, b> / <a, a>`` of the centred
    signals, (..., T, C) -> (..., C): 1 is full scale, 0 no motion (PCC is blind to it). A flat
    reference channel gives 0."""
    a = ref - xp.mean(ref, axis=-2, keepdims=True)
    b = x - xp.mean(x, axis=-2, keepdims=True)
    return xp.mean(a * b, axis=-2) / xp.maximum(xp.mean(a * a, axis=-2), FLAT * FLAT)
