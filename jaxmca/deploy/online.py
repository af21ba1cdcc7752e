"""The deployed MCA's step as one pure function of arrays, for numpy and jax.numpy.

``step`` is what ``NumpyMCA.step`` computes every 12 ms after checking its inputs: the observation, the
policy's action, the platform model (``platform.step_jerk``), the supervisor's decision and, when it has
control, its own step, then the command-stream limiter. NumPy runs it as it stands (the reference
backend); ``jaxmca.deploy.compiled`` traces it under jax.numpy into C (the compiled backend). Both carry
the same ``Carry`` from step to step; ``CARRY`` lays it out as one float64 vector for the C code.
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
        supervising, state, felt = supervisor.apply(carry.supervising, previous, state, felt, xp.all(xp.isfinite(action)), xp, supervisor_on)
    dt = config.dt_s
    q_cmd, qd_cmd, _ = platform.limited_joint_step(robot, dt, carry.command_q_rad, carry.command_qd_rad_s,
                                                   (state.q_rad - carry.command_q_rad) / dt, xp)
    limited = xp.any(xp.abs(q_cmd - state.q_rad) > COMMAND_LIMITED_TOL_RAD)
    return Carry(state, felt, q_cmd, qd_cmd, supervising), limited


STATE_SHAPES = {"q_rad": (6,), "qd_rad_s": (6,), "qdd_rad_s2": (6,), "head_pos_m": (3,), "head_vel_m_s": (3,), "head_acc_m_s2": (3,),
                "head_rot": (3, 3), "head_omega_rad_s": (3,), "ik_pinv": (6, 6)}
"""The shape of each ``PlatformState`` field of one platform."""
FELT_SHAPES = {"specific_force_m_s2": (3,), "omega_rad_s": (3,), "euler_rad": (3,), "joint_limited": (6,), "input_rejected": ()}
"""The shape of each ``StepOutput`` field of one platform (the last two booleans)."""


class Layout:
    """A flat float64 vector of named pieces (name, shape), in order; booleans stored as 0 / 1. Names
    ``prefix.field`` hold the fields of a dataclass (``fields_of`` rebuilds it)."""

    def __init__(self, pieces, booleans=()):
        self.pieces, self.booleans = list(pieces), set(booleans)
        self.sizes = [int(np.prod(shape)) for _, shape in self.pieces]
        self.size = sum(self.sizes)
        self._slices, offset = {}, 0
        for (name, _), size in zip(self.pieces, self.sizes):
            self._slices[name], offset = slice(offset, offset + size), offset + size

    def slice(self, name: str) -> slice:
        """Where the piece ``name`` lies in the flat vector."""
        return self._slices[name]

    def pack(self, values: dict, xp=np):
        """The flat vector (``size``,) of the pieces' values by name."""
        return xp.concatenate([xp.reshape(xp.asarray(values[name], dtype=np.float64), (-1,)) for name, _ in self.pieces])

    def unpack(self, flat, xp=np) -> dict:
        """The pieces of a flat vector by name (NumPy: views into it, booleans aside)."""
        out = {}
        for name, shape in self.pieces:
            piece = xp.reshape(flat[self._slices[name]], shape)
            out[name] = piece > 0.5 if name in self.booleans else piece
        return out


def dataclass_pieces(prefix: str, shapes: dict) -> list:
    """(``prefix.field``, shape) of each field of a dataclass, for a ``Layout``."""
    return [(f"{prefix}.{name}", shape) for name, shape in shapes.items()]


def fields_of(values: dict, prefix: str, cls):
    """The dataclass ``cls`` from the ``prefix.field`` pieces of ``values`` (``Layout.unpack``)."""
    return cls(**{f.name: values[f"{prefix}.{f.name}"] for f in dataclasses.fields(cls)})


def values_of(obj, prefix: str) -> dict:
    """The ``prefix.field`` pieces of a dataclass, for ``Layout.pack``."""
    return {f"{prefix}.{f.name}": getattr(obj, f.name) for f in dataclasses.fields(obj)}


CARRY = Layout(dataclass_pieces("state", STATE_SHAPES) + dataclass_pieces("felt", FELT_SHAPES)
               + [("command_q_rad", (6,)), ("command_qd_rad_s", (6,)), ("supervising", ())],
               booleans=("felt.joint_limited", "felt.input_rejected", "supervising"))
"""A ``Carry`` as one float64 vector: the compiled step's state."""
FLAT_SIZE = CARRY.size


def pack(carry: Carry, xp=np):
    """The carry as one float64 vector (``FLAT_SIZE``,)."""
    return CARRY.pack(values_of(carry.state, "state") | values_of(carry.felt, "felt") | {
        "command_q_rad": carry.command_q_rad, "command_qd_rad_s": carry.command_qd_rad_s, "supervising": carry.supervising}, xp)


def unpack(flat, xp=np) -> Carry:
    """The carry of a flat vector (NumPy: the arrays are views into it, booleans aside)."""
    v = CARRY.unpack(flat, xp)
    return Carry(fields_of(v, "state", PlatformState), fields_of(v, "felt", StepOutput), v["command_q_rad"], v["command_qd_rad_s"], v["supervising"])
