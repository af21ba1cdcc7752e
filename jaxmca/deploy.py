"""The deployed MCA: NumPy only (importing this module imports no JAX).

    mca = NumpyMCA.load("policies/kr500.npz")
    mca.reset()
    command = mca.step(f_ref, omega_ref)          # every 12 ms
    command.q_rad                                   # joint command, always inside the limits

The policy file (``.npz``, written by ``python -m jaxmca.export``) holds the network, the observation
normaliser, the observation layout version, the robot, the platform settings, the reward weights and
the training config. The constraint model is the one used in training (``jaxmca.platform``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile

import numpy as np

from jaxmca import cueing, kinematics, platform
from jaxmca.robot import JointLimits, Robot

FORMAT = "jaxmca-policy"
ROBOT_FIELDS = ("dh_a_m", "dh_alpha_rad", "dh_d_m", "joint_sign", "joint_offset_rad", "head_in_flange_pos_m", "head_in_flange_rot", "q_neutral_rad")
LIMIT_FIELDS = ("q_min_rad", "q_max_rad", "qd_max_rad_s", "qdd_max_rad_s2")
PLATFORM_FIELDS = ("dt_s", "jerk_scale_m_s3", "ang_acc_scale_rad_s2", "ik_damping", "ik_iterations")


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message names the file and the problem."""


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


