"""Reference cue logs: CSV format and I/O, resampling to 12 ms, pre-processing, the generated datasets.

A log holds the specific force f (m/s^2) and angular velocity omega (rad/s) at the driver's head, in
the vehicle frame (ISO 8855: x forward, y left, z up; at rest f = (0, 0, +9.81)). CSV header:
``time_s,f_x,f_y,f_z,omega_x,omega_y,omega_z`` (extra columns are kept as extras and otherwise ignored),
any sample rate.

    python -m jaxmca.data generate --out data/generated     # train (84 min), test (5 min), validation (15 x 51 s)
    python -m jaxmca.data check FILE                        # validate and summarise a log
    python -m jaxmca.data resample FILE --out OUT.csv       # to the 12 ms grid
    python -m jaxmca.data plot FILE --out cues.png
    python -m jaxmca.data summary DIR                       # per-channel percentiles of a split
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys

import numpy as np

from jaxmca.files import atomic_path

DT_S = 0.012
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


@dataclasses.dataclass(frozen=True)
class ReferencePreprocessing:
    """Scaling and limiting of references before use (the paper scales and limits, values unstated).

    ``f = g_vec + f_scale * (f_raw - g_vec)`` clipped per axis to ``g_vec +- f_limit_m_s2``;
    ``omega = omega_scale * omega_raw`` clipped to ``+- omega_limit_rad_s``. The defaults keep the cues
    as the car felt them and only cut outliers.
    """

    f_scale: float = 1.0
    omega_scale: float = 1.0
    f_limit_m_s2: tuple = (10.0, 10.0, 5.0)
    omega_limit_rad_s: tuple = (1.0, 1.0, 1.0)

    def apply(self, log: CueLog) -> CueLog:
        g = np.array([0.0, 0.0, GRAVITY_M_S2])
        f = g + np.clip(self.f_scale * (log.f_m_s2 - g), -np.asarray(self.f_limit_m_s2), np.asarray(self.f_limit_m_s2))
        omega = np.clip(self.omega_scale * log.omega_rad_s, -np.asarray(self.omega_limit_rad_s), np.asarray(self.omega_limit_rad_s))
        return dataclasses.replace(log, f_m_s2=f, omega_rad_s=omega)


# ----------------------------------------------------------------------------------------- CSV I/O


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


# --------------------------------------------------------------------------------------- datasets

SPLITS = {
    # name: list of (seed offset, duration_s, scenario kinds or None for all)
    "train": [(i, 180.0, None) for i in range(28)],  # 84 min
    "test": [(500, 300.0, None)],  # 5 min
    "validation": (
        [(600 + i, 51.0, ("normal",)) for i in range(4)]
        + [(610 + i, 51.0, ("harsh_braking", "full_acceleration")) for i in range(4)]
        + [(620 + i, 51.0, ("slalom",)) for i in range(4)]
        + [(630 + i, 51.0, ("circle",)) for i in range(3)]
    ),
}
VALIDATION_NAMES = [f"{k}_{i}" for k, n in (("normal", 4), ("braking_acceleration", 4), ("slalom", 4), ("circle", 3)) for i in range(n)]


def simulate_split(split: str, seed: int = 0, params=None) -> list[CueLog]:
    """Generate one split's drives (vmapped vehicle simulation) as logs on the 12 ms grid."""
    import jax
    import jax.numpy as jnp

    from jaxmca import scenarios
    from jaxmca.vehicle import DriverTargets, VehicleParams, simulate

    params = VehicleParams() if params is None else params
    specs = SPLITS[split]
    targets, kinds = zip(*(scenarios.drive(seed * 1000 + off, dur, k) for off, dur, k in specs))
    logs = []
    for length in sorted({len(k) for k in kinds}):
        idx = [i for i, k in enumerate(kinds) if len(k) == length]
        batch = DriverTargets(**{f: jnp.asarray(np.stack([targets[i][f] for i in idx])) for f in targets[0]})
        out = jax.jit(jax.vmap(simulate, in_axes=(None, 0)))(params, batch)
        out = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
        for j, i in enumerate(idx):
            name = VALIDATION_NAMES[i] if split == "validation" else f"{split}_{i:02d}"
            extras = {"speed_m_s": out["speed"][j]}
            t = np.arange(length) * DT_S
            logs.append((i, CueLog(t, out["f"][j], out["omega"][j], extras, name + ".csv")))
    return [log for _, log in sorted(logs, key=lambda x: x[0])]


