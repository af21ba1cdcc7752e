"""What the MCA sees and is rewarded for: observation layout, reward terms, objective J.

Array code for ``numpy`` (deployment) and ``jax.numpy`` (training), like the platform model.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca import vestibular
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.platform import PlatformState, StepOutput, specific_force
from jaxmca.robot import Robot
from jaxmca.so3 import euler_zyx

OBSERVATION_LAYOUT_VERSION = 1
"""Bump when ``observation`` changes; a policy file of another version is refused."""

OBSERVATION_FIELDS = (
    ("f_ref", 3),  # m/s^2, minus (0, 0, g)
    ("omega_ref", 3),  # rad/s
    ("q", 6),  # rad, minus the neutral pose
    ("qd", 6),  # rad/s
    ("qdd", 6),  # rad/s^2
    ("head_offset", 3),  # m, r^W - r_0
    ("head_vel", 3),  # m/s, W
    ("head_acc", 3),  # m/s^2, W
    ("euler", 3),  # rad, roll pitch yaw of T^W
    ("f_felt", 3),  # m/s^2, minus (0, 0, g)
    ("omega_felt", 3),  # rad/s
)
"""The observation's parts, in order, with their sizes (what ``observation`` concatenates)."""
OBSERVATION_SIZE = sum(size for _, size in OBSERVATION_FIELDS)
_VECTOR_MIRROR, _AXIAL_MIRROR = np.array([1.0, -1.0, 1.0]), np.array([-1.0, 1.0, -1.0])
"""A vector's and an axial vector's (angular velocity, roll-pitch-yaw) signs under the left-right
mirror y -> -y of W and C."""


PERCEIVED_SIZE = 12
"""Entries ``perceived_observation`` appends to the observation where a policy observes what is perceived."""
PERCEIVED_SCALE = 10.0
"""``perceived_observation``'s unit: this many perception thresholds (``vestibular.perceived_thresholds``)."""


def observation_size(perceived: bool = False) -> int:
    """A policy's observation size: ``observation``'s 42, and ``perceived_observation``'s 12 after them if ``perceived``."""
    return OBSERVATION_SIZE + (PERCEIVED_SIZE if perceived else 0)


