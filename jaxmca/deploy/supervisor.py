"""The supervisor: a seat belt for any MCA. When the cockpit would leave the passenger envelope, or the
MCA's output is not finite, control passes to a stabilising washout that brings the cockpit back to
neutral, and back to the MCA once the cockpit is safely inside and nearly at rest.

Every step the supervisor looks at the platform state the MCA proposes and at the pose where the
platform would stop if it braked now, all joints together (each joint decelerating over the time the
slowest one needs, as the pose follower does): if that pose's relative envelope margin
(``jaxmca.envelope.margin``, 1 at neutral, 0 on the edge), or the proposed state's own, is below
``engage_margin``, the step is replaced by one of ``platform.step_pose`` towards the neutral pose from
the previous state (braking-aware, joints synchronised, every joint limit kept). It hands back once the
margin is at least ``release_margin`` and every joint is slower than ``release_speed_rad_s``. Both paths
start from the same platform state and go through the same joint limiter, so a switch is never a jump
in the commands.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca import envelope, kinematics, platform
from jaxmca.envelope import CockpitEnvelope
from jaxmca.records import NumberRecord


@dataclasses.dataclass(frozen=True)
class SupervisorConfig(NumberRecord):
    """When the supervisor takes over and hands back (relative envelope margins, 1 neutral, 0 edge)."""

    record_name = "supervisor"

    engage_margin: float = 0.25
    """Takes over below this margin of the proposed state or of the pose where it would stop."""
    release_margin: float = 0.7
    """Hands back at this margin or more, with the joints slower than ``release_speed_rad_s``."""
    release_speed_rad_s: float = 0.02


class Supervisor:
    """Watches an MCA's proposed platform steps; ``filter`` returns the step to take."""

    def __init__(self, robot, config: platform.PlatformConfig, cockpit: CockpitEnvelope = CockpitEnvelope(),
                 settings: SupervisorConfig = SupervisorConfig()):
        if not 0.0 <= settings.engage_margin < settings.release_margin <= 1.0:
            raise ValueError(f"supervisor: need 0 <= engage_margin < release_margin <= 1, got {settings}")
        self.robot, self.config, self.cockpit, self.settings = robot, config, cockpit, settings
        rest = platform.initial_state(robot, config)
        self.neutral_pos_m, self.neutral_rot = rest.head_pos_m, rest.head_rot
        self.reset()

    def reset(self) -> None:
        self.active = False
        self.steps_acted = 0

    def margin(self, state, felt) -> float:
        """The smaller relative envelope margin of ``state`` and of the pose where it would stop."""
        lim = self.robot.limits
        qd = state.qd_rad_s
        stop_time = np.max(np.abs(qd) / lim.qdd_max_rad_s2)
        q_stop = np.clip(state.q_rad + qd * (0.5 * stop_time + self.config.dt_s), lim.q_min_rad, lim.q_max_rad)
        pos, rot = kinematics.head_pose(self.robot, np.stack([state.q_rad, q_stop]))
        f = np.stack([felt.specific_force_m_s2, felt.specific_force_m_s2])
        return float(envelope.margin(self.cockpit, self.neutral_pos_m, self.neutral_rot, pos, rot, f).min())

    def filter(self, previous, proposed, proposed_felt, output_finite: bool = True):
        """The step to take from ``previous``: the MCA's (``proposed``, ``proposed_felt``) or the
        supervisor's own. Returns (state, felt, acted)."""
        s = self.settings
        if self.active:
            calm = np.max(np.abs(previous.qd_rad_s)) < s.release_speed_rad_s
            if calm and output_finite and self.margin(previous, proposed_felt) >= s.release_margin and self.margin(proposed, proposed_felt) >= s.engage_margin:
                self.active = False
        elif not output_finite or bool(np.any(proposed_felt.input_rejected)) or self.margin(proposed, proposed_felt) < s.engage_margin:
            self.active = True
        if not self.active:
            return proposed, proposed_felt, False
        self.steps_acted += 1
        state, felt = platform.step_pose(self.robot, self.config, previous, self.neutral_pos_m, self.neutral_rot)
        return state, felt, True
