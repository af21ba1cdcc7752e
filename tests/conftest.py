"""Shared fixtures. The test session runs JAX in float64, so that the physics is checked at NumPy's
precision (toggling x64 inside one process is unreliable); test_float32.py covers float32 in a subprocess."""

import jax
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
