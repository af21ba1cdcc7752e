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
import math

import numpy as np

from jaxmca import platform
from jaxmca.arrays import matmul, matvec
from jaxmca.constants import GRAVITY_M_S2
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
    attitude_angles = angles + xp.concatenate([tilt, xp.zeros_like(tilt[..., :1])], axis=-1)
    attitude = rot_zyx(attitude_angles, xp)
    omega_w = matvec(attitude, omega_high + xp.concatenate([tilt_rate, xp.zeros_like(tilt_rate[..., :1])], axis=-1), xp)

    # Translational channel: in W through the attitude, high-pass, integrate twice.
    acc_in = matvec(attitude, f_scaled, xp)
    acc, hp_state = filter_step(*coeffs["hp_f"], state.hp_f, acc_in, xp)
    vel = state.head_offset_vel_m_s + acc * dt_s
    offset = state.head_offset_m + vel * dt_s
    new_state = WashoutState(hp_state, vel, offset, lp_state, tilt, rot_state, angles)
    return new_state, (offset, vel, attitude, omega_w)


class WashoutMCA:
    """Classical washout through the platform model, one NumPy step per 12 ms (like ``NumpyMCA``)."""

    def __init__(self, params: WashoutParams, robot, config: platform.PlatformConfig):
        self.params, self.robot, self.config = params, robot, config
        self.coeffs = coefficients(params, config.dt_s)
        self.supervisor = None
        """A ``jaxmca.deploy.supervisor.Supervisor`` (None: none), as for ``NumpyMCA``."""
        self.reset()

    def reset(self) -> None:
        self.filters = initial_state()
        self.state = platform.initial_state(self.robot, self.config)
        self.head_origin_m, self.head_rot0 = self.state.head_pos_m, self.state.head_rot
        self.command_q_rad = self.state.q_rad
        if self.supervisor is not None:
            self.supervisor.reset()

    def step(self, f_ref, omega_ref, measured_q=None):
        """One step: references in the vehicle frame -> ``deploy.Command`` (``measured_q`` is ignored:
        the washout runs open loop on its own model)."""
        self.filters, (offset, vel, attitude, omega_w) = washout_step(
            self.params, self.coeffs, self.config.dt_s, self.filters, np.asarray(f_ref, dtype=np.float64), np.asarray(omega_ref, dtype=np.float64)
        )
        previous = self.state
        self.state, felt = platform.step_pose(
            self.robot, self.config, previous, self.head_origin_m + offset, attitude @ self.head_rot0, vel, omega_w
        )
        supervised = False
        if self.supervisor is not None:
            self.state, felt, supervised = self.supervisor.filter(previous, self.state, felt)
        self.command_q_rad = self.state.q_rad
        s = self.state
        return Command(s.q_rad, felt.specific_force_m_s2, felt.omega_rad_s, s.head_pos_m, s.head_rot, bool(felt.input_rejected), False, supervised)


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
