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
import warnings

import numpy as np

from jaxmca import cueing, kinematics, platform
from jaxmca.deploy import compiled, online, policy_file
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


BACKENDS = ("compiled", "numpy")
SELF_TEST_TOL = 1e-5
"""The largest difference (rad in the joints, m/s^2 and rad/s in the cues) between one compiled step and one
NumPy step from the same state (``self_test_gap``) that lets the compiled one run: a guard against gross
miscompilation (gcc's 512-bit gather bug gave errors of order 1), above the rounding of one step (1e-11 for the
shipped policy and the washout, 4e-7 for a barely trained smoke policy whose felt force is the second
difference of positions near the joint limits). Parity to 1e-9 is what the tests hold the shipped policy to."""
AT_REST = (np.array([0.0, 0.0, 9.81]), np.zeros(3))


def self_test_cues(steps: int = 100, dt_s: float = 0.012) -> np.ndarray:
    """A fixed drive (steps, 6) that moves every channel: the compiled step's check at load."""
    t = np.arange(steps) * dt_s
    return np.stack([3.0 * np.sin(2.0 * t), 2.0 * np.cos(1.5 * t) - 2.0, 9.81 + 0.5 * np.sin(t),
                     0.1 * np.sin(t), 0.05 * np.cos(2.0 * t) - 0.05, 0.2 * np.sin(0.7 * t)], axis=1)


def self_test_gap(fast, reference, forcing, sync, steps: int = 100, forced: int = 120) -> float:
    """The largest difference of commands and felt cues between one step of two MCAs (the compiled and the
    NumPy step of one) from the same state, ``sync(fast, reference)`` copying the reference's state before each
    step, along the reference's run with the default supervisor over ``self_test_cues`` and then ``forced``
    steps of ``forcing(mca)`` (one that makes the supervisor act). One step from one state, so the rounding
    of a chaotic policy cannot grow into a difference; a compiler that miscompiles the generated C shows.
    Leaves both without a supervisor, reset."""
    from jaxmca.deploy.supervisor import Supervisor

    gap = 0.0
    for mca in (fast, reference):
        mca.supervisor = Supervisor(mca.robot, mca.config)
        mca.reset()
    for k, ref in enumerate(self_test_cues(steps + forced, fast.config.dt_s)):
        sync(fast, reference)
        fast.supervisor.active = reference.supervisor.active
        a, b = ((mca.step(ref[:3], ref[3:]) if k < steps else forcing(mca)) for mca in (fast, reference))
        gap = max(gap, float(np.max(np.abs(np.concatenate([a.q_rad - b.q_rad, a.specific_force_m_s2 - b.specific_force_m_s2,
                                                             a.omega_rad_s - b.omega_rad_s])))))
    for mca in (fast, reference):
        mca.supervisor = None
        mca.reset()
    return gap


