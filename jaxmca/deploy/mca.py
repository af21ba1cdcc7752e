"""The deployed MCA: the policy network plus the platform model, in NumPy alone (no JAX).

    mca = NumpyMCA.load("policies/kr500.npz")
    mca.reset()
    command = mca.step(f_ref, omega_ref)          # every 12 ms
    command.q_rad                                   # joint command, always inside the limits

The constraint model is the one used in training (``jaxmca.platform``).
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from jaxmca import cueing, kinematics, platform
from jaxmca.deploy import policy_file
from jaxmca.deploy.loop import run_loop
from jaxmca.deploy.policy_file import Policy


@dataclasses.dataclass
class Command:
    """One step's result: the joint command and what the driver feels."""

    q_rad: np.ndarray
    specific_force_m_s2: np.ndarray
    omega_rad_s: np.ndarray
    head_pos_m: np.ndarray
    head_rot: np.ndarray
    input_rejected: bool
    command_limited: bool
    """The limits of the command stream changed the command: it lags the model (after a measured jump)."""
    supervised: bool = False
    """The supervisor took this step, not the MCA (``jaxmca.deploy.supervisor``)."""


def _reference(name: str, value) -> np.ndarray:
    """A reference vector as float64 (3,); ``ValueError`` naming it if it is not three numbers."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected three numbers, got {value!r}") from None
    if array.shape != (3,):
        raise ValueError(f"{name}: expected three numbers, got shape {array.shape}")
    return array


class NumpyMCA:
    """Policy network plus the platform model, stepped once per 12 ms."""

    def __init__(self, policy: Policy):
        self.policy = policy
        self.robot, self.config, self.metadata = policy.robot, policy.platform, policy.metadata
        self.preprocessing = policy.preprocessing
        """How this policy's references were pre-processed in training: apply it to a drive before stepping."""
        self.supervisor = None
        """A ``Supervisor`` (None: none): it takes over when the cockpit would leave its envelope."""
        self._delay = 0
        self.reset()

    @property
    def measurement_delay_steps(self) -> int:
        """Ticks from sending a command to the platform reporting that it reached it (0: by the next
        step). ``measured_q`` is compared with the command sent that many ticks before the last one."""
        return self._delay

    @measurement_delay_steps.setter
    def measurement_delay_steps(self, steps: int) -> None:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ValueError(f"measurement_delay_steps: must be an int >= 0, got {steps!r}")
        self._delay = steps
        self._sent = collections.deque(self._sent, maxlen=steps + 1)

    @classmethod
    def load(cls, path) -> "NumpyMCA":
        """The MCA of a policy file; ``PolicyFileError`` naming the file if it cannot be used."""
        return cls(policy_file.read(path))

    def reset(self, q_rad=None) -> None:
        """Start at rest (default: the neutral pose)."""
        self.state = platform.initial_state(self.robot, self.config, q_rad)
        self.felt = cueing.rest_output(self.robot, self.state)
        neutral = platform.initial_state(self.robot, self.config)
        self.head_origin_m, self.head_rot0 = neutral.head_pos_m, neutral.head_rot
        self.command_q_rad, self.command_qd_rad_s = self.state.q_rad, np.zeros(6)
        self._sent = collections.deque([self.command_q_rad], maxlen=self._delay + 1)  # the last commands
        if self.supervisor is not None:
            self.supervisor.reset()

    def action(self, obs):
        """The deterministic policy (42,) -> (6,) (``Policy.action``)."""
        return self.policy.action(obs)

    def step(self, f_ref, omega_ref, measured_q=None) -> Command:
        """One 12 ms step: references in the vehicle frame (m/s^2, rad/s) -> joint command.

        ``measured_q``: the joints the platform reports (closed loop). A finite one inside the limits is
        compared with the command sent ``measurement_delay_steps`` ticks before the last one; the model
        continues from the last command plus that tracking error (none: as open loop). Anything else
        is ignored. NaN or inf in the references makes the platform brake and hold; a reference that
        is not three numbers raises ``ValueError`` naming it, before anything changes.

        The command is the model's new q passed once more through the joint limiter, relative to the
        previous commands: normally it is the model's q; after a measurement that jumps (a glitch, a
        delay longer than ``measurement_delay_steps``) the model moves, but the commands follow it
        within q, qdot, qddot and braking limits.
        """
        f_ref, omega_ref = _reference("f_ref", f_ref), _reference("omega_ref", omega_ref)
        if measured_q is not None:
            self._resync(np.asarray(measured_q, dtype=np.float64))
        obs = cueing.observation(self.robot, self.head_origin_m, self.state, self.felt, f_ref, omega_ref)
        previous, action = self.state, self.action(obs)
        self.state, self.felt = platform.step_jerk(self.robot, self.config, previous, action)
        supervised = False
        if self.supervisor is not None:
            self.state, self.felt, supervised = self.supervisor.filter(previous, self.state, self.felt, bool(np.all(np.isfinite(action))))
        return self._command(supervised)

    def step_to_neutral(self) -> Command:
        """One 12 ms step of a washout to the neutral pose at rest instead of the policy (no reference:
        a watchdog's fallback): ``platform.step_pose`` towards neutral from the current state,
        braking-aware, inside every limit, so it neither jumps in nor out; ``Command.supervised`` is set."""
        self.state, self.felt = platform.step_pose(self.robot, self.config, self.state, self.head_origin_m, self.head_rot0)
        return self._command(True)

    def _command(self, supervised: bool) -> Command:
        """The command of the model's new state, through the command-stream limiter."""
        s, o = self.state, self.felt
        dt = self.config.dt_s
        q_cmd, self.command_qd_rad_s, _ = platform.limited_joint_step(
            self.robot, dt, self.command_q_rad, self.command_qd_rad_s, (s.q_rad - self.command_q_rad) / dt
        )
        self.command_q_rad = q_cmd
        self._sent.append(q_cmd)
        limited = bool(np.any(np.abs(q_cmd - s.q_rad) > 1e-9))
        return Command(q_cmd, o.specific_force_m_s2, o.omega_rad_s, s.head_pos_m, s.head_rot, bool(o.input_rejected), limited, supervised)

    def _resync(self, q):
        lim = self.robot.limits
        if q.shape != (6,) or not np.all(np.isfinite(q)) or np.any(q < lim.q_min_rad) or np.any(q > lim.q_max_rad):
            return
        tracking_error = q - self._sent[0]  # the command the platform should have reached by now
        q_model = np.clip(self.command_q_rad + tracking_error, lim.q_min_rad, lim.q_max_rad)
        if np.array_equal(q_model, self.state.q_rad):
            return
        pos, rot = kinematics.head_pose(self.robot, q_model)
        # Velocities, accelerations and the IK's cached pseudo-inverse stay the model's: the IK's second
        # iteration evaluates the Jacobian afresh at whatever q the first one reaches.
        self.state = self.state.replace(q_rad=q_model, head_pos_m=pos, head_rot=rot)

    def run_drive(self, f_ref, omega_ref):
        """Reset, then step through a whole drive (T, 3) + (T, 3) open loop; returns the joint commands
        (T, 6) and the felt cues (T, 6)."""
        report = run_loop(self, f_ref, omega_ref)
        return report.q_rad, report.felt
