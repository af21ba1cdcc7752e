"""The cue-log format: CSV reading (validated) and writing, resampling to the 12 ms grid, summaries.

A log holds the specific force f (m/s^2) and angular velocity omega (rad/s) at the driver's head, in
the vehicle frame (ISO 8855: x forward, y left, z up; at rest f = (0, 0, +9.81)). CSV header:
``time_s,f_x,f_y,f_z,omega_x,omega_y,omega_z`` (extra columns are kept as extras and otherwise ignored),
any sample rate.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from jaxmca.constants import DT_S
from jaxmca.files import atomic_path

CUE_COLUMNS = ("f_x", "f_y", "f_z", "omega_x", "omega_y", "omega_z")
HEADER = ("time_s",) + CUE_COLUMNS
GRAVITY_M_S2 = 9.81


class LogError(ValueError):
    """A log file that cannot be used; the message names the file, the line and the problem."""


@dataclasses.dataclass
class CueLog:
    """Cues over time: time_s (T,), f_m_s2 (T, 3), omega_rad_s (T, 3), extra columns (T,) by name."""

    time_s: np.ndarray
    f_m_s2: np.ndarray
    omega_rad_s: np.ndarray
    extras: dict = dataclasses.field(default_factory=dict)
    name: str = ""

    def __len__(self):
        return len(self.time_s)

    @property
    def cues(self) -> np.ndarray:
        """(T, 6): f then omega."""
        return np.concatenate([self.f_m_s2, self.omega_rad_s], axis=1)


@dataclasses.dataclass(frozen=True)
class LogLimits:
    """What a reader accepts: largest gap between samples, plausible magnitudes per channel."""

    max_gap_s: float = 0.5
    max_abs_f_m_s2: float = 50.0
    max_abs_omega_rad_s: float = 10.0



def read_csv(path, limits: LogLimits = LogLimits()) -> CueLog:
    """Read and validate a cue log; raises LogError naming the file, the line and the problem."""
    path = os.fspath(path)
    try:
        with open(path, newline="") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise LogError(f"{path}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise LogError(f"{path}: not a text file") from None
    if not lines:
        raise LogError(f"{path}:1: empty file (expected the header {','.join(HEADER)})")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in HEADER if c not in header]
    if missing:
        raise LogError(f"{path}:1: missing column(s) {', '.join(missing)} (header has {', '.join(header)})")
    if len(set(header)) != len(header):
        raise LogError(f"{path}:1: duplicate column names in the header")
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise LogError(f"{path}:{lineno}: {len(cells)} values, the header has {len(header)} columns")
        row = []
        for name, cell in zip(header, cells):
            try:
                value = float(cell)
            except ValueError:
                raise LogError(f"{path}:{lineno}: column {name}: not a number: {cell.strip()!r}") from None
            if not math.isfinite(value):
                raise LogError(f"{path}:{lineno}: column {name}: {cell.strip()} is not a finite number")
            row.append(value)
        rows.append(row)
    if len(rows) < 2:
        raise LogError(f"{path}: {len(rows)} data row(s); a log needs at least 2")
    data = np.asarray(rows)
    col = {name: data[:, i] for i, name in enumerate(header)}
    line_of = _data_line_numbers(lines)
    t = col["time_s"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise LogError(f"{path}:{line_of[i]}: time_s {t[i]:g} does not increase (previous {t[i - 1]:g})")
    if np.any(dt > limits.max_gap_s):
        i = int(np.argmax(dt > limits.max_gap_s)) + 1
        raise LogError(f"{path}:{line_of[i]}: gap of {dt[i - 1]:g} s before this sample (limit {limits.max_gap_s:g} s)")
    for name in CUE_COLUMNS:
        bound = limits.max_abs_f_m_s2 if name.startswith("f_") else limits.max_abs_omega_rad_s
        bad = np.abs(col[name]) > bound
        if np.any(bad):
            i = int(np.argmax(bad))
            unit = "m/s^2" if name.startswith("f_") else "rad/s"
            raise LogError(f"{path}:{line_of[i]}: column {name}: {col[name][i]:g} {unit} is implausible (limit +-{bound:g})")
    extras = {name: col[name] for name in header if name not in HEADER}
    return CueLog(
        t,
        np.stack([col[c] for c in CUE_COLUMNS[:3]], axis=1),
        np.stack([col[c] for c in CUE_COLUMNS[3:]], axis=1),
        extras,
        os.path.basename(path),
    )


def _data_line_numbers(lines):
    """File line number of each non-empty data row."""
    return [n for n, line in enumerate(lines[1:], start=2) if line.strip()]


def write_csv(path, log: CueLog) -> None:
    """Write a log (header, then one row per sample, 6 decimals); atomic: all or nothing."""
    path = os.fspath(path)
    names = list(HEADER) + list(log.extras)
    table = np.column_stack([log.time_s, log.f_m_s2, log.omega_rad_s] + [log.extras[k] for k in log.extras])
    with atomic_path(path, ".csv") as tmp, open(tmp, "w", newline="") as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, table, fmt="%.6f", delimiter=",")


# ------------------------------------------------------------------------------------- resampling


def resample(log: CueLog, dt_s: float = DT_S, cutoff_hz: float | None = None) -> CueLog:
    """The log on a uniform grid of ``dt_s`` from its first sample.

    The samples are first interpolated (cubic) onto a uniform grid at the log's median sample interval;
    if that is finer than ``dt_s``, a zero-phase 4th-order Butterworth low-pass at ``cutoff_hz``
    (default 0.7 x the new Nyquist frequency, 29 Hz for 12 ms) removes what would alias; then the
    signal is interpolated (cubic) at the new times. Extras are resampled the same way.
    """
    from scipy.interpolate import make_interp_spline
    from scipy.signal import butter, sosfiltfilt

    t = log.time_s
    channels = np.column_stack([log.f_m_s2, log.omega_rad_s] + [log.extras[k] for k in log.extras])
    fine_dt = float(np.median(np.diff(t)))
    fine_t = t[0] + np.arange(int(np.floor((t[-1] - t[0]) / fine_dt)) + 1) * fine_dt
    fine = make_interp_spline(t, channels, k=3 if len(t) > 3 else 1)(fine_t)
    if fine_dt < dt_s and len(fine_t) > 27:
        cutoff = 0.7 * 0.5 / dt_s if cutoff_hz is None else cutoff_hz
        sos = butter(4, cutoff, fs=1.0 / fine_dt, output="sos")
        fine = sosfiltfilt(sos, fine, axis=0)
    new_t = t[0] + np.arange(int(np.floor((t[-1] - t[0]) / dt_s + 1e-9)) + 1) * dt_s
    out = make_interp_spline(fine_t, fine, k=3 if len(fine_t) > 3 else 1)(new_t)
    extras = {k: out[:, 6 + i] for i, k in enumerate(log.extras)}
    return CueLog(new_t - t[0], out[:, :3], out[:, 3:6], extras, log.name)


def summarise(log: CueLog) -> dict:
    """Duration, mean sample rate and min/max per channel."""
    dt = np.diff(log.time_s)
    cues = log.cues
    return {
        "file": log.name,
        "samples": len(log),
        "duration_s": float(log.time_s[-1] - log.time_s[0]),
        "rate_hz": float(1.0 / dt.mean()),
        "dt_min_s": float(dt.min()),
        "dt_max_s": float(dt.max()),
        "min": {c: float(cues[:, i].min()) for i, c in enumerate(CUE_COLUMNS)},
        "max": {c: float(cues[:, i].max()) for i, c in enumerate(CUE_COLUMNS)},
        "extra_columns": list(log.extras),
    }

