"""The robot as data: DH table, joint limits, cockpit (head) mounting and neutral pose.

Plain frozen dataclasses of NumPy arrays, so that the NumPy deployment path needs no JAX;
``jaxmca.jax_backend`` registers them as JAX pytrees.

Sources (see ``../shared/reference/robot_kr500.md`` and docs/platform.md, "Robot model"):

- Geometry: KUKA KR 500 R2830 standard DH table; joint origins as in KUKA's own ROS 2 descriptions
  of its siblings (kroshu/kuka_robot_descriptions, kr600_r2830_macro.xacro, kr360_r2830_macro.xacro)
  and SaltworkerMLU/robotkinematicscatalogue KUKA_KR500_R2830.py.
- Limits (default ``MPI_CMS``): the MPI CyberMotion Simulator's MPC code for its KR 500 arm
  (detu/tmpc, cms/src/CyberMotion.cpp, getAxesLimits). It is the only set measured for a KR 500 carrying
  a passenger cabin, it gives real accelerations for all six axes (the KR 600 yaml's A4..A6 values are
  placeholders, exactly 0.5 * qdot_max) and its restricted A2..A6 ranges keep the cabin clear of the arm.
  ``KUKA_KR600`` (the slowest sibling's yaml, full axis ranges) is kept as an alternative.
"""

from __future__ import annotations

import dataclasses

import numpy as np

DEG = np.pi / 180.0

FLANGE_IN_DH6_ROT = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""KUKA's flange frame (x out of the flange) in DH frame 6: Ry(-90 deg)."""


