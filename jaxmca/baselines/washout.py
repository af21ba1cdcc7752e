"""Classical washout (after Reid and Nahon), array code for numpy (real time) and jax.numpy (tuning).

Every 12 ms, from the reference specific force f (m/s^2) and angular velocity omega (rad/s) in the
vehicle frame:

- translational channel: ``a = T (k_f * clip(f - g))`` (the scaled, limited specific force less gravity,
  in W through the commanded attitude T), high-passed per axis by ``s^2 / (s^2 + 2 zeta w s + w^2)``
  times ``s / (s + w_b)`` (third order: the head returns to its neutral position after a sustained
  input; ``w_b = 0`` is the second-order filter), integrated twice to the head offset and velocity;
- tilt coordination: the same scaled f_x, f_y (times ``k_tilt_ratio``, 1 by default) low-passed by
  ``w^2 / (s^2 + 2 w s + w^2)`` and turned into the roll and pitch that align gravity with them
  (``roll = asin(f_y / g)``, ``pitch = -asin(f_x / g)``,
  within ``tilt_max_rad``), their rate limited to ``tilt_rate_max_rad_s`` (the perception threshold);
- rotational channel: ``k_omega * clip(omega)`` high-passed by ``s / (s + w_r)``, integrated to roll,
  pitch, yaw (small angles: Euler rates = body rates) and added to the tilt.

The filters are the bilinear (Tustin) transforms of those transfer functions, so a high-pass has its DC
gain exactly 0. The result is a suggested head pose and its twist for ``platform.step_pose``, which
solves the IK and applies every joint limit, as the paper post-processes its CW.
"""

from __future__ import annotations

import dataclasses
import gzip
import math
import os

import numpy as np

from jaxmca import platform
from jaxmca.arrays import matmul, matvec
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.deploy import online
from jaxmca.deploy.mca import Command
from jaxmca.filters import discrete_filter, filter_step
from jaxmca.records import NumberRecord
from jaxmca.so3 import rot_zyx

_G_C = np.array([0.0, 0.0, GRAVITY_M_S2])
_TILT_FROM_XY = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclasses.dataclass(frozen=True)
class WashoutParams(NumberRecord):
    """Classical-washout parameters; gains are dimensionless, frequencies in rad/s."""

    record_name = "washout parameters"

    k_f_xy: float = 0.6
    """Gain on f - g in x and y (TU Delft SRS: 0.6)."""
    k_f_z: float = 0.5
    k_omega: float = 0.6
    f_limit_m_s2: float = 5.0
    """Clip of the scaled f - g per axis."""
    omega_limit_rad_s: float = 0.5
    """Clip of the scaled omega per axis."""
    hp_f_omega_xy_rad_s: float = 1.0
    """Natural frequency of the translational high-pass in x and y (SRS: 0.8-1.0)."""
    hp_f_omega_z_rad_s: float = 1.0
    hp_f_zeta: float = 1.0
    hp_f_break_rad_s: float = 0.2
    """The third-order term s / (s + w_b) of the translational high-pass (0: second order)."""
    lp_tilt_omega_rad_s: float = 2.0
    """Natural frequency of the tilt-coordination low-pass (critically damped; SRS: 2)."""
    tilt_rate_max_rad_s: float = math.radians(3.0)
    """Tilt-rate limit: about the perception threshold of 3 deg/s."""
    tilt_max_rad: float = math.radians(20.0)
    """Largest tilt-coordination roll and pitch."""
    k_tilt_ratio: float = 1.0
    """Tilt coordination renders this times the translational channel's scaled f_x, f_y (1: the same
    gain, the textbook washout; files without the field mean 1)."""
    hp_omega_rad_s: float = 1.0
    """Break frequency of the rotational first-order high-pass."""