def mirror_signs(joint_signs, perceived: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(observation signs (42,), action signs (6,)): the mirror image of a state, its observation times
    the first, and of an action, times the second, for a robot whose mirror flips the joints by
    ``joint_signs`` (``kinematics.mirror_joint_signs``). An MCA that is fair to left and right turns
    answers the mirrored observation with the mirrored action. ``perceived``: the observation ends with
    ``perceived_observation``'s entries (54 signs)."""
    cue = np.concatenate([_VECTOR_MIRROR, _AXIAL_MIRROR])
    by_field = {"f_ref": _VECTOR_MIRROR, "omega_ref": _AXIAL_MIRROR, "q": joint_signs, "qd": joint_signs, "qdd": joint_signs,
                "head_offset": _VECTOR_MIRROR, "head_vel": _VECTOR_MIRROR, "head_acc": _VECTOR_MIRROR, "euler": _AXIAL_MIRROR,
                "f_felt": _VECTOR_MIRROR, "omega_felt": _AXIAL_MIRROR}
    obs = [np.asarray(by_field[name], dtype=np.float64) for name, _ in OBSERVATION_FIELDS]
    return np.concatenate(obs + ([np.repeat(cue, PERCEIVED_SIZE // 6)] if perceived else [])), cue


def perceived_observation(vestibular_state, xp=np):
    """The vestibular model's state (..., 6, 2) of the perceived error (felt minus reference cues, f then
    omega, ``vestibular.perceived_step``) as observation entries (..., 12), in units of ``PERCEIVED_SCALE``
    perception thresholds of their channel: the memory of what the driver has been perceiving wrongly."""
    th = xp.asarray(vestibular.perceived_thresholds(), dtype=vestibular_state.dtype)
    scaled = vestibular_state / (PERCEIVED_SCALE * th[:, None])
    return scaled.reshape(scaled.shape[:-2] + (PERCEIVED_SIZE,))
GRAVITY_C = (0.0, 0.0, GRAVITY_M_S2)
"""The specific force felt at rest, m/s^2, in the cockpit (and vehicle) frame."""


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The paper's reward ``-sum lambda_f |df| - sum lambda_omega |domega| - sum lambda_r |r - r_0|``.

    Units: lambda_f per m/s^2, lambda_omega per rad/s, lambda_r per m. The defaults weigh omega
    against f as the objective J does (0.1 per deg/s = 5.7 per rad/s, here 5).
    """

    f: float = 1.0
    omega: float = 5.0
    r: float = 1.0
    envelope_exit: float = 100.0
    """Paid once when the cockpit leaves its envelope (``jaxmca.envelope``), which ends the episode."""
    direction: float = 0.0
    """Per step, at most: the reward for felt and reference cues changing in the same direction (a
    penalty for opposite changes), the mean over the six channels of ``tanh(d_ref / s) tanh(d_felt / s)``
    with the changes ``d`` over the step and the scales ``s`` of ``DIRECTION_SCALES``. It acts on shape,
    as PCC in J does (the 2-DOF DRL MCA of Scheidel et al. penalises direction errors); 0: off."""

    perceived: float = 0.0
    """Per step: the mean over the six channels of the squared perceived error above its threshold, in
    threshold units (the vestibular model of felt minus reference cues, ``vestibular``; the per-sample
    error whose RMS over a drive is the perception score's numerator, ``metrics.perception``): the reward
    a driver would choose. 0: off (the paper's reward)."""

    def replace(self, **changes) -> "RewardWeights":
        return dataclasses.replace(self, **changes)


REWARD_TERMS = ("f", "omega", "r", "envelope", "direction", "perceived")
"""The names of ``reward_terms``' terms (logged as ``reward/<name>``)."""
DIRECTION_SCALES = (0.01, 0.01, 0.01, 0.001, 0.001, 0.001)
"""Change per 12 ms step at which the direction term counts a cue as moving one way (tanh's unit):
f in m/s^2 (0.01 per step: a jerk of 0.8 m/s^3), omega in rad/s (0.001: 0.08 rad/s^2); smaller
changes count in proportion, so numerical noise of a platform at rest counts for nothing."""


def fixed_scale(robot: Robot, xp=np):
    """Per-entry divisors (42,) that bring each observation to order 1 before the running normaliser."""
    lim = robot.limits
    parts = [
        xp.full(3, 5.0),
        xp.full(3, 0.5),
        xp.full(6, 1.0),
        xp.asarray(lim.qd_max_rad_s),
        xp.asarray(lim.qdd_max_rad_s2),
        xp.full(3, 0.3),
        xp.full(3, 0.5),
        xp.full(3, 5.0),
        xp.full(3, 0.3),
        xp.full(3, 5.0),
        xp.full(3, 0.5),
    ]
    return xp.concatenate(parts)


def observation(robot: Robot, head_origin_m, state: PlatformState, felt: StepOutput, f_ref, omega_ref, xp=np):
    """The observation (..., 42): the references to produce now and the platform after the last step."""
    g = xp.asarray(GRAVITY_C)
    raw = xp.concatenate(
        [
            f_ref - g,
            omega_ref,
            state.q_rad - robot.q_neutral_rad,
            state.qd_rad_s,
            state.qdd_rad_s2,
            state.head_pos_m - head_origin_m,
            state.head_vel_m_s,
            state.head_acc_m_s2,
            felt.euler_rad,
            felt.specific_force_m_s2 - g,
            felt.omega_rad_s,
        ],
        axis=-1,
    )
    return raw / fixed_scale(robot, xp)


def observation_parts(robot: Robot, obs, xp=np) -> dict:
    """The observation ``obs`` (..., 42) back in its units, by the names of ``OBSERVATION_FIELDS``."""
    raw = obs * fixed_scale(robot, xp)
    parts, start = {}, 0
    for name, size in OBSERVATION_FIELDS:
        parts[name] = raw[..., start:start + size]
        start += size
    return parts


def reward_terms(weights: RewardWeights, head_origin_m, state: PlatformState, felt: StepOutput, f_ref, omega_ref, xp=np,
                 left_envelope=False, previous=None, perceived_error=None):
    """The reward terms, by name; the reward is their sum. ``left_envelope``: this step took the cockpit
    out of its envelope (the termination penalty). ``previous``: ``(felt_before, ref_before)``, the
    StepOutput and the reference cues (..., 6) of the step before, for the direction term (None: 0).
    ``perceived_error``: the vestibular model's output (..., 6) for felt minus reference cues after this
    step (``vestibular.perceived_step``), for the perceived term (None: 0)."""
    terms = {
        "f": -weights.f * xp.abs(f_ref - felt.specific_force_m_s2).sum(axis=-1),
        "omega": -weights.omega * xp.abs(omega_ref - felt.omega_rad_s).sum(axis=-1),
        "r": -weights.r * xp.abs(state.head_pos_m - head_origin_m).sum(axis=-1),
        "envelope": -weights.envelope_exit * xp.asarray(left_envelope, dtype=state.head_pos_m.dtype),
        "direction": xp.zeros_like(state.head_pos_m[..., 0]),
    }
    terms["perceived"] = xp.zeros_like(state.head_pos_m[..., 0])
    if perceived_error is not None:
        th = xp.asarray(vestibular.perceived_thresholds())
        excess = xp.maximum(xp.abs(perceived_error) - th, 0.0) / th
        terms["perceived"] = -weights.perceived * xp.mean(excess * excess, axis=-1)
    if previous is not None:
        felt_before, ref_before = previous
        scales = xp.asarray(DIRECTION_SCALES)
        d_ref = xp.concatenate([f_ref, omega_ref], axis=-1) - ref_before
        d_felt = xp.concatenate([felt.specific_force_m_s2 - felt_before.specific_force_m_s2, felt.omega_rad_s - felt_before.omega_rad_s], axis=-1)
        terms["direction"] = weights.direction * xp.mean(xp.tanh(d_ref / scales) * xp.tanh(d_felt / scales), axis=-1)
    return terms


def rest_output(robot: Robot, state: PlatformState, xp=np) -> StepOutput:
    """What is felt on the platform at rest (before the first step)."""
    zeros3 = xp.zeros_like(state.head_pos_m)
    return StepOutput(
        specific_force_m_s2=specific_force(state.head_rot, state.head_acc_m_s2, xp),
        omega_rad_s=zeros3,
        euler_rad=euler_zyx(state.head_rot, xp),
        joint_limited=xp.zeros_like(state.q_rad) > 1.0,
        input_rejected=xp.zeros_like(state.q_rad[..., 0]) > 1.0,
    )
