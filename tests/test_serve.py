"""The UDP MCA server: loopback replay equals offline NumpyMCA, malformed traffic is counted and
dropped, the watchdog washes out to neutral inside the limits, and references resume without a jump."""

import os
import socket
import struct
import threading

import numpy as np
import pytest
from safety import limit_violations

from jaxmca.deploy import NumpyMCA
from jaxmca.platform import PlatformConfig
from jaxmca.policies import SHIPPED_POLICY as SHIPPED
from jaxmca.policies import SHIPPED_SHAPED_POLICY as SHIPPED_SHAPED
from jaxmca.reference.cuelog import read_csv, resample
from jaxmca.reference.datasets import REAL_DRIVE
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.robot import kr500
from jaxmca.serve import protocol, replay
from jaxmca.serve.__main__ import main as serve_main
from jaxmca.serve.server import DROP_REASONS, MCAServer, ServerConfig, serve
from jaxmca.shaped_mca import load_mca
from jaxmca.validation import validate

VEHICLE, ROBOT, STRANGER = ("127.0.0.1", 6001), ("127.0.0.1", 6002), ("10.0.0.9", 6001)
DT = 0.012


@pytest.fixture
def mca():
    return NumpyMCA.load(SHIPPED)


def real_drive(mca, steps=None):
    log = resample(read_csv(REAL_DRIVE), mca.config.dt_s)
    return log.cues if steps is None else log.cues[:steps]


def offline_q(mca, cues):
    mca.reset()
    f, w = mca.preprocessing.apply_cues(cues[:, :3], cues[:, 3:])
    return np.array([mca.step(f[k], w[k]).q_rad for k in range(len(cues))])


def test_packets_round_trip_and_have_the_documented_sizes():
    assert (protocol.REFERENCE_PACKET.size, protocol.JOINTS_PACKET.size, protocol.COMMAND_PACKET.size) == (68, 68, 76)
    packet = protocol.decode(protocol.encode_reference(7, 1.5, [1.0, 2.0, 9.81], [0.1, 0.2, 0.3]))
    assert (packet.kind, packet.seq, packet.timestamp_s) == (protocol.REFERENCE, 7, 1.5)
    np.testing.assert_array_equal(packet.values, [1.0, 2.0, 9.81, 0.1, 0.2, 0.3])
    seq, stamp, q, flags, compute_us = protocol.decode_command(protocol.encode_command(3, 2.0, np.arange(6.0), 5, 123))
    assert (seq, stamp, flags, compute_us) == (3, 2.0, 5, 123) and np.array_equal(q, np.arange(6.0))
    assert protocol.REFERENCE_PACKET.pack(protocol.MAGIC, 1, 1, 1, 0.0, *([0.0] * 6))[:4] == b"JMCA"


def test_a_drive_replayed_over_loopback_gives_the_offline_joint_trajectory_and_validate_scores_it(mca, tmp_path):
    cues = real_drive(mca)
    expected = offline_q(NumpyMCA.load(SHIPPED), cues)
    server = MCAServer(mca)
    stop = threading.Event()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        thread = threading.Thread(target=serve, args=(server, sock, stop.is_set), daemon=True)
        thread.start()
        try:
            rows = replay.replay(cues, sock.getsockname(), fast=True, timeout_s=1.0)
        finally:
            stop.set()
            thread.join(5.0)
    assert not thread.is_alive()
    assert not np.isnan(rows[:, 2:8]).any(), "every reference is answered"
    assert np.abs(rows[:, 2:8] - expected).max() <= 1e-9
    assert server.stats.references == len(cues) and sum(server.stats.drops.values()) == 0

    # validate scores what came back as the offline policy: the replies played through the platform model
    path = tmp_path / "replies.csv"
    replay.write_replies(path, rows)
    drl = NumpyMCA.load(SHIPPED)
    logs = validate.load_drives([REAL_DRIVE], drl.preprocessing)
    report = validate.validate({"drl": drl, "replies": validate.replies_mcas([str(path)], logs, drl.robot, drl.config)}, logs, progress=False)
    scores = report["rows"][0]["mca"]
    assert abs(scores["replies"]["J"] - scores["drl"]["J"]) <= 1e-6 and scores["replies"]["lost_replies"] == 0
    assert report["timing_ms"]["replies"]["steps"] == len(cues), "timed by the server's compute times"


