"""The NumPy platform model must run without importing JAX."""

import subprocess
import sys

SCRIPT = """
import sys
import numpy as np
from jaxmca import platform, cueing, metrics, evaluate, data
from jaxmca import deploy, baselines, validation, reference, mlp, constants
from jaxmca.deploy import cli, loop, mca, policy_file
from jaxmca.reference import cuelog, datasets, plots, preprocessing
from jaxmca.baselines import zero_motion
from jaxmca.validation import evaluate
from jaxmca.robot import kr500
robot, config = kr500(), platform.PlatformConfig()
state, out = platform.step_jerk(robot, config, platform.initial_state(robot, config), np.zeros(6))
loaded = sorted(m for m in sys.modules if m == "jax" or m.startswith(("jax.", "jaxlib", "flax", "brax")))
print(",".join(loaded) or "none")
"""


def test_deployment_modules_import_without_jax():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip().splitlines()[-1] == "none"
