"""The provenance every run and report records: its git revision says when what ran was not a commit."""

import importlib.util
import shutil
import subprocess

import pytest

from jaxmca import files


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_revision_is_marked_dirty_when_tracked_files_differ_from_it(tmp_path):
    """``files.py`` copied into a fresh repository: clean at its commit; '+dirty' once a tracked file
    changes; an untracked file (a run folder) does not count."""
    package = tmp_path / "pkg"
    package.mkdir()
    shutil.copy(files.__file__, package / "files.py")
    git = lambda *args: subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True, text=True).stdout.strip()  # noqa: E731
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first")
    spec = importlib.util.spec_from_file_location("copied_files", package / "files.py")
    copied = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(copied)
    head = git("rev-parse", "--short", "HEAD")
    assert copied.git_revision() == head
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "metrics.jsonl").write_text("{}\n")
    assert copied.git_revision() == head
    with open(package / "files.py", "a") as f:
        f.write("# changed\n")
    assert copied.git_revision() == head + "+dirty"
    assert copied.provenance()["git_revision"] == head + "+dirty"
