"""Scaling and limiting of reference cues before an MCA sees them."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca.constants import GRAVITY_M_S2
from jaxmca.records import NumberRecord
from jaxmca.reference.cuelog import CueLog


@dataclasses.dataclass(frozen=True)
class ReferencePreprocessing(NumberRecord):
    """Scaling and limiting of references before use (the paper scales and limits, values unstated).

    ``f = g_vec + f_scale * (f_raw - g_vec)`` clipped per axis to ``g_vec +- f_limit_m_s2``;
    ``omega = omega_scale * omega_raw`` clipped to ``+- omega_limit_rad_s``. The defaults keep the cues
    as the car felt them and only cut outliers.
    """

    record_name = "reference preprocessing"

    f_scale: float = 1.0
    omega_scale: float = 1.0
    f_limit_m_s2: tuple = (10.0, 10.0, 5.0)
    omega_limit_rad_s: tuple = (1.0, 1.0, 1.0)

    def apply(self, log: CueLog) -> CueLog:
        f, omega = self.apply_cues(log.f_m_s2, log.omega_rad_s)
        return dataclasses.replace(log, f_m_s2=f, omega_rad_s=omega)

    def apply_cues(self, f_m_s2, omega_rad_s):
        """The same on arrays (..., 3): one step's references (the UDP server) or a whole drive."""
        g = np.array([0.0, 0.0, GRAVITY_M_S2])
        f = g + np.clip(self.f_scale * (f_m_s2 - g), -np.asarray(self.f_limit_m_s2), np.asarray(self.f_limit_m_s2))
        omega = np.clip(self.omega_scale * omega_rad_s, -np.asarray(self.omega_limit_rad_s), np.asarray(self.omega_limit_rad_s))
        return f, omega