def _reference(name: str, value) -> np.ndarray:
    """A reference vector as float64 (3,); ``ValueError`` naming it if it is not three numbers."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected three numbers, got {value!r}") from None
    if array.shape != (3,):
        raise ValueError(f"{name}: expected three numbers, got shape {array.shape}")
    return array


def _activation(name):
    return {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0), "swish": lambda x: x / (1.0 + np.exp(-x))}[name]


class NumpyMCA:
    """Policy network plus the platform model, stepped once per 12 ms."""

    def __init__(self, layers, activation, output, obs_mean, obs_std, robot: Robot, config: platform.PlatformConfig, metadata: dict):
        if output not in ("mean", "tanh"):
            raise PolicyFileError(f"policy output {output!r} is neither 'mean' nor 'tanh'")
        self.layers, self.activation_name, self.output = layers, activation, output
        self._act = _activation(activation)
        self.obs_mean, self.obs_std = obs_mean, obs_std
        self.robot, self.config, self.metadata = robot, config, metadata
        self.reset()

    @classmethod
    def load(cls, path) -> "NumpyMCA":
        path = os.fspath(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                files = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise PolicyFileError(f"{path}: not a readable policy file ({type(e).__name__}: {e})") from None
        try:
            if str(files["format"]) != FORMAT:
                raise PolicyFileError(f"{path}: not a jaxmca policy file (format {files['format']!s})")
            version = int(files["layout_version"])
            if version != cueing.OBSERVATION_LAYOUT_VERSION:
                raise PolicyFileError(
                    f"{path}: observation layout version {version}, this jaxmca expects {cueing.OBSERVATION_LAYOUT_VERSION}: "
                    "retrain or export with a matching version"
                )
            n = int(files["policy_layers"])
            layers = [(files[f"policy/W{i}"].astype(np.float64), files[f"policy/b{i}"].astype(np.float64)) for i in range(n)]
            limits = JointLimits(**{k: files[f"robot/limits/{k}"] for k in LIMIT_FIELDS})
            robot = Robot(**{k: files[f"robot/{k}"] for k in ROBOT_FIELDS}, limits=limits, name=str(files["robot/name"])).checked()
            config = platform.PlatformConfig(
                **{k: (int if k == "ik_iterations" else float)(files[f"platform/{k}"]) for k in PLATFORM_FIELDS}
            )
            metadata = json.loads(str(files["metadata"]))
            mca = cls(layers, str(files["activation"]), str(files["output"]), files["obs_mean"].astype(np.float64), files["obs_std"].astype(np.float64), robot, config, metadata)
        except KeyError as e:
            raise PolicyFileError(f"{path}: missing entry {e.args[0]!r} (truncated or not a jaxmca policy file)") from None
        n_out = 12 if mca.output == "tanh" else 6
        if layers[0][0].shape[0] != cueing.OBSERVATION_SIZE or layers[-1][0].shape[1] != n_out:
            raise PolicyFileError(f"{path}: network shape {layers[0][0].shape[0]} -> {layers[-1][0].shape[1]} does not fit 42 -> {n_out}")
        return mca

    def reset(self, q_rad=None) -> None:
        """Start at rest (default: the neutral pose)."""
        self.state = platform.initial_state(self.robot, self.config, q_rad)
        self.felt = cueing.rest_output(self.robot, self.state)
        self.head_origin_m = platform.initial_state(self.robot, self.config).head_pos_m
        self.command_q_rad, self.command_qd_rad_s = self.state.q_rad, np.zeros(6)

    def action(self, obs):
        """The deterministic policy (42,) -> (6,): the Gaussian's mean (the platform clips it to [-1, 1]),
        or for a tanh-squashed policy, tanh of its location."""
        x = (obs - self.obs_mean) / self.obs_std
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = self._act(x)
        return np.tanh(x[..., :6]) if self.output == "tanh" else x

    def step(self, f_ref, omega_ref, measured_q=None) -> Command:
        """One 12 ms step: references in the vehicle frame (m/s^2, rad/s) -> joint command.

        ``measured_q``: the joints the platform reports (closed loop); a finite one inside the limits
        replaces the model's joints (velocities are kept), anything else is ignored. NaN or inf in the
        references makes the platform brake and hold; a reference that is not three numbers raises
        ``ValueError`` naming it, before anything changes.

        The command is the model's new q passed once more through the joint limiter, relative to the
        previous commands: without a measurement, or with one that matches the last command, it is the
        model's q; a measurement that jumps (a glitch, a lagging robot) moves the model, but the commands
        follow it within q, qdot, qddot and braking limits.
        """
        f_ref, omega_ref = _reference("f_ref", f_ref), _reference("omega_ref", omega_ref)
        if measured_q is not None:
            self._resync(np.asarray(measured_q, dtype=np.float64))
        obs = cueing.observation(self.robot, self.head_origin_m, self.state, self.felt, f_ref, omega_ref)
        self.state, self.felt = platform.step_jerk(self.robot, self.config, self.state, self.action(obs))
        s, o = self.state, self.felt
        dt = self.config.dt_s
        q_cmd, self.command_qd_rad_s, _ = platform.limited_joint_step(
            self.robot, dt, self.command_q_rad, self.command_qd_rad_s, (s.q_rad - self.command_q_rad) / dt
        )
        self.command_q_rad = q_cmd
        limited = bool(np.any(np.abs(q_cmd - s.q_rad) > 1e-9))
        return Command(q_cmd, o.specific_force_m_s2, o.omega_rad_s, s.head_pos_m, s.head_rot, bool(o.input_rejected), limited)

    def _resync(self, q):
        lim = self.robot.limits
        if q.shape != (6,) or not np.all(np.isfinite(q)) or np.any(q < lim.q_min_rad) or np.any(q > lim.q_max_rad):
            return
        pos, rot = kinematics.head_pose(self.robot, q)
        # Velocities, accelerations and the IK's cached pseudo-inverse stay the model's: the IK's second
        # iteration evaluates the Jacobian afresh at whatever q the first one reaches.
        self.state = self.state.replace(q_rad=q, head_pos_m=pos, head_rot=rot)

    def run_drive(self, f_ref, omega_ref):
        """Reset, then step through a whole drive (T, 3) + (T, 3); returns q (T, 6), felt cues (T, 6)."""
        self.reset()
        q, felt = [], []
        for f, w in zip(np.asarray(f_ref), np.asarray(omega_ref)):
            c = self.step(f, w)
            q.append(c.q_rad)
            felt.append(np.concatenate([c.specific_force_m_s2, c.omega_rad_s]))
        return np.array(q), np.array(felt)
