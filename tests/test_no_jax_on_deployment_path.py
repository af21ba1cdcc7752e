"""The deployment path (platform model, NumPy MCA, shaped washout, supervisor, baselines, validation) runs without importing JAX."""

import os
import subprocess
import sys

SCRIPT = """
import sys
import numpy as np
from jaxmca import platform, cueing, metrics, evaluate, data
from jaxmca import deploy, baselines, validation, reference, mlp, constants
from jaxmca.deploy import cli, loop, mca, policy_file
from jaxmca.reference import cuelog, datasets, plots, preprocessing
from jaxmca.baselines import tune_washout, washout, zero_motion
from jaxmca.validation import evaluate, validate
from jaxmca import vestibular
from jaxmca import envelope, filters, records
from jaxmca.robot import kr500
robot, config = kr500(), platform.PlatformConfig()
state, out = platform.step_jerk(robot, config, platform.initial_state(robot, config), np.zeros(6))
cw = washout.WashoutMCA(tune_washout.load_tuned(), robot, config)
cw.supervisor = deploy.Supervisor(robot, config)
cw.step(np.array([1.0, 0.0, 9.81]), np.zeros(3))
drl = deploy.NumpyMCA.load("policies/kr500.npz")
drl.supervisor = deploy.Supervisor(drl.robot, drl.config)
drl.step(np.array([1.0, 0.0, 9.81]), np.zeros(3))
from jaxmca import shaped_mca as shaped
rng = np.random.default_rng(0)
layers = [(rng.normal(0.0, 0.1, (42, 8)), np.zeros(8)), (rng.normal(0.0, 0.1, (8, 6)), np.zeros(6))]
shaped_mca = shaped.ShapedWashoutMCA(policy_file.Policy(layers, "tanh", "mean", np.zeros(42), np.ones(42), robot, config,
                                                        washout=tune_washout.load_tuned(tune_washout.TUNED_FELT).to_dict(),
                                                        shaping=shaped.Shaping().to_dict()))
shaped_mca.supervisor = deploy.Supervisor(robot, config)
shaped_mca.step(np.array([1.0, 0.0, 9.81]), np.zeros(3))
loaded = sorted(m for m in sys.modules if m == "jax" or m.startswith(("jax.", "jaxlib", "flax", "brax")))
print(",".join(loaded) or "none")
"""


def test_deployment_modules_import_without_jax():
    root = os.path.join(os.path.dirname(__file__), "..")
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=True, cwd=root)
    assert out.stdout.strip().splitlines()[-1] == "none"


NUMPY_MCA_ONLY = """
import sys
import numpy as np
from jaxmca.deploy import NumpyMCA
mca = NumpyMCA.load("policies/kr500.npz")
mca.step(np.array([1.0, 0.0, 9.81]), np.zeros(3))
print(",".join(sorted(m for m in sys.modules if m == "scipy" or m.startswith("scipy."))) or "none")
"""


def test_the_numpy_mca_steps_without_scipy():
    """The deployed MCA needs NumPy alone: the modules it imports load SciPy only inside the functions that use it."""
    root = os.path.join(os.path.dirname(__file__), "..")
    out = subprocess.run([sys.executable, "-c", NUMPY_MCA_ONLY], capture_output=True, text=True, timeout=120, check=True, cwd=root)
    assert out.stdout.strip().splitlines()[-1] == "none"