def generate(out_dir, seed: int = 0, params=None, progress: bool = False) -> dict:
    """Write train/, test/ and validation/ CSVs and a manifest under out_dir; returns the manifest."""
    from tqdm import tqdm

    manifest = {"seed": seed, "dt_s": DT_S, "splits": {}}
    for split in tqdm(SPLITS, desc="splits", disable=not progress, leave=False):
        logs = simulate_split(split, seed, params)
        for log in logs:
            write_csv(os.path.join(out_dir, split, log.name), log)
        manifest["splits"][split] = {
            "files": [log.name for log in logs],
            "duration_s": float(sum(len(log) * DT_S for log in logs)),
        }
    with open(os.path.join(out_dir, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=2)
    return manifest


def load_split(data_dir, split: str, preprocessing: ReferencePreprocessing | None = ReferencePreprocessing()) -> list[CueLog]:
    """The logs of a written split (sorted by name), resampled to 12 ms and pre-processed."""
    folder = os.path.join(data_dir, split)
    names = sorted(n for n in os.listdir(folder) if n.endswith(".csv"))
    if not names:
        raise LogError(f"{folder}: no .csv files")
    logs = [resample(read_csv(os.path.join(folder, n))) for n in names]
    return logs if preprocessing is None else [preprocessing.apply(log) for log in logs]


def coverage(logs: list[CueLog], standstill_speed_m_s: float = 0.05) -> dict:
    """Per-channel percentiles (0.1, 1, 50, 99, 99.9) and the standstill share of a set of logs."""
    cues = np.concatenate([log.cues for log in logs])
    result = {c: dict(zip(("p0.1", "p1", "p50", "p99", "p99.9"), np.percentile(cues[:, i], [0.1, 1, 50, 99, 99.9]).round(3).tolist())) for i, c in enumerate(CUE_COLUMNS)}
    result["min"] = dict(zip(CUE_COLUMNS, cues.min(axis=0).round(3).tolist()))
    result["max"] = dict(zip(CUE_COLUMNS, cues.max(axis=0).round(3).tolist()))
    speeds = [log.extras["speed_m_s"] for log in logs if "speed_m_s" in log.extras]
    if speeds:
        result["standstill_share"] = float(np.mean(np.concatenate(speeds) < standstill_speed_m_s))
    return result


# ------------------------------------------------------------------------------------------ plots


def plot_cues(log: CueLog, path, reference: CueLog | None = None) -> None:
    """PNG of the six cue channels over time (and a reference drawn beneath, if given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(6, 1, figsize=(11, 11), sharex=True)
    units = ["m/s^2"] * 3 + ["deg/s"] * 3
    for i, ax in enumerate(axes):
        scale = 1.0 if i < 3 else 180.0 / np.pi
        if reference is not None:
            ax.plot(reference.time_s, reference.cues[:, i] * scale, color="0.6", lw=1.2, label="reference")
        ax.plot(log.time_s, log.cues[:, i] * scale, lw=0.9, label=log.name or "log")
        ax.set_ylabel(f"{CUE_COLUMNS[i]} ({units[i]})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{log.name}: specific force and angular velocity at the head (vehicle frame)")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(path))), exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# -------------------------------------------------------------------------------------------- CLI


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.data", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="write the train, test and validation datasets")
    g.add_argument("--out", required=True)
    g.add_argument("--seed", type=int, default=0)
    c = sub.add_parser("check", help="validate a log and print a summary")
    c.add_argument("file")
    c.add_argument("--max-gap-s", type=float, default=LogLimits.max_gap_s)
    r = sub.add_parser("resample", help="resample a log to 12 ms and write it")
    r.add_argument("file")
    r.add_argument("--out", required=True)
    p = sub.add_parser("plot", help="plot the six cue channels of a log (PNG)")
    p.add_argument("file")
    p.add_argument("--out", required=True)
    s = sub.add_parser("summary", help="coverage percentiles of a written split folder")
    s.add_argument("folder")
    args = parser.parse_args(argv)
    try:
        if args.command == "generate":
            import time

            start = time.perf_counter()
            manifest = generate(args.out, args.seed, progress=True)
            counts = {k: {"files": len(v["files"]), "duration_s": v["duration_s"]} for k, v in manifest["splits"].items()}
            print(json.dumps(counts | {"out": args.out, "wall_s": round(time.perf_counter() - start, 2)}, indent=2))
        elif args.command == "check":
            print(json.dumps(summarise(read_csv(args.file, LogLimits(max_gap_s=args.max_gap_s))), indent=2))
        elif args.command == "resample":
            write_csv(args.out, resample(read_csv(args.file)))
            print(f"wrote {args.out}")
        elif args.command == "plot":
            plot_cues(read_csv(args.file), args.out)
            print(f"wrote {args.out}")
        elif args.command == "summary":
            names = sorted(n for n in os.listdir(args.folder) if n.endswith(".csv"))
            print(json.dumps(coverage([read_csv(os.path.join(args.folder, n)) for n in names]), indent=2))
    except LogError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