class NumpyMCA:
    """Policy network plus the platform model, stepped once per 12 ms.

    ``backend``: "compiled" (default: the policy file's generated C step, ``jaxmca.deploy.compiled``; where it
    cannot be built or loaded, a ``CompiledStepWarning`` and the NumPy step) or "numpy" (``online.step`` in
    NumPy, the reference). Both compute the same step; ``backend`` says which one runs.
    """

    closed_loop = True
    """``step`` uses the joints the platform measured (``measured_q``)."""

    def __init__(self, policy: Policy, backend: str = "compiled"):
        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r}: choose one of {', '.join(BACKENDS)}")
        if policy.washout is not None:
            raise ValueError("a shaped-washout policy shapes a washout's input, not the platform's: its MCA is jaxmca.shaped_mca.load_mca's ShapedWashoutMCA")
        self.policy = policy
        self.robot, self.config, self.metadata = policy.robot, policy.platform, policy.metadata
        self.preprocessing = policy.preprocessing
        """How this policy's references were pre-processed in training: apply it to a drive before stepping."""
        self._compiled = _compiled_step(policy) if backend == "compiled" else None
        self._supervisor = None
        self._delay = 0
        self.reset()
        if self._compiled is not None and not passes_self_test(self, NumpyMCA(policy, backend="numpy"),
                                                               lambda mca: mca.step_with_action(np.ones(6), *AT_REST), _copy_carry, "the compiled step"):
            self._compiled = None

    @property
    def backend(self) -> str:
        """The step that runs: "compiled" or "numpy"."""
        return "numpy" if self._compiled is None else "compiled"

    @property
    def supervisor(self):
        """A ``Supervisor`` (None: none): it takes over when the cockpit would leave its envelope."""
        return self._supervisor

    @supervisor.setter
    def supervisor(self, supervisor) -> None:
        if self._compiled is not None and not self._compiled.supports(supervisor):
            fall_back("the compiled step bakes in the default supervisor settings, not these")
            carry = self.carry
            self._compiled = None
            self.carry = carry
        self._supervisor = supervisor

    @property
    def carry(self) -> online.Carry:
        """The state carried from step to step (``online.Carry``)."""
        if self._compiled is None:
            return self._carry
        if self._unpacked is None:
            self._unpacked = online.unpack(self._compiled.carry.copy())
        return self._unpacked

    @carry.setter
    def carry(self, carry: online.Carry) -> None:
        if self._compiled is None:
            self._carry = carry
        else:
            self._compiled.carry[:] = online.pack(carry)
            self._unpacked = None

    state = property(lambda self: self.carry.state, doc="The platform model after the last step (``PlatformState``).")
    felt = property(lambda self: self.carry.felt, doc="What the driver felt in the last step (``StepOutput``).")
    command_q_rad = property(lambda self: self._piece(_COMMAND_Q, "command_q_rad"), doc="The last joint command (6,) rad.")
    command_qd_rad_s = property(lambda self: self._piece(_COMMAND_QD, "command_qd_rad_s"), doc="The last command's velocity (6,) rad/s.")

    def _piece(self, where: slice, name: str):
        """One array of the carry, without unpacking the compiled step's whole state."""
        return getattr(self._carry, name) if self._compiled is None else self._compiled.carry[where].copy()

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
    def load(cls, path, backend: str = "compiled") -> "NumpyMCA":
        """The MCA of a policy file; ``PolicyFileError`` naming the file if it cannot be used."""
        return cls(policy_file.read(path), backend)

    def reset(self, q_rad=None) -> None:
        """Start at rest (default: the neutral pose)."""
        state = platform.initial_state(self.robot, self.config, q_rad)
        neutral = platform.initial_state(self.robot, self.config)
        self.head_origin_m, self.head_rot0 = neutral.head_pos_m, neutral.head_rot
        self._unpacked = None
        self.carry = online.Carry(state, cueing.rest_output(self.robot, state), state.q_rad, np.zeros(6), np.bool_(False))
        self._sent = collections.deque([state.q_rad], maxlen=self._delay + 1)  # the last commands
        if self._supervisor is not None:
            self._supervisor.reset()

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
        return self._advance(f_ref, omega_ref, None)

    def step_with_action(self, action, f_ref, omega_ref) -> Command:
        """``step`` (open loop) with ``action`` (6,), anything, in place of the policy's: the platform model,
        the supervisor and the command limiter as ever (for tests, and a host whose policy runs elsewhere)."""
        f_ref, omega_ref = _reference("f_ref", f_ref), _reference("omega_ref", omega_ref)
        try:
            action = np.asarray(action, dtype=np.float64).reshape(6)
        except (TypeError, ValueError):
            raise ValueError(f"action: expected six numbers, got {action!r}") from None
        return self._advance(f_ref, omega_ref, action)

    def _advance(self, f_ref, omega_ref, action) -> Command:
        supervisor = self._supervisor
        active = supervisor is not None and supervisor.active
        if self._compiled is None:
            self._carry, limited = online.step(self.policy, supervisor, self.head_origin_m, dataclasses.replace(self._carry, supervising=active),
                                               f_ref, omega_ref, action=action)
            c = self._carry
            q_cmd, s, o, supervised = c.command_q_rad, c.state, c.felt, bool(c.supervising)
            command = Command(q_cmd, o.specific_force_m_s2, o.omega_rad_s, s.head_pos_m, s.head_rot, bool(o.input_rejected), bool(limited), supervised)
        else:
            compiled = self._compiled
            flat = compiled.carry
            flat[_SUPERVISING] = active
            compiled.refs[:3], compiled.refs[3:] = f_ref, omega_ref
            if action is not None:
                compiled.action[:] = action
            compiled(supervisor is not None, action is not None)
            self._unpacked = None
            q_cmd, supervised = flat[_COMMAND_Q].copy(), bool(flat[_SUPERVISING] > 0.5)
            command = Command(q_cmd, flat[_FORCE].copy(), flat[_OMEGA].copy(), flat[_HEAD_POS].copy(), flat[_HEAD_ROT].reshape(3, 3).copy(),
                              bool(flat[_REJECTED] > 0.5), bool(compiled.limited[0] > 0.5), supervised)
        if supervisor is not None:
            supervisor.active = supervised
            supervisor.steps_acted += supervised
        self._sent.append(q_cmd)
        return command

    def step_to_neutral(self) -> Command:
        """One 12 ms step of a washout to the neutral pose at rest instead of the policy (no reference:
        a watchdog's fallback): ``platform.step_pose`` towards neutral from the current state,
        braking-aware, inside every limit, so it neither jumps in nor out; ``Command.supervised`` is set.
        (NumPy with either backend: it runs only while the references are missing.)"""
        c = self.carry
        state, felt = platform.step_pose(self.robot, self.config, c.state, self.head_origin_m, self.head_rot0)
        dt = self.config.dt_s
        q_cmd, qd_cmd, _ = platform.limited_joint_step(self.robot, dt, c.command_q_rad, c.command_qd_rad_s, (state.q_rad - c.command_q_rad) / dt)
        self.carry = online.Carry(state, felt, q_cmd, qd_cmd, c.supervising)
        self._sent.append(q_cmd)
        limited = bool(np.any(np.abs(q_cmd - state.q_rad) > online.COMMAND_LIMITED_TOL_RAD))
        return Command(q_cmd, felt.specific_force_m_s2, felt.omega_rad_s, state.head_pos_m, state.head_rot, bool(felt.input_rejected), limited, True)

    def _resync(self, q):
        lim = self.robot.limits
        if q.shape != (6,) or not np.all(np.isfinite(q)) or np.any(q < lim.q_min_rad) or np.any(q > lim.q_max_rad):
            return
        tracking_error = q - self._sent[0]  # the command the platform should have reached by now
        q_model = np.clip(self.command_q_rad + tracking_error, lim.q_min_rad, lim.q_max_rad)
        model_q = self._carry.state.q_rad if self._compiled is None else self._compiled.carry[_STATE_Q]
        if np.array_equal(q_model, model_q):
            return
        carry = self.carry
        pos, rot = kinematics.head_pose(self.robot, q_model)
        # Velocities, accelerations and the IK's cached pseudo-inverse stay the model's: the IK's second
        # iteration evaluates the Jacobian afresh at whatever q the first one reaches.
        self.carry = dataclasses.replace(carry, state=carry.state.replace(q_rad=q_model, head_pos_m=pos, head_rot=rot))

    def run_drive(self, f_ref, omega_ref):
        """Reset, then step through a whole drive (T, 3) + (T, 3) open loop; returns the joint commands
        (T, 6) and the felt cues (T, 6)."""
        report = run_loop(self, f_ref, omega_ref)
        return report.q_rad, report.felt


