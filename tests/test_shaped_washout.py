"""The input shaping of the classical washout (``jaxmca.shaped_washout``) against the washout's own scan."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import shaped_washout as sw
from jaxmca.baselines import tune_washout, washout
from jaxmca.env import MotionCueingEnv


@pytest.fixture(scope="module")
def drives():
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    logs = simulate_split("validation")
    return np.stack([ReferencePreprocessing().apply(logs[i]).cues[:900] for i in (5, 9)])  # a harsh braking, a slalom


@pytest.fixture(scope="module")
def env(drives):
    return sw.ShapedWashoutEnv(MotionCueingEnv(drives, window_steps=400), tune_washout.load_tuned(tune_washout.TUNED_FELT))


def test_a_zero_shaping_is_the_washout_and_a_constant_one_the_washout_of_shifted_cues(env, drives):
    zero = lambda obs: jnp.zeros(obs.shape[:-1] + (6,))  # noqa: E731
    felt, _ = jax.jit(lambda r: sw.rollout_drives(env, zero, r))(jnp.asarray(drives))
    own = jax.jit(jax.vmap(lambda r: washout.rollout(env.robot, env.platform_config, env.params, r)[0]))(jnp.asarray(drives))
    np.testing.assert_allclose(np.asarray(felt), np.asarray(own), atol=1e-9)
    assert np.ptp(np.asarray(felt)[..., :2]) > 1.0  # the washout moves the driver on these drives

    action = np.array([0.5, -0.25, 0.0, 0.0, 0.0, 2.0])  # the last entry clips to 1
    shift = np.concatenate([env.shaping.f_scale_m_s2 * action[:3], env.shaping.omega_scale_rad_s * np.minimum(action[3:], 1.0)])
    constant = lambda obs: jnp.broadcast_to(jnp.asarray(action), obs.shape[:-1] + (6,))  # noqa: E731
    felt, _ = jax.jit(lambda r: sw.rollout_drives(env, constant, r))(jnp.asarray(drives))
    own = jax.jit(jax.vmap(lambda r: washout.rollout(env.robot, env.platform_config, env.params, r)[0]))(jnp.asarray(drives + shift))
    np.testing.assert_allclose(np.asarray(felt), np.asarray(own), atol=1e-9)


def test_the_env_steps_as_the_rollout_and_restarts_the_filters_with_the_window(env, drives):
    """From a fresh state at a drive's start, ``transition`` under zero action follows the washout's own run."""
    start = env._fresh(jax.random.PRNGKey(0))
    es = dataclasses.replace(start.env, t=jnp.zeros((), jnp.int32), window_len=jnp.asarray(400, jnp.int32))
    state = sw.ShapedState(es, start.filters)
    step = jax.jit(lambda s: env.transition(s, jnp.zeros(6)))
    felt = []
    for _ in range(400):
        out = step(state)
        felt.append(np.concatenate([out.felt.specific_force_m_s2, out.felt.omega_rad_s]))
        state = out.next
    stored = drives[int(es.drive), :400].astype(np.float32).astype(np.float64)  # the env keeps its drives in float32
    own = np.asarray(washout.rollout(env.robot, env.platform_config, env.params, jnp.asarray(stored))[0])
    np.testing.assert_allclose(np.array(felt), own, atol=1e-9)
    assert int(state.env.window_step) == 0 and all(np.all(np.asarray(x) == 0) for x in jax.tree_util.tree_leaves(state.filters))
