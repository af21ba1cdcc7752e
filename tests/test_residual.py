"""The residual policy (a separate variant of the MCA): the env adds its base to every action, the warm
start clones the residual that reproduces the teacher (zero), the policy file carries the base, and the
NumPy MCA adds it as the env does."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import ppo, warm_start
from jaxmca.deploy import NumpyMCA, PolicyFileError, policy_file
from jaxmca.env import MotionCueingEnv, objective_per_drive, rollout_drives
from jaxmca.platform import PlatformConfig
from jaxmca.reference import datasets
from jaxmca.reference.datasets import simulate_split
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.robot import kr500

ROOT = os.path.join(os.path.dirname(__file__), "..")


@pytest.fixture(scope="module")
def drives():
    return np.stack([log.cues for log in simulate_split("validation")])[[0, 8]].astype(np.float32)


def zero_policy(obs):
    return jnp.zeros(obs.shape[:-1] + (6,), obs.dtype)


def test_a_residual_env_gives_the_platform_its_base_action_plus_the_policys(drives):
    env = MotionCueingEnv(drives, window_steps=100)
    teacher = warm_start.teacher_from_observation(env, warm_start.load_teacher())
    residual = env.with_base(teacher)
    assert env.base_policy is None and residual.base_policy is teacher  # the env it came from is left alone
    felt_zero_residual = rollout_drives(residual, zero_policy, drives[:, :400])[0]
    felt_teacher = rollout_drives(env, teacher, drives[:, :400])[0]
    felt_still = rollout_drives(env, zero_policy, drives[:, :400])[0]
    np.testing.assert_allclose(felt_zero_residual, felt_teacher, atol=1e-9)
    assert np.abs(np.asarray(felt_teacher) - np.asarray(felt_still)).max() > 0.05  # the teacher moves the driver

    state = env.reset(jax.random.PRNGKey(3))
    for _ in range(5):  # a few steps in, so the teacher's action is not the rest state's
        state = env.step(state, teacher(state.obs))
    push = jnp.array([0.2, -0.1, 0.05, 0.1, -0.2, 0.3])
    by_residual = residual.step(state, push)
    by_hand = env.step(state, push + teacher(env._observe(state.pipeline_state)))
    np.testing.assert_allclose(by_residual.pipeline_state.platform.q_rad, by_hand.pipeline_state.platform.q_rad, atol=1e-12)
    np.testing.assert_allclose(by_residual.reward, by_hand.reward, atol=1e-9)
    assert not np.allclose(by_residual.pipeline_state.platform.q_rad, env.step(state, push).pipeline_state.platform.q_rad)


def test_the_warm_start_of_a_residual_policy_clones_a_zero_residual(drives):
    env = MotionCueingEnv(drives[:, :300], window_steps=100)
    config = ppo.preset("smoke", warm_start="feedback_washout", residual=True, warm_start_updates=300, warm_start_batch=256,
                        warm_start_dagger_rounds=1)
    params, figures = warm_start.warm_start_params(env, config)
    assert figures["residual"] is True and figures["action_variance"] < 1e-20  # every label is the teacher less itself
    assert figures["action_mse_after"] < 1e-5 and figures["action_mse_after"] < figures["action_mse_before"]
    assert figures["value_mse_after"] < figures["return_variance"]  # the value fit still learns the teacher's returns
    assert np.isfinite(figures["dagger"][0]["clone_train_J"])
    visited = warm_start.demonstrations(env, warm_start.load_teacher(), env.references).observations
    assert np.abs(np.asarray(warm_start.student_actor(env, config, params)(jnp.asarray(visited)))).max() < 0.02
    with pytest.raises(ValueError, match="without a base policy"):
        warm_start.warm_start_params(env.with_base(zero_policy), config)


def test_the_residual_setting_needs_a_teacher_and_a_boolean():
    with pytest.raises(ValueError, match="'residual': true needs a base policy"):
        ppo.preset("smoke", residual=True)
    with pytest.raises(ValueError, match="'residual': must be true or false"):
        ppo.preset("smoke", warm_start="feedback_washout", residual="yes")


def zero_network_policy(base):
    layers = [(np.zeros((42, 8)), np.zeros(8)), (np.zeros((8, 6)), np.zeros(6))]
    return policy_file.Policy(layers, "tanh", "mean", np.zeros(42), np.ones(42), kr500(), PlatformConfig(), base=base)


def test_a_residual_policy_file_carries_its_base_and_its_numpy_mca_drives_as_the_teacher_in_jax(tmp_path, drives):
    """A residual policy whose network outputs zero is its base: through the NumPy MCA (float64) it
    drives a drive as the teacher does through the JAX platform model."""
    teacher = warm_start.load_teacher()
    path = tmp_path / "residual.npz"
    policy_file.write(path, zero_network_policy(teacher))
    mca = NumpyMCA.load(path)
    assert mca.policy.variant == "residual" and mca.policy.base == teacher
    drive = drives[0, :500].astype(np.float64)
    _, felt = mca.run_drive(drive[:, :3], drive[:, 3:])
    env = MotionCueingEnv(drives, window_steps=100)
    in_jax = warm_start.demonstrations(env, teacher, drives[:1, :500]).felt[0]
    np.testing.assert_allclose(felt, in_jax, atol=1e-6)

    pure_path = tmp_path / "pure.npz"
    policy_file.write(pure_path, zero_network_policy(None))
    assert NumpyMCA.load(pure_path).policy.variant == "pure"
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files if k != "base/k_tilt_roll"}
    np.savez(tmp_path / "cut.npz", **entries)
    with pytest.raises(PolicyFileError, match="cut.npz: a residual policy without base gain.*k_tilt_roll"):
        policy_file.read(tmp_path / "cut.npz")


def test_a_residual_run_trains_on_its_base_and_exports_a_residual_policy(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "jaxmca.train", "--preset", "smoke", "--out", str(out), "--no-progress",
           "--set", 'warm_start="feedback_washout"', "--set", "residual=true", "--set", "warm_start_updates=50",
           "--set", "warm_start_batch=256", "--set", "imitation_coef=0.5"]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=900, capture_output=True)
    recorded = json.loads((out / "warm_start.json").read_text())
    assert recorded["residual"] is True
    policy = policy_file.read(out / "policy.npz")
    assert policy.variant == "residual" and policy.base.to_dict() == recorded["teacher_params"]
    first = json.loads((out / "metrics.jsonl").read_text().splitlines()[0])  # the clone, before PPO: near its base
    _, test_refs = datasets.split_arrays(None, 0, ReferencePreprocessing())
    env = MotionCueingEnv(test_refs, window_steps=200)
    teacher_j = float(warm_start.teacher_objective(env, test_refs)(policy.base)[0])
    zero_j = float(objective_per_drive(env, zero_policy, jnp.asarray(test_refs))[0][0])
    # far nearer its base than zero motion (50 updates leave a residual that a faint teacher's PCC notices)
    assert abs(first["test_J"] - teacher_j) < 0.15 * (zero_j - teacher_j) and teacher_j < zero_j - 2.0, (first["test_J"], teacher_j, zero_j)