@dataclasses.dataclass(frozen=True)
class WashoutState:
    """The filters' states and integrators (leading batch axes allowed)."""

    hp_f: np.ndarray  # (..., 3, 3) translational high-pass, per axis
    head_offset_vel_m_s: np.ndarray  # (..., 3) W
    head_offset_m: np.ndarray  # (..., 3) W, from the neutral head position
    lp_tilt: np.ndarray  # (..., 2, 2) tilt low-pass, x and y
    tilt_rad: np.ndarray  # (..., 2) roll, pitch of tilt coordination
    hp_omega: np.ndarray  # (..., 3, 1) rotational high-pass
    angles_rad: np.ndarray  # (..., 3) integrated rotational channel (roll, pitch, yaw)


def initial_state(xp=np, dtype=np.float64) -> WashoutState:
    z = lambda *shape: xp.zeros(shape, dtype=dtype)  # noqa: E731
    return WashoutState(z(3, 3), z(3), z(3), z(2, 2), z(2), z(3, 1), z(3))


def coefficients(params: WashoutParams, dt_s: float, xp=np) -> dict:
    """The filters' discrete coefficients (leaves may be traced: the tuner differentiates nothing, but
    vmaps over parameter sets)."""
    p = params
    w = xp.stack([p.hp_f_omega_xy_rad_s, p.hp_f_omega_xy_rad_s, p.hp_f_omega_z_rad_s])
    wb, zeta = p.hp_f_break_rad_s + 0.0 * w, p.hp_f_zeta + 0.0 * w
    zero, one = 0.0 * w, 1.0 + 0.0 * w
    hp_num = xp.stack([zero, zero, zero, one], axis=-1)
    hp_den = xp.stack([w * w * wb, w * w + 2.0 * zeta * w * wb, 2.0 * zeta * w + wb, one], axis=-1)
    wt = p.lp_tilt_omega_rad_s + 0.0 * w[:2]
    lp_num = xp.stack([wt * wt, 0.0 * wt, 0.0 * wt], axis=-1)
    lp_den = xp.stack([wt * wt, 2.0 * wt, 1.0 + 0.0 * wt], axis=-1)
    wr = p.hp_omega_rad_s + 0.0 * w
    rot_num, rot_den = xp.stack([zero, one], axis=-1), xp.stack([wr, one], axis=-1)
    return {
        "hp_f": discrete_filter(hp_num, hp_den, dt_s, xp),
        "lp_tilt": discrete_filter(lp_num, lp_den, dt_s, xp),
        "hp_omega": discrete_filter(rot_num, rot_den, dt_s, xp),
    }


def washout_step(params: WashoutParams, coeffs: dict, dt_s: float, state: WashoutState, f_ref, omega_ref, xp=np):
    """One 12 ms step of the filters. Returns the new state and the suggested head pose relative to
    neutral: offset (..., 3) m and its velocity (..., 3) m/s in W, attitude (..., 3, 3) (rotation of C
    relative to its neutral orientation, in W) and its angular velocity (..., 3) rad/s in W."""
    p = params
    gain = xp.stack([p.k_f_xy, p.k_f_xy, p.k_f_z])
    f_scaled = xp.clip(gain * (f_ref - _G_C), -p.f_limit_m_s2, p.f_limit_m_s2)
    omega_scaled = xp.clip(p.k_omega * omega_ref, -p.omega_limit_rad_s, p.omega_limit_rad_s)

    # Tilt coordination: low-pass, the angles that align gravity with f, rate limited.
    f_low, lp_state = filter_step(*coeffs["lp_tilt"], state.lp_tilt, f_scaled[..., :2], xp)
    sin_max = xp.sin(p.tilt_max_rad)
    aligned = xp.arcsin(xp.clip(p.k_tilt_ratio * f_low / GRAVITY_M_S2, -sin_max, sin_max))  # from (f_x, f_y)
    wanted = matmul(aligned, _TILT_FROM_XY, xp)  # (roll, pitch) = (asin f_y/g, -asin f_x/g)
    step = p.tilt_rate_max_rad_s * dt_s
    tilt = state.tilt_rad + xp.clip(wanted - state.tilt_rad, -step, step)
    tilt_rate = (tilt - state.tilt_rad) / dt_s

    # Rotational channel: high-pass, integrate, add the tilt.
    omega_high, rot_state = filter_step(*coeffs["hp_omega"], state.hp_omega, omega_scaled, xp)
    angles = state.angles_rad + omega_high * dt_s
    attitude = _attitude(angles, tilt, xp)
    omega_w = matvec(attitude, omega_high + xp.concatenate([tilt_rate, xp.zeros_like(tilt_rate[..., :1])], axis=-1), xp)

    # Translational channel: in W through the attitude, high-pass, integrate twice.
    acc_in = matvec(attitude, f_scaled, xp)
    acc, hp_state = filter_step(*coeffs["hp_f"], state.hp_f, acc_in, xp)
    vel = state.head_offset_vel_m_s + acc * dt_s
    offset = state.head_offset_m + vel * dt_s
    new_state = WashoutState(hp_state, vel, offset, lp_state, tilt, rot_state, angles)
    return new_state, (offset, vel, attitude, omega_w)


