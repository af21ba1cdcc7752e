"""The MCA in a loop through a drive, open or closed loop, optionally paced on the 12 ms clock."""

from __future__ import annotations

import dataclasses
import time

import numpy as np


@dataclasses.dataclass
class LoopReport:
    """One run of ``run_loop``: per step (T,) or (T, 6)."""

    q_rad: np.ndarray  # (T, 6) joint commands
    felt: np.ndarray  # (T, 6) specific force m/s^2 and angular velocity rad/s, cockpit frame
    step_ms: np.ndarray  # (T,) compute time of each ``NumpyMCA.step``
    missed_deadlines: int  # steps finished after their tick + dt (real-time runs only; else 0)
    command_limited: np.ndarray  # (T,) bool
    input_rejected: np.ndarray  # (T,) bool
    supervised: np.ndarray  # (T,) bool: the supervisor took the step


def run_loop(mca, f_ref, omega_ref, lag_steps: int | None = None, realtime: bool = False, progress: bool = False) -> LoopReport:
    """Reset, then step the MCA once per reference sample (T, 3) + (T, 3).

    ``mca``: a ``NumpyMCA`` (anything with ``config.dt_s``, ``reset()``, ``command_q_rad`` and
    ``step(f_ref, omega_ref, measured_q)`` returning a ``Command``).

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
    felt, step_s, limited, rejected, supervised = [], [], [], [], []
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
        supervised.append(command.supervised)
    return LoopReport(np.array(sent[1:]).reshape(-1, 6), np.array(felt).reshape(-1, 6), np.array(step_s) * 1e3, missed, np.array(limited), np.array(rejected), np.array(supervised, dtype=bool))
