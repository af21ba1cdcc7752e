"""The deployed MCA's step as one pure function of arrays, for numpy and jax.numpy.

``step`` is what ``NumpyMCA.step`` computes every 12 ms after checking its inputs: the observation, the
policy's action, the platform model (``platform.step_jerk``), the supervisor's decision and, when it has
control, its own step, then the command-stream limiter. NumPy runs it as it stands (the reference
backend); ``jaxmca.deploy.compiled`` traces it under jax.numpy into C (the compiled backend). Both carry
the same ``Carry`` from step to step; ``FLAT_LAYOUT`` lays it out as one float64 vector for the C code.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca import cueing, platform
from jaxmca.arrays import choose
from jaxmca.platform import PlatformState, StepOutput

COMMAND_LIMITED_TOL_RAD = 1e-9
"""A command further than this from the model's q was changed by the command-stream limiter."""


@dataclasses.dataclass(frozen=True)
class Carry:
    """What one step hands the next: the platform model, what the driver felt, the last command (rad,
    rad/s) and whether the supervisor has control."""

    state: PlatformState
    felt: StepOutput
    command_q_rad: np.ndarray  # (6,)
    command_qd_rad_s: np.ndarray  # (6,)
    supervising: object  # () bool


def step(policy, supervisor, head_origin_m, carry: Carry, f_ref, omega_ref, xp=np, action=None, action_given=True, supervisor_on=True):
    """One 12 ms step from finite or non-finite references (3,) m/s^2 and (3,) rad/s in the vehicle frame:
    (next carry, command_limited). ``policy``: a ``policy_file.Policy``; ``supervisor``: a ``Supervisor``
    or None (its settings are used; its state is ``carry.supervising``); ``action``: (6,) to take instead
    of the policy's (None: the policy's, from the observation). For one traced step of every variant,
    ``action_given`` and ``supervisor_on`` (scalar booleans) choose at run time whether ``action`` is taken
    and whether the supervisor may act."""
    robot, config = policy.robot, policy.platform
    previous = carry.state

    def policy_action():
        return policy.action(cueing.observation(robot, head_origin_m, previous, carry.felt, f_ref, omega_ref, xp), xp)

    if action is None:
        action = policy_action()
    elif action_given is not True:
        action = choose(action_given, lambda: action, policy_action, xp)
    state, felt = platform.step_jerk(robot, config, previous, action, xp)
    supervising = carry.supervising
    if supervisor is not None:
        supervising = supervisor.decide(carry.supervising, previous, state, felt, xp.all(xp.isfinite(action)), xp)
        if supervisor_on is not True:
            supervising = xp.logical_and(supervising, supervisor_on)
        state, felt = choose(supervising, lambda: supervisor.take(previous, xp), lambda: (state, felt), xp)
    dt = config.dt_s
    q_cmd, qd_cmd, _ = platform.limited_joint_step(robot, dt, carry.command_q_rad, carry.command_qd_rad_s,
                                                   (state.q_rad - carry.command_q_rad) / dt, xp)
    limited = xp.any(xp.abs(q_cmd - state.q_rad) > COMMAND_LIMITED_TOL_RAD)
    return Carry(state, felt, q_cmd, qd_cmd, supervising), limited


_STATE_SHAPES = {"q_rad": (6,), "qd_rad_s": (6,), "qdd_rad_s2": (6,), "head_pos_m": (3,), "head_vel_m_s": (3,), "head_acc_m_s2": (3,),
                 "head_rot": (3, 3), "head_omega_rad_s": (3,), "ik_pinv": (6, 6)}
_FELT_SHAPES = {"specific_force_m_s2": (3,), "omega_rad_s": (3,), "euler_rad": (3,), "joint_limited": (6,), "input_rejected": ()}
FLAT_LAYOUT = ([(f"state.{f.name}", _STATE_SHAPES[f.name]) for f in dataclasses.fields(PlatformState)]
               + [(f"felt.{f.name}", _FELT_SHAPES[f.name]) for f in dataclasses.fields(StepOutput)]
               + [("command_q_rad", (6,)), ("command_qd_rad_s", (6,)), ("supervising", ())])
"""(name, shape) of each piece of a ``Carry`` in its flat float64 vector, in order (booleans as 0 / 1)."""
_BOOLEAN = {"felt.joint_limited", "felt.input_rejected", "supervising"}
_SIZES = [int(np.prod(shape)) for _, shape in FLAT_LAYOUT]
FLAT_SIZE = sum(_SIZES)


def flat_slice(name: str) -> slice:
    """Where the piece ``name`` of ``FLAT_LAYOUT`` lies in the flat vector."""
    offset = 0
    for (piece, _), size in zip(FLAT_LAYOUT, _SIZES):
        if piece == name:
            return slice(offset, offset + size)
        offset += size
    raise KeyError(name)


def _pieces(carry: Carry) -> list:
    return ([getattr(carry.state, f.name) for f in dataclasses.fields(PlatformState)]
            + [getattr(carry.felt, f.name) for f in dataclasses.fields(StepOutput)]
            + [carry.command_q_rad, carry.command_qd_rad_s, carry.supervising])


def pack(carry: Carry, xp=np):
    """The carry as one float64 vector (``FLAT_SIZE``,)."""
    return xp.concatenate([xp.reshape(xp.asarray(p, dtype=np.float64), (-1,)) for p in _pieces(carry)])


def unpack(flat, xp=np) -> Carry:
    """The carry of a flat vector (NumPy: the arrays are views into it, booleans aside)."""
    values, offset = {}, 0
    for (name, shape), size in zip(FLAT_LAYOUT, _SIZES):
        piece = xp.reshape(flat[offset: offset + size], shape)
        values[name] = piece > 0.5 if name in _BOOLEAN else piece
        offset += size
    state = PlatformState(**{f.name: values[f"state.{f.name}"] for f in dataclasses.fields(PlatformState)})
    felt = StepOutput(**{f.name: values[f"felt.{f.name}"] for f in dataclasses.fields(StepOutput)})
    return Carry(state, felt, values["command_q_rad"], values["command_qd_rad_s"], values["supervising"])