def _attitude(angles_rad, tilt_rad, xp):
    """The suggested attitude (..., 3, 3): the rotational channel's angles plus the tilt's roll and pitch."""
    return rot_zyx(angles_rad + xp.concatenate([tilt_rad, xp.zeros_like(tilt_rad[..., :1])], axis=-1), xp)


def suggested_pose(state: WashoutState, xp=np):
    """The head pose relative to neutral of the filters' last step, as ``washout_step`` returned it: offset
    (..., 3) m in W and attitude (..., 3, 3) (of C relative to its neutral orientation, in W)."""
    return state.head_offset_m, _attitude(state.angles_rad, state.tilt_rad, xp)


WASHOUT_SHAPES = {"hp_f": (3, 3), "head_offset_vel_m_s": (3,), "head_offset_m": (3,), "lp_tilt": (2, 2), "tilt_rad": (2,),
                  "hp_omega": (3, 1), "angles_rad": (3,)}
"""The shape of each ``WashoutState`` field of one washout."""
CARRY = online.Layout(online.dataclass_pieces("filters", WASHOUT_SHAPES) + online.dataclass_pieces("state", online.STATE_SHAPES)
                      + [("supervising", ())], booleans=("supervising",))
"""The compiled washout's state as one float64 vector: its filters, the platform model, the supervisor's flag."""
FELT = online.Layout(online.dataclass_pieces("felt", online.FELT_SHAPES), booleans=("felt.joint_limited", "felt.input_rejected"))
PARAM_NAMES = tuple(f.name for f in dataclasses.fields(WashoutParams))
COMPILED_FUNCTION = "jaxmca_washout_step"
COMPILED_SOURCE = os.path.join(os.path.dirname(__file__), "washout_step.c.gz")
"""The compiled washout step of the KR 500 with the default platform settings and supervisor (any
parameters: they are an input), generated by ``compiled_source`` (``python scripts/compiled_sources.py
--write``); its first line names the fingerprint of what it bakes in."""


def online_step(params: WashoutParams, coeffs: dict, robot, config, supervisor, head_origin_m, head_rot0, filters: WashoutState,
                state, supervising, f_ref, omega_ref, xp=np, supervisor_on=True, joint_weights=None, task_weights=None,
                stop_deceleration_rad_s2=None):
    """One 12 ms step of the washout MCA (pure, numpy or jax.numpy): the filters, the platform following the
    suggested pose (``platform.step_pose``, its IK weighted by ``joint_weights`` and ``task_weights``, its braking towards the
    joint limits ``stop_deceleration_rad_s2``, where given), the supervisor (None:
    none) where it has control. Returns the filters, the platform state, what the driver feels and whether the
    supervisor has control."""
    filters, (offset, vel, attitude, omega_w) = washout_step(params, coeffs, config.dt_s, filters, f_ref, omega_ref, xp)
    proposed, felt = platform.step_pose(robot, config, state, head_origin_m + offset, matmul(attitude, head_rot0, xp), vel, omega_w, xp=xp,
                                        joint_weights=joint_weights, task_weights=task_weights, stop_deceleration_rad_s2=stop_deceleration_rad_s2)
    if supervisor is not None:
        supervising, proposed, felt = supervisor.apply(supervising, state, proposed, felt, True, xp, supervisor_on)
    return filters, proposed, felt, supervising


