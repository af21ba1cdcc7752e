"""What the driver perceives: a vestibular model applied to specific force and angular velocity (array
code for numpy and jax.numpy), and the perception thresholds in its output units.

Telban and Cardullo's models as used in MATMPC's driving-simulator example (``examples/DiM.m``):
semicircular canals ``5.73 * 80 s^2 / ((5.73 s + 1)(80 s + 1))`` on each angular-velocity axis (rad/s in,
perceived rad/s out: unit gain between about 0.2 and 80 rad/s, none for a sustained rotation), otoliths
``0.4 (10 s + 1) / ((5 s + 1)(0.016 s + 1))`` on each specific-force axis (m/s^2 in; DC gain 0.4, 0.8
between 0.2 and 60 rad/s: the onset of a step is perceived twice as strongly as its sustained part).
Chosen because it is linear and second order per axis (12 states in all, cheap in a ``lax.scan`` and as
NMPC states), it is the model of a published driving-simulator NMPC, and its canal time constant (5.73 s)
is the MPI observer model's (5.7 s). Discretised by the Tustin transform at the MCA's 12 ms, run from
rest: each filter starts in the steady state of its first input sample (the driver has been sitting in
that state), so a constant input is perceived as constant from the first sample, at any sampling.

Thresholds: Benson et al. (1986, 1989) as collected in ``shared/reference/baselines_notes.md``: linear
x 0.063, y 0.057, z 0.154 m/s^2 (3 s stimuli), angular roll 2.04, pitch 2.07, yaw 1.5 deg/s (3.3 s
stimuli). ``perceived_thresholds`` maps each into the model's output units: the peak perceived response
to a step at the threshold (0.8 x for the otoliths, 1 x for the canals), so a stimulus at the threshold
just reaches it at its onset.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from jaxmca.arrays import scan
from jaxmca.constants import DT_S
from jaxmca.filters import discrete_filter, filter_step

CANAL_NUM = (0.0, 0.0, 5.73 * 80.0)
CANAL_DEN = (1.0, 5.73 + 80.0, 5.73 * 80.0)
OTOLITH_NUM = (0.4, 0.4 * 10.0, 0.0)
OTOLITH_DEN = (1.0, 5.0 + 0.016, 5.0 * 0.016)

THRESHOLDS = (0.063, 0.057, 0.154, math.radians(2.04), math.radians(2.07), math.radians(1.5))
"""Benson's absolute thresholds of the physical cues: f_x, f_y, f_z in m/s^2, then omega_x (roll),
omega_y (pitch), omega_z (yaw) in rad/s."""


@functools.cache
def _coefficients(dt_s: float):
    num = np.array([OTOLITH_NUM] * 3 + [CANAL_NUM] * 3)
    den = np.array([OTOLITH_DEN] * 3 + [CANAL_DEN] * 3)
    b, a = discrete_filter(num, den, dt_s)
    return b, a, b.sum(axis=-1) / a.sum(axis=-1)


def filter_start(x0, dt_s: float = DT_S, xp=np):
    """The filters' state (..., 6, 2) that holds the constant input x0 (..., 6) (f in m/s^2, then omega in
    rad/s) in its steady state: a driver who has been feeling x0 for a long time."""
    b, a, dc = _coefficients(float(dt_s))
    hold = (b[:, 1:] - a[:, 1:] * dc[:, None])[:, ::-1].cumsum(axis=1)[:, ::-1]  # transposed direct form II
    return hold * xp.asarray(x0)[..., None]


def perceived_step(state, x, dt_s: float = DT_S, xp=np):
    """One 12 ms sample of the model: physical cues x (..., 6) and the filters' state (..., 6, 2) ->
    (perceived cues (..., 6), the next state)."""
    b, a, _ = _coefficients(float(dt_s))
    return filter_step(b, a, state, x, xp)


def perceived(cues, dt_s: float = DT_S, xp=np):
    """Perceived cues (..., T, 6) of physical cues (..., T, 6): otoliths on f (m/s^2), canals on omega
    (rad/s), each filter from the steady state of its first sample."""
    cues = xp.asarray(cues)
    state = filter_start(cues[..., 0, :], dt_s, xp)

    def step(state, x):
        y, state = perceived_step(state, x, dt_s, xp)
        return state, y

    _, out = scan(step, state, xp.moveaxis(cues, -2, 0), xp)
    return xp.moveaxis(out, 0, -2)


@functools.cache
def perceived_thresholds(dt_s: float = DT_S) -> np.ndarray:
    """The thresholds (6,) in perceived units: the peak of the model's response to a step at each
    threshold (f in m/s^2, omega in rad/s)."""
    steps = np.zeros((int(round(10.0 / dt_s)), 6))
    steps[1:] = THRESHOLDS
    return np.abs(perceived(steps, dt_s)).max(axis=0)


@functools.cache
def state_space() -> tuple:
    """The model as one continuous-time linear system ``dx/dt = A x + B u``, ``y = C x + D u`` (u: the six
    physical cues, f in m/s^2 then omega in rad/s; y: perceived, the same units): per channel the controllable
    canonical realisation of its transfer function, each state scaled to a peak of 1 in its response to a
    unit step (states of the size of the cues: a well-conditioned QP in the NMPC). Returns
    (A (12, 12), B (12, 6), C (6, 12), D (6, 6)), block-diagonal by channel (states 2i, 2i + 1 of channel i)."""
    a_full, b_full, c_full, d_full = np.zeros((12, 12)), np.zeros((12, 6)), np.zeros((6, 12)), np.zeros((6, 6))
    for i, (num, den) in enumerate([(OTOLITH_NUM, OTOLITH_DEN)] * 3 + [(CANAL_NUM, CANAL_DEN)] * 3):
        (n0, n1, n2), (d0, d1, d2) = num, den  # ascending powers of s
        direct = n2 / d2
        a = np.array([[0.0, 1.0], [-d0 / d2, -d1 / d2]])
        b = np.array([0.0, 1.0])
        c = np.array([(n0 - direct * d0) / d2, (n1 - direct * d1) / d2])
        ad, bd = _zoh(a, b[:, None], 0.01)
        x, peak = np.zeros(2), np.zeros(2)
        for _ in range(int(60.0 / 0.01)):  # the unit step's states over 60 s (the slowest pole: 85.7 s)
            x = ad @ x + bd[:, 0]
            peak = np.maximum(peak, np.abs(x))
        scale = 1.0 / peak
        rows = slice(2 * i, 2 * i + 2)
        a_full[rows, rows] = scale[:, None] * a / scale[None, :]
        b_full[rows, i] = scale * b
        c_full[i, rows] = c / scale
        d_full[i, i] = direct
    return a_full, b_full, c_full, d_full


def _zoh(a, b, dt_s: float):
    """(A_d, B_d) of ``dx/dt = A x + B u`` with u held over dt_s (the exact zero-order-hold discretisation)."""
    import scipy.linalg  # here, not at the top: the deployed MCA imports this module and needs no SciPy

    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


@functools.cache
def sampled(dt_s: float) -> tuple:
    """``state_space`` sampled with each input held over dt_s: (A_d (12, 12), B_d (12, 6), C (6, 12),
    D (6, 6)); one sample maps the state x and the cues u held over it to ``x' = A_d x + B_d u`` and the
    perception at its end ``y = C x' + D u``."""
    a, b, c, d = state_space()
    ad, bd = _zoh(a, b, dt_s)
    return ad, bd, c, d


def held_state(x0) -> np.ndarray:
    """The state (12,) of ``state_space`` that holds the cues x0 (6,) constant: its steady state."""
    a, b, _, _ = state_space()
    return -np.linalg.solve(a, b @ np.asarray(x0, np.float64))
