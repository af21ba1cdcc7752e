"""The reward-weight sweep on a real PostgreSQL server: two worker processes share one study."""

import importlib.util
import json
import os

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
SMOKE = os.path.join(ROOT, "sweeps", "smoke.toml")


def _postgres_bindir() -> str | None:
    """Debian keeps PostgreSQL's server programs in /usr/lib/postgresql/<version>/bin, off PATH."""
    import glob
    import shutil

    for bindir in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if os.path.exists(os.path.join(bindir, "initdb")):
            return bindir
    initdb = shutil.which("initdb")
    return os.path.dirname(initdb) if initdb else None


@pytest.fixture
def postgres_url():
    """A throwaway PostgreSQL cluster on a free loopback port (initdb in a temp dir, pg_ctl), stopped after.

    Skipped where PostgreSQL is not installed, unless JAXMCA_REQUIRE_POSTGRES is set (.ci/run sets it)."""
    import pwd
    import shutil
    import socket
    import subprocess
    import tempfile

    bindir = _postgres_bindir()
    if bindir is None or importlib.util.find_spec("psycopg2") is None:
        missing = "PostgreSQL's initdb" if bindir is None else "psycopg2 (pip install psycopg2-binary)"
        if os.environ.get("JAXMCA_REQUIRE_POSTGRES"):
            pytest.fail(f"{missing} not found; .ci/run installs Debian's postgresql and the dev extra")
        pytest.skip(f"{missing} not installed")
    root = tempfile.mkdtemp(prefix="jaxmca-pg-")
    os.chmod(root, 0o755)
    as_server_user = []
    if os.geteuid() == 0:  # initdb refuses to run as root: the cluster belongs to Debian's postgres user
        user = pwd.getpwnam("postgres")
        os.chown(root, user.pw_uid, user.pw_gid)
        as_server_user = ["runuser", "-u", "postgres", "--"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    data = os.path.join(root, "data")
    pg_ctl = [*as_server_user, os.path.join(bindir, "pg_ctl"), "-D", data]
    subprocess.run([*as_server_user, os.path.join(bindir, "initdb"), "-D", data, "-U", "jaxmca", "--auth=trust", "-E", "UTF8"],
                   check=True, capture_output=True)
    subprocess.run([*pg_ctl, "-l", os.path.join(root, "server.log"), "-w", "-o", f"-p {port} -k {root} -c listen_addresses=127.0.0.1", "start"],
                   check=True, capture_output=True)
    try:
        yield f"postgresql+psycopg2://jaxmca@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*pg_ctl, "-m", "immediate", "-w", "stop"], capture_output=True)
        shutil.rmtree(root, ignore_errors=True)


def test_smoke_sweep_with_two_workers_on_postgresql(tmp_path, postgres_url):
    """Two worker processes share a study on a real PostgreSQL server, a trial each (in a subprocess: float32
    training; ``test_sweep.py`` runs the smoke sweep's four trials on SQLite)."""
    import subprocess
    import sys

    import optuna

    args = ["--config", SMOKE, "--storage", postgres_url, "--study", "pg", "--trials", "2", "--out", str(tmp_path / "pg")]
    subprocess.run([sys.executable, "-m", "jaxmca.train", "--sweep", *args], cwd=ROOT, check=True, timeout=900, capture_output=True)
    trials = optuna.load_study(study_name="pg", storage=postgres_url).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.COMPLETE] * 2
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 2
    best = json.loads((tmp_path / "pg" / "best_reward_weights.json").read_text())
    assert best["selection"] == "J" and best["selection_value"] == min(t.value for t in trials)
