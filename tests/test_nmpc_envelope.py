"""The envelope NMPC: on a circle that the unconstrained NMPC leaves the cockpit envelope on, it stays inside
at every step within the joint limits; its real-time iteration stays close to IPOPT with the constraints
active; from a start outside the envelope the slacks carry it back without a failed solve and then vanish;
``preview="hold"`` never reads a future sample."""

import numpy as np
import pytest
from safety import limit_violations

from jaxmca import envelope, kinematics, metrics, platform
from jaxmca.baselines.nmpc import NMPCMCA, NMPCConfig
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.deploy import run_loop
from jaxmca.platform import PlatformConfig
from jaxmca.robot import kr500

ROBOT, CONFIG = kr500(), PlatformConfig()
ENVELOPE = NMPCConfig(horizon_stages=25, envelope=True, preview="hold")  # 1.2 s, as the other NMPC tests


def circle(seconds=12.0, dt=CONFIG.dt_s):
    """A steady left turn, reached in 1.5 s: f_y 4 m/s^2 and a yaw rate of 0.35 rad/s, held."""
    t = np.arange(0.0, seconds, dt)
    ramp = np.clip((t - 0.5) / 1.5, 0.0, 1.0)
    smooth = 0.5 - 0.5 * np.cos(np.pi * ramp)
    f, omega = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    f[:, 2], f[:, 1], omega[:, 2] = GRAVITY_M_S2, 4.0 * smooth, 0.35 * smooth
    return f, omega


POS0, ROT0 = kinematics.head_pose(ROBOT, ROBOT.q_neutral_rad)


def margins_of(report):
    """The relative envelope margin after every step of a run (``envelope.margin``: < 0 outside)."""
    pos, rot = kinematics.head_pose(ROBOT, report.q_rad)
    return envelope.margin(envelope.CockpitEnvelope(), POS0, ROT0, pos, rot, report.felt[:, :3])


def run(config, f, omega):
    mca = NMPCMCA(ROBOT, CONFIG, config)
    mca.preview(f, omega)
    return mca, run_loop(mca, f, omega)


def test_on_a_circle_the_envelope_nmpc_stays_inside_where_the_free_one_leaves():
    f, omega = circle()
    _, free = run(NMPCConfig(horizon_stages=25), f, omega)
    assert (margins_of(free) < 0.0).sum() > 100  # the unconstrained NMPC swings the cockpit round the base
    for preview in ("hold", "full"):
        mca, report = run(ENVELOPE.replace(preview=preview), f, omega)
        assert margins_of(report).min() >= 0.0, preview
        assert limit_violations(ROBOT, CONFIG.dt_s, np.concatenate([ROBOT.q_neutral_rad[None], report.q_rad])) == 0
        assert mca.solves.summary()["failed"] == 0
        ref = np.concatenate([f, omega], axis=1)
        assert metrics.perceived_error(ref, report.felt) < 0.8  # it still renders the turn (tilt, then washout)


def test_rti_stays_close_to_ipopt_with_the_envelope_active():
    f, omega = circle(seconds=4.0)
    rti, rti_report = run(ENVELOPE, f, omega)
    ipopt = NMPCMCA(ROBOT, CONFIG, ENVELOPE, solver="ipopt")
    ipopt_report = run_loop(ipopt, f, omega)
    assert ipopt.solves.summary()["failed"] == 0, ipopt.solves.summary()
    assert margins_of(rti_report).min() < 0.2 and margins_of(ipopt_report).min() >= 0.0  # the bounds are reached: active
    # the tolerances of the unconstrained RTI test (joints 0.03 rad, f 0.4 m/s^2, omega 0.04 rad/s)
    assert np.abs(rti_report.q_rad - ipopt_report.q_rad).max() < 0.03
    assert np.abs(rti_report.felt[:, :3] - ipopt_report.felt[:, :3]).max() < 0.4
    assert np.abs(rti_report.felt[:, 3:] - ipopt_report.felt[:, 3:]).max() < 0.04


def test_a_start_outside_the_envelope_recovers_on_the_slacks():
    f, omega = np.tile([0.0, 0.0, GRAVITY_M_S2], (400, 1)), np.zeros((400, 3))  # holding still for 4.8 s
    mca = NMPCMCA(ROBOT, CONFIG, ENVELOPE)
    q = ROBOT.q_neutral_rad.copy()
    q[5] += 0.7  # the flange rolled: the cockpit at 40 deg of roll, outside its 30 deg
    mca.state = platform.initial_state(ROBOT, CONFIG, q)
    steps = [mca.step(fi, wi) for fi, wi in zip(f, omega)]
    summary = mca.solves.summary()
    assert summary["failed"] == 0 and summary["fallback_brake"] == 0
    slack = np.asarray(mca.solves.slack_max)
    assert slack[0] > 0.1 and np.all(slack[-20:] < 1e-6)  # carried by the slacks, then none
    q_run = np.stack([s.q_rad for s in steps])
    assert limit_violations(ROBOT, CONFIG.dt_s, np.concatenate([q[None], q_run])) == 0
    final = envelope.margin(envelope.CockpitEnvelope(), POS0, ROT0, steps[-1].head_pos_m, steps[-1].head_rot, steps[-1].specific_force_m_s2)
    assert final > 0.0


@pytest.mark.parametrize("preview", ["hold", "full"])
def test_hold_never_reads_the_future(preview):
    f, omega = circle(seconds=3.0)
    changed = f.copy()
    changed[120:, 0] -= 5.0  # a braking from 1.44 s on, known in advance only to a previewing NMPC
    commands = []
    for future in (f, changed):
        mca = NMPCMCA(ROBOT, CONFIG, ENVELOPE.replace(preview=preview))
        mca.preview(future, omega)
        commands.append(np.stack([mca.step(fi, wi).q_rad for fi, wi in zip(future[:100], omega[:100])]))
    same = np.array_equal(commands[0], commands[1])
    assert same if preview == "hold" else not same


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="'preview'"):
        NMPCConfig(preview="oracle")
    with pytest.raises(ValueError, match="envelope_margin"):
        NMPCConfig(envelope_margin=1.5)
    with pytest.raises(ValueError, match="'envelope': expected a bool"):
        NMPCConfig.from_dict({"envelope": 1})