def _fingerprint(robot, config, supervisor) -> str:
    from jaxmca.deploy import compiled

    return compiled.digest(compiled.model_record(robot, config) | {"supervisor": compiled.supervisor_settings(supervisor)})


def compiled_source(robot, config: platform.PlatformConfig) -> str:
    """C source of ``online_step`` with the default supervisor, the parameters an input (build time: needs
    JAX): ``void jaxmca_washout_step(in, out)`` with in = (carry (``CARRY``), references (6), parameters
    (``PARAM_NAMES``), flags (1: the supervisor on), then (b, a) of each of ``FILTERS``, computed in NumPy
    as the NumPy step's) and out = (carry, felt (``FELT``))."""
    import jax.numpy as jnp

    from jaxmca import codegen
    from jaxmca.deploy.supervisor import Supervisor

    supervisor = Supervisor(robot, config)
    start = platform.initial_state(robot, config)

    def step(flat, refs, param_values, flags, *coeffs):
        p = WashoutParams(**{name: param_values[i] for i, name in enumerate(PARAM_NAMES)})
        v = CARRY.unpack(flat, jnp)
        filters, state, felt, supervising = online_step(
            p, dict(zip(FILTERS, zip(coeffs[::2], coeffs[1::2]))), robot, config, supervisor, start.head_pos_m, start.head_rot,
            online.fields_of(v, "filters", WashoutState), online.fields_of(v, "state", platform.PlatformState), v["supervising"],
            refs[:3], refs[3:], jnp, flags[0] > 0.5)
        carry = online.values_of(filters, "filters") | online.values_of(state, "state") | {"supervising": supervising}
        return CARRY.pack(carry, jnp), FELT.pack(online.values_of(felt, "felt"), jnp)

    args = [_pack(initial_state(), start, False), np.zeros(6), _param_vector(WashoutParams()), np.zeros(1),
            *_coefficient_arrays(coefficients(WashoutParams(), config.dt_s))]
    return f"/* fingerprint: {_fingerprint(robot, config, supervisor)} */\n" + codegen.c_source(step, args, COMPILED_FUNCTION)


def _pack(filters, state, supervising) -> np.ndarray:
    return CARRY.pack(online.values_of(filters, "filters") | online.values_of(state, "state") | {"supervising": supervising})


FILTERS = ("hp_f", "lp_tilt", "hp_omega")
"""The filters of ``coefficients``, in the order the compiled step takes their (b, a)."""


def _coefficient_arrays(coeffs: dict) -> list:
    return [np.ascontiguousarray(x, dtype=np.float64) for name in FILTERS for x in coeffs[name]]


def _param_vector(params: WashoutParams) -> np.ndarray:
    return np.array([float(getattr(params, name)) for name in PARAM_NAMES])


def _shipped_source(robot, config, supervisor):
    """The shipped compiled washout's source if it was generated for this robot, platform and supervisor."""
    from jaxmca.deploy import compiled

    try:
        with gzip.open(COMPILED_SOURCE, "rt") as f:
            source = f.read()
    except OSError as e:
        raise compiled.CompiledStepError(f"{COMPILED_SOURCE}: cannot read the compiled washout ({e})") from None
    if not source.startswith(f"/* fingerprint: {_fingerprint(robot, config, supervisor)} */"):
        raise compiled.CompiledStepMismatch("the shipped compiled washout was generated for another robot, platform or supervisor")
    return source