def test_polling_server_and_client_give_the_same_commands(mca):
    """``--spin`` (both poll their sockets instead of sleeping) changes when packets are taken up, not what is sent."""
    cues = real_drive(mca, 300)
    expected = offline_q(NumpyMCA.load(SHIPPED), cues)
    stop = threading.Event()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        thread = threading.Thread(target=serve, args=(MCAServer(mca), sock, stop.is_set), kwargs={"spin": True}, daemon=True)
        thread.start()
        try:
            rows = replay.replay(cues, sock.getsockname(), fast=True, timeout_s=1.0, spin=True)
        finally:
            stop.set()
            thread.join(5.0)
    assert not thread.is_alive() and not np.isnan(rows[:, 2:8]).any()
    assert np.abs(rows[:, 2:8] - expected).max() <= 1e-9


def test_bad_replies_files_are_named(tmp_path):
    good = np.column_stack([np.arange(1, 4), np.zeros((3, 10))])
    cases = {"header": "seq,time_s\n1,0\n", "width": ",".join(replay.COLUMNS) + "\n1,0,0\n",
             "number": ",".join(replay.COLUMNS) + "\n1" + ",x" * 10 + "\n"}
    for name, text in cases.items():
        (tmp_path / f"{name}.csv").write_text(text)
    replay.write_replies(tmp_path / "gap.csv", good[[0, 2]])
    for name, line in (("header", 1), ("width", 2), ("number", 2), ("gap", 3)):
        with pytest.raises(replay.RepliesError, match=f"{name}.csv:{line}:"):
            replay.read_replies(tmp_path / f"{name}.csv")
    replay.write_replies(tmp_path / "short.csv", good)
    with pytest.raises(ValueError, match="short.csv: 3 replies for the 5000 steps"):
        validate.replies_mcas([str(tmp_path / "short.csv")], validate.load_drives([REAL_DRIVE], ReferencePreprocessing()), kr500(), PlatformConfig())


