"""The zero-motion MCA: the platform held still at its neutral pose."""

from __future__ import annotations

import numpy as np

from jaxmca.constants import GRAVITY_M_S2


def zero_motion(ref_cues: np.ndarray) -> np.ndarray:
    """What the driver feels (T, 6) on a platform that never moves: f = (0, 0, g), no rotation."""
    felt = np.zeros_like(ref_cues)
    felt[:, 2] = GRAVITY_M_S2
    return felt
