"""RMSE, PCC and the paper's objective J (lower is better; -6 is a perfect match); the perception score.

``J = sum_k [w_k RMSE(ref_k, x_k) - PCC(ref_k, x_k)]`` over f_x, f_y, f_z (m/s^2, w = 1) and
omega_x, omega_y, omega_z (deg/s, w = 0.1). Array code for numpy and jax.numpy, over (..., T, 6)
cues (f in m/s^2 then omega in rad/s). A channel with no variance in both signals has PCC 1 (the
signals are constant and compared by the RMSE alone); with no variance in only one, PCC 0. "No
variance" is a standard deviation below ``FLAT`` (1e-6 in the cue's SI unit, m/s^2 or rad/s): far
below what a person feels (about 0.05 m/s^2, 0.05 rad/s), far above the numerical drift of a platform
holding still (1.5e-9 m/s^2 in f_x after 180 s in float64), whose shape PCC would otherwise score.

The perception score (``perception``, "perceived error"): reference and felt cues both through the
vestibular model (``jaxmca.vestibular``); their difference counted only above the perception threshold
of its channel, in units of that threshold (``e = max(|p_felt - p_ref| - th, 0) / th``); pooled as the
RMS over time and the six channels; divided by the same for holding still (felt = rest: f = (0, 0, g),
no rotation). 0 is a perfect match, 1 no better than a motionless simulator, above 1 worse (false cues
the driver feels). Beside it the false-cue part: per channel, the RMS of ``e`` over the samples where the
reference is below its threshold (a cue the car does not give); and the tilt rate felt above the canals'
threshold (physical roll and pitch rate error above 2.04 / 2.07 deg/s where the car does not roll or
pitch perceptibly, deg/s RMS): what tilt coordination costs when it is too fast.
"""

from __future__ import annotations

import numpy as np

from jaxmca import vestibular
from jaxmca.constants import DT_S, GRAVITY_M_S2

REST_CUES = np.array([0.0, 0.0, GRAVITY_M_S2, 0.0, 0.0, 0.0])
"""What a motionless simulator makes the driver feel: f = (0, 0, g) m/s^2, no rotation."""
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


def _rms(x, xp, axis=None, weights=None):
    if weights is None:
        return xp.sqrt(xp.mean(x * x, axis=axis))
    return xp.sqrt(xp.sum(weights * x * x, axis=axis) / xp.maximum(xp.sum(weights, axis=axis), 1.0))


def perception(ref, felt, dt_s: float = DT_S, xp=np) -> dict:
    """The perception score and its parts for felt against reference cues (..., T, 6) (f in m/s^2, then
    omega in rad/s; see the module note), each over the time axis:

    - ``perceived_error`` (...,): the pooled score, 1 for holding still (0 when neither it nor the MCA
      is ever felt to be wrong; infinite for an MCA felt to be wrong on a drive nobody can feel);
    - ``perceived_error_channels`` (..., 6): RMS of the above-threshold error per channel, threshold units;
    - ``false_cues`` (..., 6): the same over the samples where the reference is below its threshold;
    - ``tilt_rate_excess_deg_s`` (...,): roll and pitch rate error above the canals' thresholds where the
      reference rate is below them, RMS over those samples of both axes, deg/s.
    """
    th = xp.asarray(vestibular.perceived_thresholds(dt_s))
    error = vestibular.perceived(felt - ref, dt_s, xp)  # the model is linear: V(felt) - V(ref)
    missing = vestibular.perceived(ref - xp.asarray(REST_CUES), dt_s, xp)  # V(ref) - V(rest): holding still's error
    excess = xp.maximum(xp.abs(error) - th, 0.0) / th
    excess_still = xp.maximum(xp.abs(missing) - th, 0.0) / th
    pooled, pooled_still = _rms(excess, xp, axis=(-2, -1)), _rms(excess_still, xp, axis=(-2, -1))
    ratio = xp.where(pooled_still > 0.0, pooled / xp.maximum(pooled_still, 1e-300), xp.where(pooled > 0.0, xp.inf, 0.0))
    quiet = (xp.abs(missing) <= th) * 1.0
    th_rate = xp.asarray(vestibular.THRESHOLDS[3:5])
    rate_quiet = (xp.abs(ref[..., 3:5]) <= th_rate) * 1.0
    rate_excess = xp.maximum(xp.abs(felt[..., 3:5] - ref[..., 3:5]) - th_rate, 0.0) * (180.0 / np.pi)
    return {
        "perceived_error": ratio,
        "perceived_error_channels": _rms(excess, xp, axis=-2),
        "false_cues": _rms(excess, xp, axis=-2, weights=quiet),
        "tilt_rate_excess_deg_s": _rms(rate_excess, xp, axis=(-2, -1), weights=rate_quiet),
    }


def perceived_error(ref, felt, dt_s: float = DT_S, xp=np):
    """The pooled perception score (...,) of felt against reference cues (..., T, 6) (``perception``)."""
    return perception(ref, felt, dt_s, xp)["perceived_error"]


def false_cue_excess(false_cues, xp=np):
    """The false cues above 1 threshold unit, summed over the channels: (..., 6) -> (...,). What the
    tunings' false-cue penalties count (0 when every channel's false cue is at most 1 unit)."""
    return xp.maximum(false_cues - 1.0, 0.0).sum(axis=-1)


def cue_scores(ref, felt) -> dict:
    """One run's scores, JSON-ready (NumPy, (T, 6) cues): J with its RMSE (m/s^2, deg/s) and PCC per
    channel, the amplitude ratio per channel and the perception score with its parts (``perception``)."""
    rmse, pcc = objective_terms(ref, felt)
    return {"J": float(objective(ref, felt)), "rmse": rmse.tolist(), "pcc": pcc.tolist(), "amplitude": amplitude_ratio(ref, felt).tolist()} | {
        k: np.asarray(v).tolist() for k, v in perception(ref, felt).items()}
