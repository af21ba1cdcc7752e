"""The shipped policy: better than holding still on every validation drive and on real data; NumPy and
JAX agree on it over 1000 steps."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmca import evaluate
from jaxmca.deploy import NumpyMCA
from jaxmca.env import MotionCueingEnv, rollout_drives
from safety import limit_violations

SHIPPED = os.path.join(os.path.dirname(__file__), "..", "policies", "kr500.npz")


@pytest.fixture(scope="module")
def mca():
    return NumpyMCA.load(SHIPPED)


@pytest.fixture(scope="module")
def drives():
    return evaluate.drives(None)


def test_shipped_policy_beats_zero_motion_everywhere(mca, drives):
    rows = evaluate.evaluate(mca, drives)
    assert len(rows) == 16  # 15 validation drives and comma2k19
    worse = [r for r in rows if not r["J"] < r["J_zero_motion"]]
    assert not worse, evaluate.table(worse)


def test_numpy_mca_and_jax_env_agree_on_the_shipped_policy(mca, drives):
    """The same network evaluated in JAX inside the env's rollout, against the NumPy MCA: 1000 steps."""

    def jax_policy(obs):
        x = (obs - mca.obs_mean) / mca.obs_std
        for i, (w, b) in enumerate(mca.layers):
            x = x @ w + b
            x = jnp.tanh(x) if i < len(mca.layers) - 1 else x
        return x

    refs = drives[0].cues[None, :1000]
    env = MotionCueingEnv(np.concatenate([refs] * 2, axis=1), window_steps=50)
    _, q_jax, _ = jax.jit(lambda r: rollout_drives(env, jax_policy, r))(jnp.asarray(refs))
    q_np, _ = mca.run_drive(refs[0, :, :3], refs[0, :, 3:])
    assert np.abs(np.asarray(q_jax[0]) - q_np).max() <= 1e-4
    assert np.ptp(q_np, axis=0).max() > 0.01
    assert limit_violations(mca.robot, mca.config.dt_s, np.vstack([mca.robot.q_neutral_rad, q_np])) == 0


@pytest.mark.parametrize("kind", ["lagging", "glitching"])
def test_measured_joints_never_push_the_command_stream_out_of_limits(mca, drives, kind):
    """Closed loop with a platform that lags the command by 5 steps, or with a sensor that reports
    random in-range joints 5 % of the time: the emitted commands still keep q, qdot, qddot limits."""
    rng = np.random.default_rng(0)
    lim = mca.robot.limits
    refs = drives[1].cues[:1500]
    mca.reset()
    commands = [mca.state.q_rad.copy()]
    for f, w in zip(refs[:, :3], refs[:, 3:]):
        if kind == "lagging":
            measured = commands[max(len(commands) - 6, 0)]
        else:
            measured = rng.uniform(lim.q_min_rad, lim.q_max_rad) if rng.random() < 0.05 else commands[-1]
        commands.append(mca.step(f, w, measured_q=measured).q_rad.copy())
    assert limit_violations(mca.robot, mca.config.dt_s, np.array(commands)) == 0


def test_malformed_references_raise_by_name_and_change_nothing(mca):
    mca.reset()
    before = mca.state
    for f_ref, omega_ref, name in (([1.0, 2.0], [0.0] * 3, "f_ref"), ([0.0, 0.0, 9.81], "abc", "omega_ref"), (None, [0.0] * 3, "f_ref")):
        with pytest.raises(ValueError, match=f"{name}: expected three numbers"):
            mca.step(f_ref, omega_ref)
        assert mca.state is before
    assert mca.step([np.nan, 0.0, 9.81], [0.0] * 3).input_rejected  # NaN is a value: the platform brakes
