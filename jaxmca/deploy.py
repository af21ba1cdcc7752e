"""The deployed MCA: NumPy only (importing this module imports no JAX).

    mca = NumpyMCA.load("policies/kr500.npz")
    mca.reset()
    command = mca.step(f_ref, omega_ref)          # every 12 ms
    command.q_rad                                   # joint command, always inside the limits

    python -m jaxmca.deploy policies/kr500.npz --realtime --lag-steps 2 --out runs/loop

runs the MCA in a real-time loop (one step per 12 ms tick) through a drive, closed loop with a
simulated platform that reaches each command ``--lag-steps`` ticks late (the MCA told so by
``--delay-steps``, default the same), and reports the step times, missed deadlines and the objective J
(``run_loop``).

The policy file (``.npz``, written by ``python -m jaxmca.export``) holds the network, the observation
normaliser, the observation layout version, the robot, the platform settings, the reward weights and
the training config. The constraint model is the one used in training (``jaxmca.platform``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import os
import sys
import time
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
        self._delay = 0
        self.reset()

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
        self._sent = collections.deque([self.command_q_rad], maxlen=self._delay + 1)  # the last commands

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
        obs = cueing.observation(self.robot, self.head_origin_m, self.state, self.felt, f_ref, omega_ref)
        self.state, self.felt = platform.step_jerk(self.robot, self.config, self.state, self.action(obs))
        s, o = self.state, self.felt
        dt = self.config.dt_s
        q_cmd, self.command_qd_rad_s, _ = platform.limited_joint_step(
            self.robot, dt, self.command_q_rad, self.command_qd_rad_s, (s.q_rad - self.command_q_rad) / dt
        )
        self.command_q_rad = q_cmd
        self._sent.append(q_cmd)
        limited = bool(np.any(np.abs(q_cmd - s.q_rad) > 1e-9))
        return Command(q_cmd, o.specific_force_m_s2, o.omega_rad_s, s.head_pos_m, s.head_rot, bool(o.input_rejected), limited)

    def _resync(self, q):
        lim = self.robot.limits
        if q.shape != (6,) or not np.all(np.isfinite(q)) or np.any(q < lim.q_min_rad) or np.any(q > lim.q_max_rad):
            return
        tracking_error = q - self._sent[0]  # the command the platform should have reached by now
        q_model = np.clip(self.command_q_rad + tracking_error, lim.q_min_rad, lim.q_max_rad)
        if np.array_equal(q_model, self.state.q_rad):
            return
        pos, rot = kinematics.head_pose(self.robot, q_model)
        # Velocities, accelerations and the IK's cached pseudo-inverse stay the model's: the IK's second
        # iteration evaluates the Jacobian afresh at whatever q the first one reaches.
        self.state = self.state.replace(q_rad=q_model, head_pos_m=pos, head_rot=rot)

    def run_drive(self, f_ref, omega_ref):
        """Reset, then step through a whole drive (T, 3) + (T, 3) open loop; returns the joint commands
        (T, 6) and the felt cues (T, 6)."""
        report = run_loop(self, f_ref, omega_ref)
        return report.q_rad, report.felt


@dataclasses.dataclass
class LoopReport:
    """One run of ``run_loop``: per step (T,) or (T, 6)."""

    q_rad: np.ndarray  # (T, 6) joint commands
    felt: np.ndarray  # (T, 6) specific force m/s^2 and angular velocity rad/s, cockpit frame
    step_ms: np.ndarray  # (T,) compute time of each ``NumpyMCA.step``
    missed_deadlines: int  # steps finished after their tick + dt (real-time runs only; else 0)
    command_limited: np.ndarray  # (T,) bool
    input_rejected: np.ndarray  # (T,) bool


def run_loop(mca: NumpyMCA, f_ref, omega_ref, lag_steps: int | None = None, realtime: bool = False, progress: bool = False) -> LoopReport:
    """Reset, then step the MCA once per reference sample (T, 3) + (T, 3).

    ``lag_steps``: None runs open loop; an int closes the loop with a simulated platform that reports,
    as ``measured_q``, the command it was sent ``lag_steps`` ticks before the last one (0: it reached
    the last command); the MCA's ``measurement_delay_steps`` is left as it is (set it to match).
    ``realtime``: each step starts on a clock ticking every ``dt_s`` (sleeping, then spinning for the
    last half millisecond); a step that finishes after its tick + dt_s counts as missed.
    """
    from tqdm import tqdm

    f_ref, omega_ref = np.asarray(f_ref, dtype=np.float64), np.asarray(omega_ref, dtype=np.float64)
    dt = mca.config.dt_s
    mca.reset()
    sent = [mca.command_q_rad]  # the start, then every command
    felt, step_s, limited, rejected = [], [], [], []
    missed = 0
    start = time.perf_counter()
    for k in tqdm(range(len(f_ref)), desc="steps", unit="step", disable=not progress, mininterval=1.0):
        if realtime:
            tick = start + k * dt
            while (left := tick - time.perf_counter()) > 0:
                if left > 1e-3:
                    time.sleep(left - 5e-4)
        measured = None if lag_steps is None else sent[max(len(sent) - 1 - lag_steps, 0)]
        t0 = time.perf_counter()
        command = mca.step(f_ref[k], omega_ref[k], measured_q=measured)
        t1 = time.perf_counter()
        missed += bool(realtime and t1 > start + (k + 1) * dt)
        sent.append(command.q_rad)
        felt.append(np.concatenate([command.specific_force_m_s2, command.omega_rad_s]))
        step_s.append(t1 - t0)
        limited.append(command.command_limited)
        rejected.append(command.input_rejected)
    return LoopReport(np.array(sent[1:]).reshape(-1, 6), np.array(felt).reshape(-1, 6), np.array(step_s) * 1e3, missed, np.array(limited), np.array(rejected))


def main(argv=None) -> int:
    from jaxmca import data, evaluate, metrics
    from jaxmca.files import atomic_path

    parser = argparse.ArgumentParser(prog="python -m jaxmca.deploy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a policy file written by `python -m jaxmca.export`")
    parser.add_argument("--drive", default=evaluate.REAL_DRIVE, help="cue log CSV (default: the real comma2k19 minute)")
    parser.add_argument("--lag-steps", type=int, default=None, help="close the loop with a platform this many ticks late (default: open loop)")
    parser.add_argument("--delay-steps", type=int, default=None, help="the MCA's measurement_delay_steps (default: --lag-steps)")
    parser.add_argument("--realtime", action="store_true", help="pace the steps on a 12 ms clock and count missed deadlines")
    parser.add_argument("--out", default=None, help="folder for commands.csv and cues.png")
    args = parser.parse_args(argv)
    for name in ("lag_steps", "delay_steps"):
        if getattr(args, name) is not None and getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 0")
    try:
        mca = NumpyMCA.load(args.policy)
        log = data.ReferencePreprocessing().apply(data.resample(data.read_csv(args.drive), mca.config.dt_s))
    except (PolicyFileError, data.LogError) as e:
        parser.error(str(e))
    mca.measurement_delay_steps = args.delay_steps if args.delay_steps is not None else (args.lag_steps or 0)
    if args.realtime:
        print(f"running {len(log)} steps in real time ({len(log) * mca.config.dt_s:.0f} s), no progress bar: it costs deadlines")
    report = run_loop(mca, log.f_m_s2, log.omega_rad_s, args.lag_steps, args.realtime, progress=not args.realtime)
    loop = "open loop" if args.lag_steps is None else f"closed loop, platform {args.lag_steps} ticks late, MCA expects {mca.measurement_delay_steps}"
    t = report.step_ms
    print(f"{os.path.basename(args.drive)}: {len(t)} steps, {loop}{', real time' if args.realtime else ''}")
    print(f"step time: median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms, max {t.max():.3f} ms (budget {mca.config.dt_s * 1e3:g} ms)")
    if args.realtime:
        print(f"missed deadlines: {report.missed_deadlines}")
    print(f"commands changed by the command-stream limiter: {int(report.command_limited.sum())}; inputs rejected: {int(report.input_rejected.sum())}")
    ref = log.cues
    print(f"J {metrics.objective(ref, report.felt):.3f} (zero motion {metrics.objective(ref, evaluate.zero_motion(ref)):.3f})")
    if args.out is not None:
        table = np.column_stack([log.time_s, report.q_rad, report.felt, report.step_ms, report.command_limited, report.input_rejected])
        header = "time_s," + ",".join(f"q{i}_rad" for i in range(1, 7)) + ",f_x,f_y,f_z,omega_x,omega_y,omega_z,step_ms,command_limited,input_rejected"
        with atomic_path(os.path.join(args.out, "commands.csv"), ".csv") as tmp:
            np.savetxt(tmp, table, fmt="%.9g", delimiter=",", header=header, comments="")
        data.plot_cues(data.CueLog(log.time_s, report.felt[:, :3], report.felt[:, 3:], name="MCA"), os.path.join(args.out, "cues.png"), reference=log)
    return 0


if __name__ == "__main__":
    sys.exit(main())