def _copy_state(fast, reference) -> None:
    fast.filters, fast.state = reference.filters, reference.state


class WashoutMCA:
    """Classical washout through the platform model, one step per 12 ms (like ``NumpyMCA``).

    ``backend``: "compiled" (default: ``COMPILED_SOURCE``, for the KR 500 with the default platform settings and
    supervisor; elsewhere, or without a compiler, a warning and NumPy) or "numpy" (``online_step``, the reference)."""

    closed_loop = False
    """It runs open loop on its own model (``step`` ignores ``measured_q``)."""

    def __init__(self, params: WashoutParams, robot, config: platform.PlatformConfig, backend: str = "compiled"):
        from jaxmca.deploy import compiled
        from jaxmca.deploy.mca import BACKENDS, fall_back, passes_self_test
        from jaxmca.deploy.supervisor import Supervisor

        if backend not in BACKENDS:
            raise ValueError(f"backend {backend!r}: choose one of {', '.join(BACKENDS)}")
        self.params, self.robot, self.config = params, robot, config
        self.coeffs = coefficients(params, config.dt_s)
        self._supervisor = None
        self._compiled = None
        if backend == "compiled":
            try:
                self._carry, self._felt = np.zeros(CARRY.size), np.zeros(FELT.size)
                self._flags = np.zeros(1)
                self._refs = np.zeros(6)
                self._compiled = compiled.CFunction(_shipped_source(robot, config, Supervisor(robot, config)), COMPILED_FUNCTION,
                                                    [self._carry, self._refs, _param_vector(params), self._flags, *_coefficient_arrays(self.coeffs)],
                                                    [self._carry, self._felt])
            except compiled.CompiledStepError as e:
                fall_back(f"washout: {e}", can_require=not isinstance(e, compiled.CompiledStepMismatch))
        self.reset()
        wild = np.array([30.0, -30.0, 40.0, 2.0, -2.0, 2.0])  # references that make the supervisor act
        if self._compiled is not None and not passes_self_test(self, WashoutMCA(params, robot, config, backend="numpy"),
                                                               lambda mca: mca.step(wild[:3], wild[3:]), _copy_state, "washout: the compiled step"):
            self._compiled = None

    @property
    def backend(self) -> str:
        """The step that runs: "compiled" or "numpy"."""
        return "numpy" if self._compiled is None else "compiled"

    @property
    def supervisor(self):
        """A ``jaxmca.deploy.supervisor.Supervisor`` (None: none), as for ``NumpyMCA``."""
        return self._supervisor

    @supervisor.setter
    def supervisor(self, supervisor) -> None:
        from jaxmca.deploy import compiled
        from jaxmca.deploy.mca import fall_back
        from jaxmca.deploy.supervisor import Supervisor

        if self._compiled is not None and supervisor is not None and (
                compiled.supervisor_settings(supervisor) != compiled.supervisor_settings(Supervisor(self.robot, self.config))):
            fall_back("the compiled washout bakes in the default supervisor settings, not these")
            filters, state = self.filters, self.state
            self._compiled = None
            self._filters, self._state = filters, state
        self._supervisor = supervisor

    @property
    def state(self):
        """The platform model after the last step (``PlatformState``)."""
        if self._compiled is None:
            return self._state
        return online.fields_of(CARRY.unpack(self._carry.copy()), "state", platform.PlatformState)

    @state.setter
    def state(self, state) -> None:
        if self._compiled is None:
            self._state = state
        else:
            self._carry[:] = _pack(self.filters, state, self._carry[_SUPERVISING] > 0.5)

    @property
    def filters(self) -> WashoutState:
        """The washout's filters after the last step."""
        if self._compiled is None:
            return self._filters
        return online.fields_of(CARRY.unpack(self._carry.copy()), "filters", WashoutState)

    @filters.setter
    def filters(self, filters: WashoutState) -> None:
        if self._compiled is None:
            self._filters = filters
        else:
            self._carry[:] = _pack(filters, self.state, self._carry[_SUPERVISING] > 0.5)

    def reset(self) -> None:
        start = platform.initial_state(self.robot, self.config)
        self.head_origin_m, self.head_rot0 = start.head_pos_m, start.head_rot
        if self._compiled is None:
            self._filters, self._state = initial_state(), start
        else:
            self._carry[:] = _pack(initial_state(), start, False)
        self.command_q_rad = start.q_rad
        if self._supervisor is not None:
            self._supervisor.reset()

    def step(self, f_ref, omega_ref, measured_q=None):
        """One step: references in the vehicle frame -> ``deploy.Command`` (``measured_q`` is ignored:
        the washout runs open loop on its own model)."""
        supervisor = self._supervisor
        active = supervisor is not None and supervisor.active
        if self._compiled is None:
            self._filters, self._state, felt, supervised = online_step(
                self.params, self.coeffs, self.robot, self.config, supervisor, self.head_origin_m, self.head_rot0, self._filters, self._state,
                active, np.asarray(f_ref, dtype=np.float64), np.asarray(omega_ref, dtype=np.float64))
            s = self._state
            q, f, omega, pos, rot, rejected = s.q_rad, felt.specific_force_m_s2, felt.omega_rad_s, s.head_pos_m, s.head_rot, bool(felt.input_rejected)
        else:
            flat, out = self._carry, self._felt
            flat[_SUPERVISING] = active
            self._refs[:3], self._refs[3:] = f_ref, omega_ref
            self._flags[0] = supervisor is not None
            self._compiled()
            q, f, omega = flat[_Q].copy(), out[_FORCE].copy(), out[_OMEGA].copy()
            pos, rot, rejected = flat[_POS].copy(), flat[_ROT].reshape(3, 3).copy(), bool(out[_REJECTED] > 0.5)
            supervised = bool(flat[_SUPERVISING] > 0.5)
        supervised = bool(supervised)
        if supervisor is not None:
            supervisor.active = supervised
            supervisor.steps_acted += supervised
        self.command_q_rad = q
        return Command(q, f, omega, pos, rot, rejected, False, supervised)