def _as_array(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"robot field {name!r}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"robot field {name!r}: contains NaN or inf: {arr}")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits of the KUKA axes A1..A6 (controller angles q)."""

    q_min_rad: np.ndarray
    q_max_rad: np.ndarray
    qd_max_rad_s: np.ndarray
    qdd_max_rad_s2: np.ndarray

    def checked(self) -> "JointLimits":
        """A float64 copy, validated: raises ValueError naming the bad field."""
        limits = JointLimits(**{f.name: _as_array(getattr(self, f.name), (6,), f.name) for f in dataclasses.fields(self)})
        limits._check()
        return limits

    def _check(self):
        if np.any(self.q_min_rad >= self.q_max_rad):
            raise ValueError(f"joint limits: q_min_rad must be below q_max_rad, got {self.q_min_rad} / {self.q_max_rad}")
        if np.any(self.qd_max_rad_s <= 0) or np.any(self.qdd_max_rad_s2 <= 0):
            raise ValueError("joint limits: qd_max_rad_s and qdd_max_rad_s2 must be positive")

    @classmethod
    def from_degrees(cls, q_min_deg, q_max_deg, qd_max_deg_s, qdd_max_deg_s2) -> "JointLimits":
        return cls(
            q_min_rad=np.asarray(q_min_deg) * DEG,
            q_max_rad=np.asarray(q_max_deg) * DEG,
            qd_max_rad_s=np.asarray(qd_max_deg_s) * DEG,
            qdd_max_rad_s2=np.asarray(qdd_max_deg_s2) * DEG,
        ).checked()


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A six-axis serial robot carrying a cockpit.

    Standard DH, link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` with
    ``theta_i = joint_sign_i * q_i + joint_offset_rad_i``. Frames: base frame W (z up), KUKA flange
    frame = DH frame 6 rotated by ``Ry(-90 deg)`` (x out of the flange), head (cockpit) frame C
    fixed to the flange by ``head_in_flange_pos_m`` / ``head_in_flange_rot`` (C expressed in the
    flange frame).
    """

    dh_a_m: np.ndarray
    dh_alpha_rad: np.ndarray
    dh_d_m: np.ndarray
    joint_sign: np.ndarray
    joint_offset_rad: np.ndarray
    limits: JointLimits
    head_in_flange_pos_m: np.ndarray
    head_in_flange_rot: np.ndarray
    q_neutral_rad: np.ndarray
    name: str = dataclasses.field(default="robot", metadata={"static": True})

    def checked(self) -> "Robot":
        """A float64 copy, validated: raises ValueError naming the bad field.

        Construct robots through this (as ``kr500`` does); the plain constructor does no checks, so
        that JAX can rebuild the pytree from traced leaves.
        """
        fields = {}
        for name in ("dh_a_m", "dh_alpha_rad", "dh_d_m", "joint_sign", "joint_offset_rad", "q_neutral_rad"):
            fields[name] = _as_array(getattr(self, name), (6,), name)
        fields["head_in_flange_pos_m"] = _as_array(self.head_in_flange_pos_m, (3,), "head_in_flange_pos_m")
        rot = _as_array(self.head_in_flange_rot, (3, 3), "head_in_flange_rot")
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
            raise ValueError("robot field 'head_in_flange_rot': not a proper rotation matrix")
        fields["head_in_flange_rot"] = rot
        if not np.all(np.abs(fields["joint_sign"]) == 1):
            raise ValueError(f"robot field 'joint_sign': entries must be +1 or -1, got {fields['joint_sign']}")
        lim = self.limits.checked()
        q0 = fields["q_neutral_rad"]
        if np.any(q0 <= lim.q_min_rad) or np.any(q0 >= lim.q_max_rad):
            raise ValueError(f"robot field 'q_neutral_rad': {q0 / DEG} deg is not strictly inside the joint limits")
        return Robot(**fields, limits=lim, name=self.name)

    def replace(self, **changes) -> "Robot":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Every field as JSON-ready values: arrays as (nested) lists, ``limits`` as a dict."""
        arrays = {name: getattr(self, name).tolist() for name in ROBOT_ARRAY_FIELDS}
        return arrays | {"limits": {name: getattr(self.limits, name).tolist() for name in LIMIT_FIELDS}, "name": self.name}

    @classmethod
    def from_dict(cls, values: dict) -> "Robot":
        """The inverse of ``to_dict``, checked; ``ValueError`` naming a missing or bad field."""
        try:
            limits = JointLimits(**{name: values["limits"][name] for name in LIMIT_FIELDS})
            return cls(**{name: values[name] for name in ROBOT_ARRAY_FIELDS}, limits=limits, name=str(values["name"])).checked()
        except KeyError as e:
            raise ValueError(f"robot: missing field {e.args[0]!r}") from None
        except TypeError as e:
            raise ValueError(f"robot: {e}") from None

    def constants(self, compute, xp):
        """``compute(self, xp)``: the constant arrays a module derives from this robot (the kinematics'
        link coefficients, the limiter's bounds). For a concrete robot (NumPy leaves) they are computed
        once and kept on the robot, keyed by ``compute``; for a robot traced by JAX, on every call."""
        if not isinstance(self.dh_a_m, np.ndarray):
            return compute(self, xp)
        cache = self.__dict__.setdefault("_numpy_constants", {})  # not a field: JAX never sees it
        if compute not in cache:
            cache[compute] = compute(self, np)
        return cache[compute]


ROBOT_ARRAY_FIELDS = tuple(f.name for f in dataclasses.fields(Robot) if f.name not in ("limits", "name"))
"""The robot's array fields (the rest: ``limits``, ``name``)."""
LIMIT_FIELDS = tuple(f.name for f in dataclasses.fields(JointLimits))

KR500_R2830_DH = dict(
    dh_a_m=[0.500, 1.300, 0.055, 0.0, 0.0, 0.0],
    dh_alpha_rad=np.array([-90.0, 0.0, 90.0, -90.0, 90.0, 0.0]) * DEG,
    dh_d_m=[1.045, 0.0, 0.0, 1.025, 0.0, 0.290],
    joint_sign=[-1.0, 1.0, 1.0, -1.0, 1.0, -1.0],
    joint_offset_rad=np.array([0.0, 0.0, 90.0, 0.0, 0.0, 0.0]) * DEG,
)

# MPI CyberMotion Simulator (KR 500 arm with cabin): detu/tmpc cms/src/CyberMotion.cpp, getAxesLimits.
MPI_CMS = JointLimits.from_degrees(
    q_min_deg=[-185.0, -122.9, -43.2, -172.8, -50.0, -172.8],
    q_max_deg=[185.0, -50.0, 88.3, 172.8, 50.0, 172.8],
    qd_max_deg_s=[67.6, 55.9, 67.6, 74.5, 74.5, 117.6],
    qdd_max_deg_s2=[96.0, 68.6, 125.4, 32.3, 93.1, 75.5],
)

# KUKA KR 600 R2830 (kroshu/kuka_robot_descriptions config/kr600_r2830_joint_limits.yaml), full axis
# ranges; A4..A6 accelerations there are placeholders (0.5 * qdot_max).
KUKA_KR600 = JointLimits.from_degrees(
    q_min_deg=[-185.0, -130.0, -100.0, -350.0, -120.0, -350.0],
    q_max_deg=[185.0, 20.0, 144.0, 350.0, 120.0, 350.0],
    qd_max_deg_s=[80.0, 75.0, 70.0, 70.5, 70.5, 109.7],
    qdd_max_deg_s2=[81.9, 71.1, 71.7, 35.2, 35.2, 54.8],
)

# Neutral pose, flange horizontal (A5 = -(A2 + A3)): the best pose by the criterion of
# `python scripts/neutral_pose.py --search` under the MPI CMS limits (table in docs/platform.md, "Neutral pose").
KR500_NEUTRAL_DEG = (0.0, -90.0, 65.0, 0.0, 25.0, 0.0)

# Head (driver's eye point) in the KUKA flange frame. At the neutral pose the flange frame is aligned
# with the world frame (x out of the flange = forward, z up), so with the identity rotation the
# cockpit frame C (x forward, y left, z up) is aligned with W there. The head sits 0.8 m in front of
# the flange plate and 0.5 m above its centre: an assumption of the order the MPI code uses (~1 m).
KR500_HEAD_IN_FLANGE_POS_M = (0.8, 0.0, 0.5)
KR500_HEAD_IN_FLANGE_ROT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def kr500(limits: JointLimits = MPI_CMS) -> Robot:
    """The default motion platform: KR 500 R2830 geometry, MPI CMS limits, neutral pose, head mount."""
    return Robot(
        **KR500_R2830_DH,
        limits=limits,
        head_in_flange_pos_m=np.array(KR500_HEAD_IN_FLANGE_POS_M),
        head_in_flange_rot=np.array(KR500_HEAD_IN_FLANGE_ROT),
        q_neutral_rad=np.array(KR500_NEUTRAL_DEG) * DEG,
        name="KR500_R2830",
    ).checked()
