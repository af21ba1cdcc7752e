"""The cockpit envelope: where a passenger may be taken, beyond the joint limits (array code for numpy
and jax.numpy).

Joint limits keep the robot whole; they do not keep the driver upright: every joint inside its range,
the cockpit can still be rolled past upside down. The envelope bounds what the passenger feels and
where the head goes, relative to the neutral pose:

- roll and pitch of the cockpit (``euler_zyx`` of ``T_0^T T``): ``tilt_max_rad`` (30 deg). Tilt
  coordination needs about asin(5 / 9.81) = 31 deg to render a sustained 5 m/s^2, and simulators with a
  seated passenger keep to roughly this; more is no longer read as acceleration.
- yaw: ``yaw_max_rad`` (45 deg): a washed-out yaw cue needs a few degrees, a policy that turns the
  cabin further is losing it.
- head displacement from its neutral position, a box of half-sizes ``head_box_m`` (1.0, 1.0, 0.6) m in
  W: larger than any washout motion of this arm (the workspace reaches about 0.8 m forward), small
  enough to catch an arm swinging round its base.
- felt vertical specific force ``f_z_min_m_s2`` (4 m/s^2, about 0.4 g): a seated person is never pulled
  out of the seat, and f_z well above 0 also excludes a cockpit turned over.

``margins`` says how far a state is inside each bound (in the bound's units; negative: outside);
``margin`` is the smallest of them, each divided by its bound, so 1 is the neutral pose at rest and 0
the edge.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jaxmca.arrays import matmul
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.records import NumberRecord
from jaxmca.so3 import euler_zyx

MARGIN_NAMES = ("roll", "pitch", "yaw", "head_x", "head_y", "head_z", "f_z")


@dataclasses.dataclass(frozen=True)
class CockpitEnvelope(NumberRecord):
    """The passenger envelope; angles in rad from the neutral orientation, the box in m from the neutral
    head position (W), the force in m/s^2 (cockpit frame)."""

    record_name = "cockpit envelope"

    tilt_max_rad: float = math.radians(30.0)
    yaw_max_rad: float = math.radians(45.0)
    head_box_m: tuple = (1.0, 1.0, 0.6)
    f_z_min_m_s2: float = 4.0


def margins(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, f_m_s2, xp=np):
    """How far inside each bound the cockpit is, (..., 7) in the order of ``MARGIN_NAMES``: rad for
    roll, pitch, yaw; m for the head box; m/s^2 for f_z (felt, ``f_m_s2[..., 2]``)."""
    force = f_m_s2[..., 2:3] - envelope.f_z_min_m_s2
    return xp.concatenate([_pose_margins(envelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp), force], axis=-1)


def _pose_margins(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp):
    """The first six of ``margins``: the cockpit's orientation (rad) and the head's position (m)."""
    return np.asarray(scales(envelope)[:6]) - xp.abs(_pose_coordinates(head_origin_m, head_rot0, head_pos_m, head_rot, xp))


def _pose_coordinates(head_origin_m, head_rot0, head_pos_m, head_rot, xp):
    """(..., 6): roll, pitch, yaw (rad, ``euler_zyx`` of ``T_0^T T``) and the head's displacement (m, W) from neutral."""
    rot0_t = xp.swapaxes(xp.asarray(head_rot0), -1, -2)
    if xp is not np:  # one neutral rotation against a batch: broadcast (``matmul`` would read a (3, 3) against (2, 3, 3) as vectors)
        rot0_t = xp.broadcast_to(rot0_t, head_rot.shape)
    return xp.concatenate([euler_zyx(matmul(rot0_t, head_rot, xp), xp), head_pos_m - head_origin_m], axis=-1)


def pose_distance(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_a_m, head_rot_a, head_pos_b_m, head_rot_b, xp=np):
    """The largest difference (...,) between two head poses' roll, pitch, yaw and displacement from neutral,
    each in units of its bound (``scales``): 0.5 is half the envelope's tilt, yaw or box apart on some axis."""
    a = _pose_coordinates(head_origin_m, head_rot0, head_pos_a_m, head_rot_a, xp)
    b = _pose_coordinates(head_origin_m, head_rot0, head_pos_b_m, head_rot_b, xp)
    return xp.max(xp.abs(a - b) / scales(envelope)[:6], axis=-1)


def scales(envelope: CockpitEnvelope) -> np.ndarray:
    """The margin of each bound at the neutral pose at rest (7,): what ``margin`` divides by."""
    return np.array([envelope.tilt_max_rad, envelope.tilt_max_rad, envelope.yaw_max_rad, *envelope.head_box_m,
                     GRAVITY_M_S2 - envelope.f_z_min_m_s2])


def relative_margins(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, f_m_s2, xp=np):
    """Each bound's ``margins`` over its ``scales`` (..., 7), in the order of ``MARGIN_NAMES``: 1 at neutral and at
    rest, 0 on the edge, negative outside."""
    return margins(envelope, head_origin_m, head_rot0, head_pos_m, head_rot, f_m_s2, xp) / scales(envelope)


def margin(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, f_m_s2, xp=np):
    """The smallest relative margin (...,): 1 at neutral and at rest, 0 on the edge, negative outside."""
    return xp.min(relative_margins(envelope, head_origin_m, head_rot0, head_pos_m, head_rot, f_m_s2, xp), axis=-1)


def relative_pose_margins(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp=np):
    """The first six of ``relative_margins`` (..., 6), the pose's alone (roll, pitch, yaw, head x, y, z)."""
    return _pose_margins(envelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp) / scales(envelope)[:6]


def pose_margin(envelope: CockpitEnvelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp=np):
    """``margin`` of the pose alone (...,), without the felt f_z bound: what an MCA knows of a pose before it
    knows the force the step to it will make felt."""
    return xp.min(relative_pose_margins(envelope, head_origin_m, head_rot0, head_pos_m, head_rot, xp), axis=-1)


def run_check(robot, q_rad, felt, cockpit: CockpitEnvelope = CockpitEnvelope()) -> dict:
    """Over a run of joint positions (T, 6) and felt cues (T, 6) (NumPy): the steps outside the cockpit
    envelope, the smallest relative ``margin``, the largest cockpit tilt (roll or pitch from neutral, deg)
    and the largest head excursion from its neutral position (m, Euclidean)."""
    from jaxmca import kinematics

    pos, rot = kinematics.head_pose(robot, q_rad)
    pos0, rot0 = kinematics.head_pose(robot, robot.q_neutral_rad)
    m = margin(cockpit, pos0, rot0, pos, rot, felt[:, :3])
    tilt = np.abs(euler_zyx(matmul(np.swapaxes(rot0, -1, -2), rot, np), np)[:, :2]).max()
    return {"envelope_exits": int(np.sum(m < 0.0)), "envelope_margin_min": float(m.min()), "tilt_max_deg": float(np.degrees(tilt)),
            "head_excursion_max_m": float(np.linalg.norm(pos - pos0, axis=-1).max())}

