"""Shared fixtures. The test session runs JAX in float64, so that the physics is checked at NumPy's
precision (toggling x64 inside one process is unreliable); test_float32.py covers float32 in a subprocess.

XLA's persistent compilation cache (one folder for every worker and the training runs the tests start as
subprocesses, which inherit the environment): the same program compiled by many tests is compiled once. Its
eviction limit turns on its file lock, so that workers never read an entry another is writing. A folder set in
``JAX_COMPILATION_CACHE_DIR`` is kept."""

import os
import tempfile

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"jaxmca-tests-xla-cache-{os.getuid()}"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))  # bytes; any limit takes the lock

import jax  # noqa: E402  (after the cache's settings)
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from jaxmca import jax_backend  # noqa: E402, F401  (after the x64 switch; registers the pytrees)
from jaxmca.platform import PlatformConfig  # noqa: E402
from jaxmca.robot import kr500  # noqa: E402


@pytest.fixture(scope="session")
def robot():
    return kr500()


@pytest.fixture(scope="session")
def config():
    return PlatformConfig()


def random_joints(robot, rng, n, margin_rad=0.05):
    """n joint vectors drawn uniformly inside the joint limits (less a margin)."""
    lim = robot.limits
    return rng.uniform(lim.q_min_rad + margin_rad, lim.q_max_rad - margin_rad, size=(n, 6))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
