"""Writing files whole or not at all."""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import subprocess
import tempfile


@contextlib.contextmanager
def atomic_path(path, suffix=""):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` (with the usual
    permissions), on any error it is removed and ``path`` is left as it was."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path, value, indent=2) -> None:
    """Write ``value`` as JSON, atomically: the file appears whole or not at all."""
    with atomic_path(path, ".json") as tmp, open(tmp, "w") as f:
        json.dump(value, f, indent=indent)
        f.write("\n")


def write_text(path, text: str) -> None:
    """Write a text file atomically."""
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)


def git_revision() -> str:
    """The short git revision of the checkout this package runs from, with ``+dirty`` when tracked files
    differ from it (what ran is then not that commit); '' outside a checkout."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10, cwd=here).stdout.strip()
        changed = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, timeout=10,
                                 cwd=here).stdout.strip()
        return revision + ("+dirty" if revision and changed else "")
    except (OSError, subprocess.SubprocessError):
        return ""


def provenance() -> dict:
    """Today's date, the git revision and the machine, for the records a run or a report writes."""
    return {"date": datetime.date.today().isoformat(), "git_revision": git_revision(),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"}