def malformed(rng, kind, seq):
    good = protocol.encode_reference(seq, seq * DT, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
    if kind == "size":
        choice = rng.integers(3)  # random bytes shorter than a header, a truncated packet, one too long
        return [rng.bytes(int(rng.integers(0, 20))), good[: int(rng.integers(0, len(good)))], good + rng.bytes(int(rng.integers(1, 100)))][choice]
    if kind == "magic":
        return (b"XMCA" + good[4:]) if rng.random() < 0.5 else rng.bytes(int(rng.integers(20, 200))).replace(b"JMCA", b"XXXX")
    if kind == "version":
        return good[:4] + struct.pack("<H", 2) + good[6:]
    if kind == "type":
        return good[:6] + struct.pack("<H", 9) + good[8:]
    if kind == "nonfinite":
        return protocol.encode_reference(seq + 1, 0.0, [np.nan, 0.0, 9.81], [0.0, np.inf, 0.0])
    if kind == "stale":
        return protocol.encode_reference(max(seq - int(rng.integers(0, 5)), 0), 0.0, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
    raise AssertionError(kind)


def test_ten_thousand_malformed_packets_are_counted_and_every_valid_one_is_answered(mca):
    rng = np.random.default_rng(0)
    server = MCAServer(mca, ServerConfig(robot=ROBOT))
    cues = real_drive(mca, 600)
    sent = {reason: 0 for reason in DROP_REASONS}
    answered, now, seq = 0, 0.0, 0
    for k in range(10_000):
        reason = DROP_REASONS[k % len(DROP_REASONS)]
        if reason == "peer":
            data, addr = protocol.encode_reference(seq + 1, 0.0, [0.0, 0.0, 9.81], [0.0] * 3), STRANGER
            if k % 2:
                data, addr = protocol.encode_joints(1, 0.0, mca.robot.q_neutral_rad), VEHICLE  # joints only from the robot
        else:
            data, addr = malformed(rng, reason, seq), VEHICLE
        assert server.handle(data, addr, now) == []
        sent[reason] += 1
        if k % 17 == 0:  # a valid reference every so often, then the robot's joints
            seq += 1
            replies = server.handle(protocol.encode_reference(seq, now, cues[seq % 600, :3], cues[seq % 600, 3:]), VEHICLE, now)
            assert sorted(addr for _, addr in replies) == sorted([VEHICLE, ROBOT])
            assert all(protocol.decode_command(data)[0] == seq for data, _ in replies)
            answered += 1
            assert server.handle(protocol.encode_joints(seq, now, protocol.decode_command(replies[0][0])[2]), ROBOT, now) == []
            now += DT
    assert server.stats.drops == sent
    assert server.stats.references == answered == seq
    assert server.stats.joints == answered
    assert server.stats.received == 10_000 + 2 * answered


@pytest.mark.parametrize("policy", [SHIPPED, SHIPPED_SHAPED], ids=["pure", "shaped"])
def test_the_watchdog_washes_out_to_neutral_inside_the_limits_and_resumes_without_a_jump(policy):
    """Harsh braking (-8 m/s^2 for 2 s after 1 s at rest), then 6 s of silence, then references again; for the
    shipped policy and the shipped shaped-washout one (open loop: the robot's joints never claim closed loop)."""
    mca = load_mca(policy, backend="numpy" if policy == SHIPPED_SHAPED else "compiled")
    server = MCAServer(mca, ServerConfig(robot=ROBOT))
    braking = np.array([[-8.0, 0.0, 9.81, 0.0, 0.0, 0.0] if 1.0 <= k * DT < 3.0 else [0.0, 0.0, 9.81, 0.0, 0.0, 0.0] for k in range(250)])
    q, flags, now = [mca.command_q_rad], [], 0.0
    for k, row in enumerate(braking):
        server.handle(protocol.encode_joints(k + 1, now, q[-1]), ROBOT, now)  # the robot reports the last command
        (data, _), *_ = server.handle(protocol.encode_reference(k + 1, now, row[:3], row[3:]), VEHICLE, now)
        q.append(protocol.decode_command(data)[2])
        assert bool(protocol.decode_command(data)[3] & protocol.FLAG_CLOSED_LOOP) == mca.closed_loop
        flags.append(0)
        now += DT
    moved_q = q[-1]
    assert np.abs(moved_q - mca.robot.q_neutral_rad).max() > 0.01, "the braking cue moved the platform"
    for _ in range(int(round(6.0 / DT))):  # silence; the server's clock ticks every 12 ms
        (data, addr), = server.tick(now + DT)  # one command per tick, to the robot only
        assert addr == ROBOT
        q.append(protocol.decode_command(data)[2])
        flags.append(protocol.decode_command(data)[3])
        now += DT
    watchdog = np.array([f & protocol.FLAG_WATCHDOG != 0 for f in flags])
    held = np.array([f & protocol.FLAG_HELD != 0 for f in flags])
    first = int(np.argmax(watchdog))
    silence_at_first_washout = (first - len(braking) + 2) * DT  # ticks come at 2, 3, ... steps after the last reference
    assert held[len(braking):first].all() and 0.1 < silence_at_first_washout <= 0.1 + DT, \
        "the last reference is held through the 100 ms of the watchdog time, then the washout starts"
    at_neutral = np.abs(np.array(q[1:]) - mca.robot.q_neutral_rad).max(axis=1) < 1e-4
    settle_s = (int(np.argmax(at_neutral[first:])) + 1) * DT
    assert at_neutral[first:].any() and settle_s < 3.0, f"back at neutral after {settle_s:.2f} s"
    assert np.abs(np.diff(q[-20:], axis=0)).max() < 1e-9, "and at rest there"
    for k in range(200):  # the vehicle comes back, counting from 1 again
        (data, _), *_ = server.handle(protocol.encode_reference(k + 1, now, [0.0, 0.0, 9.81], [0.0] * 3), VEHICLE, now)
        q.append(protocol.decode_command(data)[2])
        now += DT
    assert server.stats.references == len(braking) + 200
    assert limit_violations(mca.robot, DT, np.array(q)) == 0, "every command of the whole run inside q, qdot, qddot limits"


def test_the_cli_refuses_bad_arguments_by_name(tmp_path, capsys):
    assert serve_main(["--policy", SHIPPED, "--listen", "127.0.0.1"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err
    missing = tmp_path / "none.npz"
    assert serve_main(["--policy", str(missing), "--listen", "127.0.0.1:0"]) == 2
    assert "none.npz" in capsys.readouterr().err


def test_prepare_process_pins_freezes_and_asks_politely_for_realtime(monkeypatch):
    import gc

    from jaxmca.serve import server as server_module

    before = os.sched_getaffinity(0)
    cpu = min(before)
    calls = []

    def refused(pid, policy, param):
        calls.append((policy, param.sched_priority))
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(server_module.os, "sched_setscheduler", refused)
    try:
        notes = server_module.prepare_process(realtime=True, cpu=cpu)
        assert os.sched_getaffinity(0) == {cpu}
        assert gc.get_freeze_count() > 0
    finally:
        os.sched_setaffinity(0, before)
        gc.unfreeze()
    assert calls == [(os.SCHED_FIFO, server_module.REALTIME_PRIORITY)]
    assert any("realtime scheduling not granted" in n for n in notes) and any(f"pinned to CPU {cpu}" in n for n in notes)
    with pytest.raises(ValueError, match="--cpu 100000: this process may run on CPUs"):
        server_module.prepare_process(cpu=100_000)


def test_serve_refuses_a_cpu_it_cannot_run_on(capsys):
    assert serve_main(["--policy", SHIPPED, "--listen", "127.0.0.1:0", "--cpu", "100000"]) == 2
    assert "--cpu 100000" in capsys.readouterr().err
