"""A washout written as state feedback in the policy's own action space (array code, numpy and jax.numpy).

The classical washout (``washout.py``) is a filter with its own states, followed by a pose follower; a
memoryless policy cannot reproduce it from what it observes, and cloned, it drifts (measured: the clone
scored worse than zero motion). This washout is memoryless: its action (jerk and angular acceleration in
C, per unit of the platform's action scales) is a function of the policy's observation alone:

- translational, per axis in W: ``jerk = acc_rate (a* - a) - vel_gain v - pos_gain p`` with
  ``a* = T (k_f (f_ref - g))``, ``k_f = (k_f_x, k_f_y, k_f_z)``: the head's acceleration follows the scaled specific force with a lag,
  and the velocity and position springs wash it out (the closed loop is a high-pass);
- tilt coordination: the pitch and roll that align gravity with ``(k_tilt_pitch f_x, k_tilt_roll f_y)``
  (``asin``, at most ``tilt_max_rad``), approached at ``tilt_gain_1_s`` per second of error, at most
  ``tilt_rate_max_rad_s``;
- rotational: ``(k_omega_roll, k_omega_pitch, k_omega_yaw) omega_ref`` added to the tilt rates, yaw pulled back
  at ``yaw_return_1_s + yaw_return_cubic_1_s_rad2 yaw^2`` (weak near neutral, so a sustained yaw rate is
  felt for seconds; strong towards the envelope's yaw bound);
  the angular velocity follows that wanted rate, ``alpha = omega_rate_1_s (omega* - omega)``;
- jerk and angular acceleration within ``jerk_max_m_s3`` and ``ang_acc_max_rad_s2``, which the arm
  follows without its joint limiter acting.

So a policy network can represent it exactly, behaviour cloning of it is exact up to the fit, and its
clone corrects from any state as the teacher does: the warm start of ``jaxmca.warm_start``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jaxmca import cueing
from jaxmca.arrays import matvec
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.records import NumberRecord
from jaxmca.so3 import rot_zyx


@dataclasses.dataclass(frozen=True)
class FeedbackWashoutParams(NumberRecord):
    """Gains of the feedback washout; f gains dimensionless, rates in 1/s (per s^2, s^3 as named)."""

    record_name = "feedback washout parameters"

    k_f_x: float = 0.3
    k_f_y: float = 0.3
    k_f_z: float = 0.3
    acc_rate_1_s: float = 8.0
    vel_gain_1_s2: float = 30.0
    pos_gain_1_s3: float = 40.0
    k_tilt_pitch: float = 0.3
    """Share of the reference f_x that the cockpit's pitch renders through gravity (tilt coordination)."""
    k_tilt_roll: float = 0.3
    """Share of the reference f_y that its roll renders."""
    tilt_gain_1_s: float = 2.0
    tilt_rate_max_rad_s: float = math.radians(6.0)
    tilt_max_rad: float = math.radians(20.0)
    k_omega_roll: float = 0.3
    """Gain on the reference roll rate."""
    k_omega_pitch: float = 0.3
    """Gain on the reference pitch rate."""
    k_omega_yaw: float = 0.3
    """Gain on the reference yaw rate."""
    yaw_return_1_s: float = 1.0
    yaw_return_cubic_1_s_rad2: float = 0.0
    """The yaw return's growth with the yaw excursion: at yaw ``psi`` (rad) it pulls back at
    ``yaw_return_1_s + yaw_return_cubic_1_s_rad2 psi^2`` per second."""
    omega_rate_1_s: float = 10.0
    jerk_max_m_s3: float = 5.0
    """Largest jerk per axis: what the arm follows without its joint limiter acting."""
    ang_acc_max_rad_s2: float = 0.2
    """Largest angular acceleration per axis (the wrist's A4 accelerates at 0.56 rad/s^2 at most, and a
    rotation about the head moves the wrist)."""

    @classmethod
    def from_dict(cls, values: dict):
        """From JSON; a gain that files before 2026-12-17 shared between two axes (``SHARED_GAINS``) sets both."""
        values = dict(values)
        for shared, axes in SHARED_GAINS.items():
            if shared in values:
                value = values.pop(shared)
                values |= {axis: value for axis in axes if axis not in values}
        return super().from_dict(values)


