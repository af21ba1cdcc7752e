"""A wheel, not the checkout: ``pip install`` of the built wheel into a fresh virtual environment can
validate the shipped MCA on a drive it was never trained on, with the policy and the tuned baselines found
through the package, its compiled step built from the wheel's policy file into an empty cache. The environment
sees the installed dependencies (``--system-site-packages``) but its own jaxmca, run from outside the
repository, so nothing of the checkout is on its path."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from jaxmca.reference.datasets import REAL_DRIVE

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_the_wheel_validates_the_shipped_mca_outside_the_checkout(tmp_path):
    source = tmp_path / "source"  # a copy, so the build leaves nothing in the checkout
    shutil.copytree(ROOT, source, symlinks=True, ignore=shutil.ignore_patterns(".git", "runs", "site", "build", "dist", "*.egg-info", "__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "--wheel-dir", str(tmp_path / "dist"), str(source)],
                   check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("jaxmca-*.whl"))
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(tmp_path / "venv")], check=True)
    python = str(tmp_path / "venv" / "bin" / "python")
    subprocess.run([python, "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel)], check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([python, "-c", "import jaxmca.policies as p; print(p.__file__); print(p.SHIPPED_POLICY)"], cwd=work,
                           check=True, capture_output=True, text=True).stdout.split()
    assert all(str(tmp_path / "venv") in path for path in where), where  # the wheel's copy, not the checkout's
    env = dict(os.environ, JAXMCA_CACHE=str(tmp_path / "cache"), JAXMCA_REQUIRE_COMPILED="1")  # a fresh cache: the build happens here
    backend = subprocess.run([python, "-c", "from jaxmca.deploy import NumpyMCA; from jaxmca.policies import SHIPPED_POLICY; "
                              "print(NumpyMCA.load(SHIPPED_POLICY).backend)"], cwd=work, env=env, capture_output=True, text=True)
    assert backend.stdout.strip() == "compiled", backend.stdout + backend.stderr  # built from the wheel's policy file, not fallen back
    drive = shutil.copy(REAL_DRIVE, work / "comma2k19_minute.csv")  # a real car: no vehicle model of this repository
    done = subprocess.run([python, "-m", "jaxmca.validate", "--mca", "drl,cw,zero", "--data", drive, "--out", "report"], cwd=work,
                          env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((work / "report" / "report.json").read_text())
    assert report["mcas"] == ["drl", "cw", "zero"]
    (row,) = report["rows"]
    assert row["mca"]["drl"]["envelope_exits"] == 0
    assert row["mca"]["drl"]["J"] < row["mca"]["zero"]["J"]  # the shipped policy, not an empty one


def test_the_cuda_extra_pins_the_same_jax_as_the_cpu_install():
    """``pip install -e ".[cuda]"`` must give the jax the CPU install pins (brax 0.14.2 breaks on jax 0.10), with
    the CUDA plugin of that version."""
    import re
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = {re.match(r"jax\[(\w+)\]==(\S+)$", spec).groups() for spec in project["dependencies"] + project["optional-dependencies"]["cuda"]
            if spec.startswith("jax[")}
    assert {kind for kind, _ in pins} == {"cpu", "cuda12"}, pins
    assert len({version for _, version in pins}) == 1, pins
