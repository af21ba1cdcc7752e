"""The zero-motion MCA: the platform held still at its neutral pose."""

from __future__ import annotations

import numpy as np

from jaxmca import cueing, platform
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.deploy.mca import Command


def zero_motion(ref_cues: np.ndarray) -> np.ndarray:
    """What the driver feels (T, 6) on a platform that never moves: f = (0, 0, g), no rotation."""
    felt = np.zeros_like(ref_cues)
    felt[:, 2] = GRAVITY_M_S2
    return felt


class ZeroMotionMCA:
    """The platform at rest at neutral, as an MCA with the ``NumpyMCA`` step interface."""

    def __init__(self, robot, config: platform.PlatformConfig):
        self.robot, self.config = robot, config
        self.supervisor = None  # never needed: it does not move
        self.reset()

    def reset(self) -> None:
        self.state = platform.initial_state(self.robot, self.config)
        self.command_q_rad = self.state.q_rad
        rest = cueing.rest_output(self.robot, self.state)
        s = self.state
        self._command = Command(s.q_rad, rest.specific_force_m_s2, rest.omega_rad_s, s.head_pos_m, s.head_rot, False, False)

    def step(self, f_ref, omega_ref, measured_q=None) -> Command:
        return self._command