SHARED_GAINS = {"k_f_xy": ("k_f_x", "k_f_y"), "k_tilt": ("k_tilt_pitch", "k_tilt_roll"), "k_omega": ("k_omega_roll", "k_omega_pitch")}
"""Gains that teacher files and runs' ``warm_start.json`` before 2026-12-17 held once for two axes."""


def action(params: FeedbackWashoutParams, jerk_scale_m_s3, ang_acc_scale_rad_s2, f_ref_minus_g, omega_ref, head_offset_m, head_vel_m_s,
           head_acc_m_s2, euler_rad, omega_felt_rad_s, xp=np):
    """The DRL action (..., 6) in [-1, 1]: the observation's parts (``cueing.OBSERVATION_FIELDS``, unscaled)
    in, jerk and angular acceleration in C per unit of the platform's action scales out."""
    p = params
    rot = rot_zyx(euler_rad, xp)  # C to W (the neutral cockpit is aligned with W)
    gain = xp.stack([p.k_f_x, p.k_f_y, p.k_f_z])
    acc_wanted = matvec(rot, gain * f_ref_minus_g, xp)
    jerk_w = p.acc_rate_1_s * (acc_wanted - head_acc_m_s2) - p.vel_gain_1_s2 * head_vel_m_s - p.pos_gain_1_s3 * head_offset_m
    jerk_w = xp.clip(jerk_w, -p.jerk_max_m_s3, p.jerk_max_m_s3)
    sin_max = xp.sin(p.tilt_max_rad)
    roll = xp.arcsin(xp.clip(p.k_tilt_roll * f_ref_minus_g[..., 1] / GRAVITY_M_S2, -sin_max, sin_max))
    pitch = -xp.arcsin(xp.clip(p.k_tilt_pitch * f_ref_minus_g[..., 0] / GRAVITY_M_S2, -sin_max, sin_max))
    tilt_error = xp.stack([roll - euler_rad[..., 0], pitch - euler_rad[..., 1]], axis=-1)
    tilt_rate = xp.clip(p.tilt_gain_1_s * tilt_error, -p.tilt_rate_max_rad_s, p.tilt_rate_max_rad_s)
    yaw = euler_rad[..., 2:3]
    yaw_rate = -(p.yaw_return_1_s + p.yaw_return_cubic_1_s_rad2 * yaw * yaw) * yaw
    k_omega = xp.stack([p.k_omega_roll, p.k_omega_pitch, p.k_omega_yaw])
    omega_wanted = k_omega * omega_ref + xp.concatenate([tilt_rate, yaw_rate], axis=-1)
    ang_acc = xp.clip(p.omega_rate_1_s * (omega_wanted - omega_felt_rad_s), -p.ang_acc_max_rad_s2, p.ang_acc_max_rad_s2)
    jerk_c = matvec(xp.swapaxes(rot, -1, -2), jerk_w, xp)
    out = xp.concatenate([jerk_c / jerk_scale_m_s3, ang_acc / ang_acc_scale_rad_s2], axis=-1)
    return xp.clip(out, -1.0, 1.0)


def action_from_observation(params: FeedbackWashoutParams, robot, platform_config, obs, xp=np):
    """The action (..., 6) for the policy's observation (..., 42) (``cueing.observation``) of ``robot``
    on a platform with ``platform_config``'s action scales: what a clone imitates and what a residual
    policy adds to."""
    o = cueing.observation_parts(robot, obs, xp)
    return action(params, platform_config.jerk_scale_m_s3, platform_config.ang_acc_scale_rad_s2, o["f_ref"], o["omega_ref"],
                  o["head_offset"], o["head_vel"], o["head_acc"], o["euler"], o["omega_felt"], xp)
