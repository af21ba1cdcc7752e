"""The reference datasets: generated splits (train, test, validation) and the real comma2k19 drive."""

from __future__ import annotations

import dataclasses
import importlib.resources
import os

import numpy as np

from jaxmca.constants import DT_S
from jaxmca.files import write_json
from jaxmca.reference import scenarios
from jaxmca.reference.cuelog import CUE_COLUMNS, CueLog, LogError, read_csv, resample, write_csv
from jaxmca.reference.preprocessing import ReferencePreprocessing

REAL_DRIVE = str(importlib.resources.files("jaxmca.reference") / "real" / "comma2k19" / "drive_segment40.csv")
"""One minute of real highway driving (comma2k19, MIT licence; see real/comma2k19/README.md), shipped in the package."""


def real_drive(preprocessing: ReferencePreprocessing | None = ReferencePreprocessing()) -> CueLog:
    """The real comma2k19 drive on the 12 ms grid, pre-processed, named after its file."""
    log = resample(read_csv(REAL_DRIVE))
    return log if preprocessing is None else preprocessing.apply(log)


@dataclasses.dataclass(frozen=True)
class DriveSpec:
    """One generated drive: its seed offset (the scenario seed is ``seed * 1000 + offset``), length,
    scenario kinds (None: a mix of all that ``ranges`` weighs), ranges, and the car (None: the default
    ``VehicleParams()``; else drawn per drive from ``vehicle.VEHICLE_RANGES[vehicles]``)."""

    offset: int
    duration_s: float
    kinds: tuple | None = None
    ranges: scenarios.Ranges = scenarios.STANDARD
    vehicles: str | None = None
    name: str | None = None  # the file's stem (default: "<split>_<index>")


VALIDATION_GROUPS = (
    # (name, first seed offset, scenario kinds, drives): the paper's 15 validation drives of 51 s
    ("normal", 600, ("normal",), 4),
    ("braking_acceleration", 610, ("harsh_braking", "full_acceleration"), 4),
    ("slalom", 620, ("slalom",), 4),
    ("circle", 630, ("circle",), 3),
)
VALIDATION_DURATION_S = 51.0
VALIDATION_NAMES = [f"{name}_{i}" for name, _, _, n in VALIDATION_GROUPS for i in range(n)]
BANK_GROUPS = (
    # (name, first seed offset, scenario kinds or None for a mix): the robustness bank, 5 drives of 51 s each
    ("normal", 700, ("normal",)),
    ("harsh_braking", 710, ("harsh_braking",)),
    ("full_acceleration", 720, ("full_acceleration", "kickdown")),
    ("circle", 730, ("circle",)),
    ("slalom", 740, ("slalom",)),
    ("lane_change", 750, ("lane_change",)),
    ("stop_and_go", 760, ("stop_and_go", "standstill")),
    ("braking_acceleration", 770, ("harsh_braking", "full_acceleration", "kickdown")),
    ("mixed", 780, None),
)
BANK_DRIVES_PER_GROUP = 5
SPLITS = {
    # name: its drives. Test and validation keep the standard ranges and car (the figures were measured
    # on them); training and the bank draw wider manoeuvres and a car per drive; the bank's seeds,
    # ranges and cars are never trained on (``drive_seeds``).
    "train": [DriveSpec(i, 180.0, None, scenarios.TRAINING, "training") for i in range(28)],  # 84 min
    "test": [DriveSpec(500, 300.0)],  # 5 min
    "validation": [DriveSpec(first + i, VALIDATION_DURATION_S, kinds, name=f"{name}_{i}") for name, first, kinds, n in VALIDATION_GROUPS
                   for i in range(n)],
    "bank": [DriveSpec(first + i, VALIDATION_DURATION_S, kinds, scenarios.BANK, "bank", name=f"{name}_{i}")
             for name, first, kinds in BANK_GROUPS for i in range(BANK_DRIVES_PER_GROUP)],
}
VEHICLE_STREAM = 7
"""A drive's car is drawn from ``numpy.random.default_rng((scenario seed, VEHICLE_STREAM))``."""


def drive_seeds(split: str, seed: int = 0) -> list[int]:
    """The scenario seeds of a split's drives (their cars' generators derive from them)."""
    return [seed * 1000 + spec.offset for spec in SPLITS[split]]


