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
from jaxmca.arrays import all_of, any_of, choose, once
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

    def margin(self, state, felt, xp=np):
        """The smaller relative envelope margin of ``state`` and of the pose where it would stop."""
        lim = self.robot.limits
        qd = state.qd_rad_s
        stop_time = xp.max(xp.abs(qd) / lim.qdd_max_rad_s2)
        q_stop = xp.clip(state.q_rad + qd * (0.5 * stop_time + self.config.dt_s), lim.q_min_rad, lim.q_max_rad)
        pos, rot = kinematics.head_pose(self.robot, xp.stack([state.q_rad, q_stop]), xp)
        f = xp.stack([felt.specific_force_m_s2, felt.specific_force_m_s2])
        return envelope.margin(self.cockpit, self.neutral_pos_m, self.neutral_rot, pos, rot, f, xp).min()

    def decide(self, active, previous, proposed, proposed_felt, output_finite, xp=np):
        """Whether the supervisor has control of this step (pure; ``active``: whether it had it): it hands
        back once calm and safely inside, takes over on a non-finite output or input, or a low margin."""
        s = self.settings
        proposed_margin = once(lambda: self.margin(proposed, proposed_felt, xp))
        calm = lambda: xp.max(xp.abs(previous.qd_rad_s)) < s.release_speed_rad_s  # noqa: E731
        release = all_of(xp, calm, lambda: output_finite, lambda: self.margin(previous, proposed_felt, xp) >= s.release_margin,
                         lambda: proposed_margin() >= s.engage_margin)
        engage = any_of(xp, lambda: xp.logical_not(output_finite), lambda: xp.any(proposed_felt.input_rejected),
                        lambda: proposed_margin() < s.engage_margin)
        return choose(active, lambda: xp.logical_not(release), lambda: engage, xp)

    def apply(self, active, previous, proposed, proposed_felt, output_finite, xp=np, enabled=True):
        """The step to take (pure): (whether the supervisor has control, state, felt), its own step from
        ``previous`` where it has control, else the proposed one. ``enabled`` (traced code): a run-time
        switch that keeps it from acting."""
        supervising = self.decide(active, previous, proposed, proposed_felt, output_finite, xp)
        if enabled is not True:
            supervising = xp.logical_and(supervising, enabled)
        return (supervising, *choose(supervising, lambda: self.take(previous, xp), lambda: (proposed, proposed_felt), xp))

    def take(self, previous, xp=np):
        """The supervisor's own step from ``previous``: towards the neutral pose at rest (``platform.step_pose``)."""
        return platform.step_pose(self.robot, self.config, previous, self.neutral_pos_m, self.neutral_rot, xp=xp)

    def filter(self, previous, proposed, proposed_felt, output_finite: bool = True):
        """The step to take from ``previous``: the MCA's (``proposed``, ``proposed_felt``) or the
        supervisor's own. Returns (state, felt, acted)."""
        active, state, felt = self.apply(self.active, previous, proposed, proposed_felt, output_finite)
        self.active = bool(active)
        self.steps_acted += self.active
        return state, felt, self.active
