"""The shipped policy: better than holding still on every validation drive and on real data; NumPy and
JAX agree on it over 1000 steps."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from safety import limit_violations

from jaxmca.deploy import NumpyMCA, run_loop
from jaxmca.deploy.cli import main as deploy_main
from jaxmca.env import MotionCueingEnv, rollout_drives
from jaxmca.policies import SHIPPED_POLICY as SHIPPED
from jaxmca.policies import SHIPPED_PROVENANCE as PROVENANCE
from jaxmca.reference.cuelog import CueLog, read_csv, write_csv
from jaxmca.reference.datasets import REAL_DRIVE, VALIDATION_NAMES
from jaxmca.validation import evaluate


@pytest.fixture(scope="module")
def mca():
    return NumpyMCA.load(SHIPPED)


@pytest.fixture(scope="module")
def drives():
    return evaluate.drives(None)


def test_shipped_policy_beats_zero_motion_everywhere(mca, drives):
    rows = evaluate.evaluate(mca, drives)
    assert len(rows) == len(VALIDATION_NAMES) + 1  # the validation drives and comma2k19
    worse = [r for r in rows if not r["J"] < r["J_zero_motion"]]
    assert not worse, evaluate.table(worse)


def test_the_shipped_policy_is_the_recipe_the_warm_start_preset_names(mca):
    """Its provenance records the preset it was trained with, and the preset still holds those settings (so
    `python -m jaxmca.train --preset warm_start` reproduces it); the file's network is the recipe's."""
    from jaxmca import ppo

    with open(PROVENANCE) as f:
        record = json.load(f)
    assert record["preset"] == "warm_start" and record["seed"] == 0
    assert ppo.PPOConfig.from_dict(record["ppo"]) == ppo.preset("warm_start")
    assert [kernel.shape[1] for kernel, _ in mca.policy.layers[:-1]] == list(ppo.preset("warm_start").policy_hidden)


def test_numpy_mca_and_jax_env_agree_on_the_shipped_policy(mca, drives):
    """The same network evaluated in JAX inside the env's rollout, against the NumPy MCA: 1000 steps."""

    def jax_policy(obs):
        return mca.policy.action(obs, jnp)

    refs = drives[0].cues[None, :1000]
    env = MotionCueingEnv(np.concatenate([refs] * 2, axis=1), window_steps=50)
    _, q_jax, _, _ = jax.jit(lambda r: rollout_drives(env, jax_policy, r))(jnp.asarray(refs))
    q_np, _ = mca.run_drive(refs[0, :, :3], refs[0, :, 3:])
    assert np.abs(np.asarray(q_jax[0]) - q_np).max() <= 1e-4
    assert np.ptp(q_np, axis=0).max() > 0.01
    assert limit_violations(mca.robot, mca.config.dt_s, np.vstack([mca.robot.q_neutral_rad, q_np])) == 0


@pytest.mark.parametrize("kind", ["lagging", "glitching"])
def test_measured_joints_never_push_the_command_stream_out_of_limits(mca, drives, kind):
    """Closed loop with a platform that lags the command by 5 steps (the MCA not told), or with a sensor
    that reports random in-range joints 5 % of the time: the emitted commands still keep every limit."""
    rng = np.random.default_rng(0)
    lim = mca.robot.limits
    refs = drives[1].cues[:1500]
    mca.reset()
    commands = [mca.command_q_rad.copy()]
    for f, w in zip(refs[:, :3], refs[:, 3:]):
        if kind == "lagging":
            measured = commands[max(len(commands) - 6, 0)]
        else:
            measured = rng.uniform(lim.q_min_rad, lim.q_max_rad) if rng.random() < 0.05 else commands[-1]
        commands.append(mca.step(f, w, measured_q=measured).q_rad.copy())
    assert limit_violations(mca.robot, mca.config.dt_s, np.array(commands)) == 0


def test_a_platform_delay_the_mca_knows_is_not_a_tracking_error(mca, drives):
    f, w = drives[1].cues[:800, :3], drives[1].cues[:800, 3:]
    open_loop = run_loop(mca, f, w)
    mca.measurement_delay_steps = 3
    try:
        delayed = run_loop(mca, f, w, lag_steps=3)
        with pytest.raises(ValueError, match="measurement_delay_steps: must be an int >= 0"):
            mca.measurement_delay_steps = -1
    finally:
        mca.measurement_delay_steps = 0
    np.testing.assert_allclose(delayed.q_rad, open_loop.q_rad, atol=1e-12)
    assert not delayed.command_limited.any()
    untold = run_loop(mca, f, w, lag_steps=3)  # the MCA takes the delay for a tracking error and chases it
    assert np.abs(untold.q_rad - open_loop.q_rad).max() > 1e-2
    assert limit_violations(mca.robot, mca.config.dt_s, np.vstack([mca.robot.q_neutral_rad, untold.q_rad])) == 0


def test_real_time_loop_cli_writes_the_command_stream(tmp_path):
    drive = tmp_path / "short.csv"
    log = read_csv(REAL_DRIVE)
    keep = log.time_s <= 3.0
    write_csv(drive, CueLog(log.time_s[keep], log.f_m_s2[keep], log.omega_rad_s[keep], name="short"))
    assert deploy_main([SHIPPED, "--drive", str(drive), "--realtime", "--lag-steps", "2", "--out", str(tmp_path / "loop")]) == 0
    table = np.loadtxt(tmp_path / "loop" / "commands.csv", delimiter=",", skiprows=1)
    assert table.shape == (250, 17)  # 3 s at 12 ms, from t = 0
    assert table[:, -1].sum() == 0  # the supervisor, on by default, had nothing to do
    robot = NumpyMCA.load(SHIPPED).robot
    assert limit_violations(robot, 0.012, np.vstack([robot.q_neutral_rad, table[:, 1:7]])) == 0
    assert (tmp_path / "loop" / "cues.png").stat().st_size > 5_000
    with pytest.raises(SystemExit):
        deploy_main([SHIPPED, "--drive", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "none")])
    assert not (tmp_path / "none").exists()


def test_malformed_references_raise_by_name_and_change_nothing(mca):
    mca.reset()
    before = mca.state
    for f_ref, omega_ref, name in (([1.0, 2.0], [0.0] * 3, "f_ref"), ([0.0, 0.0, 9.81], "abc", "omega_ref"), (None, [0.0] * 3, "f_ref")):
        with pytest.raises(ValueError, match=f"{name}: expected three numbers"):
            mca.step(f_ref, omega_ref)
        assert mca.state is before
    assert mca.step([np.nan, 0.0, 9.81], [0.0] * 3).input_rejected  # NaN is a value: the platform brakes
