"""The supervisor keeps any MCA, however it behaves, inside the joint limits and the cockpit envelope,
and hands back without a jump."""


import numpy as np
import pytest
from safety import limit_violations

from jaxmca import cueing, envelope, kinematics
from jaxmca.baselines.washout import WashoutMCA, WashoutParams
from jaxmca.deploy import NumpyMCA, Supervisor
from jaxmca.deploy.supervisor import SupervisorConfig
from jaxmca.policies import SHIPPED_POLICY as SHIPPED

AT_REST = (np.array([0.0, 0.0, 9.81]), np.zeros(3))


def drive_with(mca, actions, seconds=10.0, refs=None):
    """Commands (T+1, 6), relative envelope margins (T,) and supervised flags (T,) of ``mca`` whose policy
    is replaced by ``actions(k, obs)`` (None: its own)."""
    pos0, rot0 = kinematics.head_pose(mca.robot, mca.robot.q_neutral_rad)
    mca.reset()
    q, margins, acted = [mca.command_q_rad], [], []
    for k in range(int(seconds / mca.config.dt_s)):
        f, w = AT_REST if refs is None else (refs[k, :3], refs[k, 3:])
        if actions is None:
            command = mca.step(f, w)
        else:
            obs = cueing.observation(mca.robot, mca.head_origin_m, mca.state, mca.felt, f, w)
            command = mca.step_with_action(actions(k, obs), f, w)
        q.append(command.q_rad)
        acted.append(command.supervised)
        margins.append(float(envelope.margin(envelope.CockpitEnvelope(), pos0, rot0, command.head_pos_m, command.head_rot, command.specific_force_m_s2)))
    return np.array(q), np.array(margins), np.array(acted)


@pytest.fixture(params=["compiled", "numpy"])
def mca(request):
    mca = NumpyMCA.load(SHIPPED, backend=request.param)
    assert mca.backend == request.param
    return mca


def test_without_the_supervisor_a_policy_at_full_action_turns_the_driver_over(mca):
    q, margins, acted = drive_with(mca, lambda k, obs: np.ones(6))
    assert margins.min() < -1.0 and not acted.any()  # past 60 deg of roll or pitch: joint limits alone allow it
    assert limit_violations(mca.robot, mca.config.dt_s, q) == 0


@pytest.mark.parametrize("kind", ["plus_one", "random", "nan"])
def test_the_supervisor_keeps_any_policy_inside_the_envelope_and_the_limits(mca, kind):
    rng = np.random.default_rng(1)
    actions = {"plus_one": lambda k, obs: np.ones(6), "random": lambda k, obs: rng.uniform(-1, 1, 6), "nan": lambda k, obs: np.full(6, np.nan)}[kind]
    mca.supervisor = Supervisor(mca.robot, mca.config)
    q, margins, acted = drive_with(mca, actions)
    assert margins.min() > 0.0, margins.min()
    assert limit_violations(mca.robot, mca.config.dt_s, q) == 0  # also across every hand-over: no jump
    assert acted.any() and mca.supervisor.steps_acted == acted.sum()
    if kind == "nan":
        assert acted.all() and np.abs(q - mca.robot.q_neutral_rad).max() < 1e-12  # it never hands back to NaN


def test_the_supervisor_hands_back_once_the_cockpit_is_safe_and_still(mca):
    """Full action for 3 s, then the shipped policy again: the supervisor takes over, brings the cockpit
    back, and hands back to the policy for good (a zero action would not do: zero jerk keeps accelerating)."""
    mca.supervisor = Supervisor(mca.robot, mca.config)
    q, margins, acted = drive_with(mca, lambda k, obs: np.ones(6) if k < 250 else mca.policy.action(obs), seconds=15.0)
    first, last = np.argmax(acted), len(acted) - 1 - np.argmax(acted[::-1])
    assert 0 < first < 250 < last < len(acted) - 100  # took over during the full action, handed back after
    assert not acted[last + 1:].any()  # the policy then keeps it
    speed = np.abs(np.diff(q[last:last + 3], axis=0)).max() / mca.config.dt_s
    assert margins[last] >= SupervisorConfig().release_margin - 0.05 and speed < 0.05
    assert limit_violations(mca.robot, mca.config.dt_s, q) == 0


def test_the_supervisor_does_not_act_on_an_ordinary_drive(mca):
    from jaxmca.reference.datasets import real_drive

    refs = mca.preprocessing.apply(real_drive(None)).cues[:2000]
    plain = drive_with(mca, None, seconds=2000 * 0.012, refs=refs)[0]
    mca.supervisor = Supervisor(mca.robot, mca.config)
    supervised, _, acted = drive_with(mca, None, seconds=2000 * 0.012, refs=refs)
    assert not acted.any()
    np.testing.assert_array_equal(supervised, plain)


def test_the_washout_gets_the_same_seat_belt(robot, config):
    wild = WashoutParams(k_f_xy=1.0, k_f_z=1.0, k_omega=1.0, f_limit_m_s2=10.0, omega_limit_rad_s=1.0, hp_f_omega_xy_rad_s=0.3,
                         hp_f_break_rad_s=0.0, tilt_max_rad=1.2, tilt_rate_max_rad_s=0.5, hp_omega_rad_s=0.05)
    mca = WashoutMCA(wild, robot, config)
    refs = np.tile([4.0, 6.0, 9.81, 0.4, 0.3, 0.6], (int(10 / config.dt_s), 1))
    assert drive_with(mca, None, refs=refs)[1].min() < 0.0  # this washout alone leaves the envelope
    mca.supervisor = Supervisor(robot, config)
    q, margins, acted = drive_with(mca, None, refs=refs)
    assert margins.min() > 0.0 and acted.any()
    assert limit_violations(robot, config.dt_s, q) == 0