def split_vehicles(split: str, seed: int = 0) -> list:
    """The car (``VehicleParams``) of each drive of a split (None: the default car)."""
    from jaxmca.reference.vehicle import VEHICLE_RANGES, random_vehicle

    return [None if spec.vehicles is None else random_vehicle(np.random.default_rng((s, VEHICLE_STREAM)), VEHICLE_RANGES[spec.vehicles])
            for spec, s in zip(SPLITS[split], drive_seeds(split, seed))]


def simulate_split(split: str, seed: int = 0, params=None, every: int = 1) -> list[CueLog]:
    """Generate one split's drives (vmapped vehicle simulation) as logs on the 12 ms grid. ``params``:
    one car for every drive (default: each drive's own, ``split_vehicles``); ``every``: only every
    ``every``-th drive of the split."""
    import jax
    import jax.numpy as jnp

    from jaxmca.reference.vehicle import DriverTargets, VehicleParams, simulate

    specs, seeds = SPLITS[split][::every], drive_seeds(split, seed)[::every]
    targets, kinds = zip(*(scenarios.drive(s, spec.duration_s, spec.kinds, ranges=spec.ranges) for spec, s in zip(specs, seeds)))
    cars = [params] * len(specs) if params is not None else split_vehicles(split, seed)[::every]
    logs = []
    for length in sorted({len(k) for k in kinds}):
        idx = [i for i, k in enumerate(kinds) if len(k) == length]
        batch = DriverTargets(**{f: jnp.asarray(np.stack([targets[i][f] for i in idx])) for f in targets[0]})
        if all(cars[i] is None for i in idx) or params is not None:  # one car: as a constant
            out = jax.jit(jax.vmap(simulate, in_axes=(None, 0)))(VehicleParams() if params is None else params, batch)
        else:
            stacked = jax.tree_util.tree_map(lambda *v: jnp.stack(v), *(cars[i] or VehicleParams() for i in idx))
            out = jax.jit(jax.vmap(simulate))(stacked, batch)
        out = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
        for j, i in enumerate(idx):
            name = specs[i].name or f"{split}_{i * every:02d}"
            extras = {"speed_m_s": out["speed"][j]}
            t = np.arange(length) * DT_S
            logs.append((i, CueLog(t, out["f"][j], out["omega"][j], extras, name + ".csv")))
    return [log for _, log in sorted(logs, key=lambda x: x[0])]


def generate(out_dir, seed: int = 0, params=None, progress: bool = False) -> dict:
    """Write train/, test/, validation/ and bank/ CSVs and a manifest (with each randomised drive's car)
    under out_dir; returns the manifest."""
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
        if params is None and any(spec.vehicles for spec in SPLITS[split]):
            manifest["splits"][split]["vehicles"] = {log.name: dataclasses.asdict(car) for log, car in zip(logs, split_vehicles(split, seed))}
    write_json(os.path.join(out_dir, "manifest.json"), manifest)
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



def split_arrays(data_dir: str | None, seed: int, preprocessing: ReferencePreprocessing = ReferencePreprocessing()):
    """(train (N, T, 6), test (M, T', 6)) cue arrays, pre-processed, each split cut to its shortest
    drive: from a folder ``generate`` wrote, or generated in memory from ``seed`` if ``data_dir`` is None."""
    if data_dir is None:
        train = [preprocessing.apply(log) for log in simulate_split("train", seed)]
        test = [preprocessing.apply(log) for log in simulate_split("test", seed)]
    else:
        train, test = load_split(data_dir, "train", preprocessing), load_split(data_dir, "test", preprocessing)
    return _stacked(train), _stacked(test)


def _stacked(logs: list[CueLog]) -> np.ndarray:
    """The logs' cues (N, T, 6), each cut to the shortest log."""
    return np.stack([log.cues[: min(len(x) for x in logs)] for log in logs])


def bank_array(data_dir: str | None, seed: int, preprocessing: ReferencePreprocessing = ReferencePreprocessing(), every: int = 1) -> np.ndarray:
    """Every ``every``-th drive of the robustness bank (45 drives), cues (N, T, 6), pre-processed: from
    ``data_dir/bank`` when ``generate`` wrote one there, else generated in memory from ``seed`` (the bank
    does not depend on the training data)."""
    folder = None if data_dir is None else os.path.join(data_dir, "bank")
    if folder and os.path.isdir(folder):
        logs = load_split(data_dir, "bank", preprocessing)[::every]
    else:
        logs = [preprocessing.apply(log) for log in simulate_split("bank", seed, every=every)]
    return _stacked(logs)

