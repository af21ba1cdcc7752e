"""What the driver perceives: a vestibular model applied to specific force and angular velocity, so
that MCAs can be compared on perceived as well as physical cues.

Telban and Cardullo's models as used in MATMPC's driving-simulator example (``examples/DiM.m``):
semicircular canals ``5.73 * 80 s^2 / ((5.73 s + 1)(80 s + 1))`` on each angular-velocity axis (rad/s in,
perceived rad/s out, unit gain in the pass band), otoliths ``0.4 (10 s + 1) / ((5 s + 1)(0.016 s + 1))`` on
each specific-force axis (m/s^2 in; DC gain 0.4, 1.6 at high frequency: the output is in m/s^2 of
"perceived" force, not comparable with the physical RMSE). Discretised by the Tustin transform at the
MCA's 12 ms, run from rest (each filter starts in its steady state for the first sample).
"""

from __future__ import annotations

import numpy as np

from jaxmca.constants import DT_S
from jaxmca.filters import discrete_filter, filter_step

CANAL_NUM = (0.0, 0.0, 5.73 * 80.0)
CANAL_DEN = (1.0, 5.73 + 80.0, 5.73 * 80.0)
OTOLITH_NUM = (0.4, 0.4 * 10.0, 0.0)
OTOLITH_DEN = (1.0, 5.0 + 0.016, 5.0 * 0.016)


def perceived(cues, dt_s: float = DT_S) -> np.ndarray:
    """Perceived cues (T, 6) of physical cues (T, 6): otoliths on f (m/s^2), canals on omega (rad/s)."""
    num = np.array([OTOLITH_NUM] * 3 + [CANAL_NUM] * 3)
    den = np.array([OTOLITH_DEN] * 3 + [CANAL_DEN] * 3)
    b, a = discrete_filter(num, den, dt_s)
    x0 = cues[0]
    dc = b.sum(axis=-1) / a.sum(axis=-1)
    # the state that holds a constant input x0 at the output dc * x0 (transposed direct form II)
    state = np.stack([(b[:, 1:] - a[:, 1:] * dc[:, None])[:, ::-1].cumsum(axis=1)[:, ::-1] * x0[:, None]], axis=0)[0]
    out = np.empty_like(cues)
    for k, x in enumerate(cues):
        out[k], state = filter_step(b, a, state, x)
    return out