def passes_self_test(fast, reference, forcing, sync, what: str) -> bool:
    """Whether the compiled MCA ``fast`` passes ``self_test_gap`` against ``reference``; if not, says so
    (``fall_back``: a warning, an error where required). Both are left reset."""
    gap = self_test_gap(fast, reference, forcing, sync)
    if gap <= SELF_TEST_TOL:
        return True
    fall_back(f"{what} differs from the NumPy step by {gap:.1e} in its self-test (a compiler problem?)", can_require=True)
    return False


def _copy_carry(fast, reference) -> None:
    fast.carry = reference.carry


class CompiledStepWarning(RuntimeWarning):
    """The compiled step could not be used; the NumPy step runs instead (the same results, slower)."""


def fall_back(reason: str, can_require: bool = False) -> None:
    """Warn that the NumPy step runs; an error instead where ``can_require`` and ``compiled.required()``."""
    if can_require and compiled.required():
        raise compiled.CompiledStepError(f"{reason} (and {compiled.REQUIRE_ENV} is set)")
    warnings.warn(f"jaxmca: {reason}; running the NumPy step", CompiledStepWarning, stacklevel=3)


def _compiled_step(policy):
    """The policy's ``CompiledStep``, or None with a warning where it has none or it cannot be built or
    loaded (the latter an error if ``compiled.required()``)."""
    if policy.compiled_source is None:
        fall_back("the policy carries no compiled step (export it with this jaxmca to add one)")
        return None
    try:
        return compiled.CompiledStep(policy)
    except compiled.CompiledStepError as e:
        fall_back(str(e), can_require=True)
        return None


_SUPERVISING, _REJECTED = online.CARRY.slice("supervising").start, online.CARRY.slice("felt.input_rejected").start
_COMMAND_Q, _COMMAND_QD, _STATE_Q, _FORCE, _OMEGA, _HEAD_POS, _HEAD_ROT = (online.CARRY.slice(name) for name in (
    "command_q_rad", "command_qd_rad_s", "state.q_rad", "felt.specific_force_m_s2", "felt.omega_rad_s", "state.head_pos_m", "state.head_rot"))
