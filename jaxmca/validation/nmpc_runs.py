"""NMPC runs for ``validate``: drives in parallel worker processes, each result cached on disk per
(drive, NMPC configuration, code) so a rerun does not re-solve.

The cache key hashes the drive's cues, the ``NMPCConfig``, the solver, whether the supervisor runs, the
robot and platform configuration, and the source of every jaxmca module a run executes (the NMPC, the
platform model, the loop, the supervisor and what they import): any change to them solves again.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import multiprocessing
import os

import numpy as np

from jaxmca import platform
from jaxmca.baselines import nmpc
from jaxmca.deploy import run_loop
from jaxmca.deploy.loop import LoopReport
from jaxmca.files import atomic_path

_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_RUN_MODULES = ("jaxmca.baselines.nmpc", "jaxmca.platform", "jaxmca.deploy.loop", "jaxmca.deploy.supervisor")
"""The modules an NMPC run calls into (``_run``); their jaxmca imports are followed."""


def module_sources(modules=_RUN_MODULES) -> list[str]:
    """The source files (sorted) of ``modules`` and of every jaxmca module they import, directly or not, at
    any depth (read from the import statements, so it needs no import; a package counts as its
    ``__init__.py`` only where it is imported by name)."""
    pending, seen = list(modules), set()
    while pending:
        name = pending.pop()
        path = _module_path(name)
        if name in seen or path is None:
            continue
        seen.add(name)
        with open(path) as f:
            tree = ast.parse(f.read(), path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                pending += [a.name for a in node.names if a.name.split(".")[0] == "jaxmca"]
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "jaxmca":
                submodules = [f"{node.module}.{a.name}" for a in node.names if _module_path(f"{node.module}.{a.name}")]
                pending += submodules if len(submodules) == len(node.names) else [node.module, *submodules]
    return sorted(_module_path(name) for name in seen)


def _module_path(name: str) -> str | None:
    """The file of jaxmca module ``name`` (a package's ``__init__.py``), None if there is none."""
    base = os.path.join(os.path.dirname(_PACKAGE_DIR), *name.split("."))
    for path in (base + ".py", os.path.join(base, "__init__.py")):
        if os.path.isfile(path):
            return path
    return None


_SOURCES = tuple(module_sources())
_WORKER = {}


@dataclasses.dataclass(frozen=True)
class NMPCJob:
    """What one NMPC run needs: the MCA's settings and the drive (T, 6)."""

    robot: object
    config: platform.PlatformConfig
    settings: nmpc.NMPCConfig
    solver: str
    supervisor: bool
    cues: np.ndarray

    def key(self) -> str:
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.cues, dtype=np.float64).tobytes())
        digest.update(json.dumps([self.settings.to_dict(), self.solver, self.supervisor, self.config.to_dict()], sort_keys=True).encode())
        _fingerprint(digest, self.robot)
        for path in _SOURCES:
            with open(path, "rb") as f:
                digest.update(f.read())
        return digest.hexdigest()[:24]


def _fingerprint(digest, value) -> None:
    """Feed a dataclass of arrays and numbers (the robot) into ``digest``, exactly (array bytes)."""
    if dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            digest.update(field.name.encode())
            _fingerprint(digest, getattr(value, field.name))
    elif isinstance(value, np.ndarray):
        digest.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
    else:
        digest.update(repr(value).encode())


def _run(job: NMPCJob):
    """In a worker: the NMPC (built once per process and settings) over the job's drive."""
    from jaxmca.deploy import Supervisor

    built = (job.settings, job.solver, job.supervisor)
    if _WORKER.get("built") != built:
        mca = nmpc.NMPCMCA(job.robot, job.config, job.settings, job.solver)
        mca.supervisor = Supervisor(job.robot, job.config) if job.supervisor else None
        _WORKER.update(built=built, mca=mca)
    mca = _WORKER["mca"]
    mca.preview(job.cues[:, :3], job.cues[:, 3:])
    report = run_loop(mca, job.cues[:, :3], job.cues[:, 3:])
    return report, mca.solves.summary()


def _save(path: str, report: LoopReport, solves: dict) -> None:
    arrays = {f.name: np.asarray(getattr(report, f.name)) for f in dataclasses.fields(LoopReport)}
    with atomic_path(path, ".npz") as tmp:
        np.savez(tmp, solves=json.dumps(solves), **arrays)


def _load(path: str):
    with np.load(path) as data:
        fields = {f.name: data[f.name] for f in dataclasses.fields(LoopReport)}
        fields["missed_deadlines"] = int(fields["missed_deadlines"])
        return LoopReport(**fields), json.loads(str(data["solves"]))


def run_all(jobs: list[NMPCJob], cache_dir: str | None, workers: int, progress=None) -> list:
    """(LoopReport, solve summary) per job, from the cache where present, else solved in ``workers``
    processes (1: in this one) and cached. ``progress``: called once per finished job."""
    paths = [None if cache_dir is None else os.path.join(cache_dir, f"{job.key()}.npz") for job in jobs]
    results = [_load(p) if p is not None and os.path.exists(p) else None for p in paths]
    todo = [i for i, r in enumerate(results) if r is None]
    for i in range(len(jobs)):
        if results[i] is not None and progress is not None:
            progress()

    def finish(i, result):
        results[i] = result
        if paths[i] is not None:
            _save(paths[i], *result)
        if progress is not None:
            progress()

    if workers <= 1 or len(todo) <= 1:
        for i in todo:
            finish(i, _run(jobs[i]))
    else:
        pool = multiprocessing.get_context("spawn").Pool(min(workers, len(todo)))
        try:
            for i, result in zip(todo, pool.imap(_run, [jobs[i] for i in todo])):
                finish(i, result)
            pool.close()  # the workers exit normally: their compiled-code folders are removed
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()
    return results


def default_cache_dir() -> str:
    """``$XDG_CACHE_HOME/jaxmca/nmpc`` (``~/.cache/jaxmca/nmpc``)."""
    return os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "jaxmca", "nmpc")


@dataclasses.dataclass
class NMPCRunner:
    """The NMPC as ``validate`` runs it: every drive at once, in workers, through the cache. Stands in
    the MCA table where the other MCAs are objects stepped by ``run_loop``."""

    robot: object
    config: platform.PlatformConfig
    settings: nmpc.NMPCConfig = nmpc.NMPCConfig()
    solver: str = "rti"
    cache_dir: str | None = None
    workers: int = 1
    supervisor: object = None
    """Truthy: the NMPC runs with the supervisor (``validate --supervisor`` sets a ``Supervisor`` here)."""

    def run(self, logs, progress=None) -> list:
        """(LoopReport, solve summary) per drive (each previewed: the NMPC knows its future)."""
        jobs = [NMPCJob(self.robot, self.config, self.settings, self.solver, bool(self.supervisor), log.cues) for log in logs]
        return run_all(jobs, self.cache_dir, self.workers, progress)