_SUPERVISING = CARRY.slice("supervising").start
_Q, _POS, _ROT = (CARRY.slice(f"state.{name}") for name in ("q_rad", "head_pos_m", "head_rot"))
_FORCE, _OMEGA = FELT.slice("felt.specific_force_m_s2"), FELT.slice("felt.omega_rad_s")
_REJECTED = FELT.slice("felt.input_rejected").start


def register_jax_pytrees() -> None:
    """Register ``WashoutParams`` and ``WashoutState`` as JAX pytrees (once; the NumPy path never needs it)."""
    from jaxmca import jax_backend

    jax_backend.register_dataclasses(WashoutParams, WashoutState)


def rollout(robot, config: platform.PlatformConfig, params: WashoutParams, references):
    """JAX: the felt cues (T, 6) and joints (T, 6) of the washout through the platform model over one
    drive (T, 6), as one ``lax.scan`` (vmap it over drives and parameter sets)."""
    import jax
    import jax.numpy as jnp

    from jaxmca import jax_backend as jb

    register_jax_pytrees()
    coeffs = coefficients(params, config.dt_s, jnp)
    start = jb.initial_state(robot, config)
    origin, rot0 = start.head_pos_m, start.head_rot

    def body(carry, ref):
        filters, plat = carry
        filters, (offset, vel, attitude, omega_w) = washout_step(params, coeffs, config.dt_s, filters, ref[:3], ref[3:], jnp)
        plat, felt = jb.step_pose(robot, config, plat, origin + offset, attitude @ rot0, vel, omega_w)
        return (filters, plat), (jnp.concatenate([felt.specific_force_m_s2, felt.omega_rad_s]), plat.q_rad)

    _, (felt, q) = jax.lax.scan(body, (initial_state(jnp, references.dtype), start), references)
    return felt, q
