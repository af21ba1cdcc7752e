"""The MCA server: one ``NumpyMCA`` step per reference packet, a watchdog for silence, closed loop on
the robot's joints, and counters for everything it drops. NumPy and the standard library only.

``MCAServer.handle`` (one datagram) and ``MCAServer.tick`` (the watchdog's clock) are the whole logic;
``serve`` runs them on a UDP socket until stopped. Tests call ``handle`` and ``tick`` directly with
their own clock.
"""

from __future__ import annotations

import collections
import dataclasses
import gc
import logging
import math
import os
import select
import time

import numpy as np

from jaxmca.constants import DT_S
from jaxmca.serve import protocol

log = logging.getLogger("jaxmca.serve")
REALTIME_PRIORITY = 50
"""The ``SCHED_FIFO`` priority ``--realtime`` asks for (1-99; above the kernel's default threads' 0,
below the 99 of its watchdogs)."""


@dataclasses.dataclass(frozen=True)
class ServerConfig:
    """Timing and access rules of the server."""

    watchdog_s: float = 0.1
    """Silence (no valid reference) after which the MCA washes out to neutral, one step per ``dt_s``."""
    dt_s: float = DT_S
    """The step period: the watchdog's tick, and the deadline a step's compute time is held to."""
    allowed_peers: tuple = ()
    """(host, port or None) pairs that may send; empty: anyone (the vehicle side locks on to the first
    sender until a watchdog timeout, so a second source is dropped as 'peer')."""
    robot: tuple | None = None
    """(host, port) of the robot controller: it gets every command, and only it may send joints."""
    stats_interval_s: float = 10.0

    def __post_init__(self):
        for name in ("watchdog_s", "dt_s", "stats_interval_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"server config {name!r}: must be a finite number > 0, got {value!r}")


DROP_REASONS = ("size", "magic", "version", "type", "nonfinite", "stale", "peer")
"""Why a datagram is dropped: wrong size, magic, version or packet type; NaN or inf values (treated
as missing); a sequence number not above the last one (duplicate or out of order); a sender that may
not send this packet."""


@dataclasses.dataclass
class Stats:
    """What the server did since it started."""

    received: int = 0
    references: int = 0
    """Valid references, each answered by one command."""
    joints: int = 0
    watchdog_steps: int = 0
    held_steps: int = 0
    """Ticks that stepped on the last reference because the next one was late (robot configured)."""
    deadline_misses: int = 0
    """Steps whose compute time exceeded ``dt_s``."""
    drops: dict = dataclasses.field(default_factory=lambda: {reason: 0 for reason in DROP_REASONS})
    compute_us: collections.deque = dataclasses.field(default_factory=lambda: collections.deque(maxlen=1_000_000))

    def summary(self) -> dict:
        """Totals since the start: counts, drops by reason, compute time percentiles (us) and deadline misses."""
        times = np.asarray(self.compute_us, dtype=float)
        percentile = lambda p: round(float(np.percentile(times, p)), 1) if times.size else None  # noqa: E731
        return {
            "received": self.received, "references": self.references, "joints": self.joints,
            "watchdog_steps": self.watchdog_steps, "held_steps": self.held_steps, "dropped": sum(self.drops.values()), "drops": dict(self.drops),
            "compute_us_p50": percentile(50), "compute_us_p99": percentile(99),
            "compute_us_max": round(float(times.max()), 1) if times.size else None, "deadline_misses": self.deadline_misses,
        }


class MCAServer:
    """The protocol around one MCA (``shaped_mca.load_mca``'s: a ``NumpyMCA`` or a ``ShapedWashoutMCA``; with or without its supervisor)."""

    def __init__(self, mca, config: ServerConfig = ServerConfig()):
        self.mca, self.config = mca, config
        self.stats = Stats()
        self.vehicle = None  # (host, port) of the reference source
        self.last_seq = None
        self.last_reference_at = None  # server clock, s
        self.next_tick_at = math.inf  # server time of the next clock step when no reference comes
        self.last_timestamp_s = 0.0
        self.measured_q = None
        self.last_reference = None  # (f_ref, omega_ref) pre-processed

    def _silent(self, now: float) -> bool:
        """No valid reference for longer than the watchdog time (or none yet)."""
        return self.last_reference_at is None or now - self.last_reference_at > self.config.watchdog_s

    def _allowed(self, addr) -> bool:
        peers = self.config.allowed_peers
        return not peers or any(addr[0] == host and (port is None or addr[1] == port) for host, port in peers)

    def handle(self, data: bytes, addr, now: float) -> list:
        """One datagram from ``addr`` at server time ``now`` (s): the (bytes, address) replies to send."""
        self.stats.received += 1
        try:
            packet = protocol.decode(data)
        except protocol.PacketError as e:
            return self._drop(e.reason)
        if not self._allowed(addr):
            return self._drop("peer")
        if packet.kind == protocol.JOINTS:
            if self.config.robot is not None and tuple(addr) != tuple(self.config.robot):
                return self._drop("peer")
            self.stats.joints += 1
            self.measured_q = packet.values
            return []
        if not self._silent(now):
            if tuple(addr) != self.vehicle:
                return self._drop("peer")
            if packet.seq <= self.last_seq:
                return self._drop("stale")
        # After a silence a new stream (another sender, or a restarted one counting from 0) is accepted.
        self.vehicle, self.last_seq, self.last_reference_at = tuple(addr), packet.seq, now
        self.last_timestamp_s = packet.timestamp_s
        self.stats.references += 1
        self.last_reference = self.mca.preprocessing.apply_cues(packet.values[:3], packet.values[3:])
        measured = self._take_measured()
        start = time.perf_counter()
        command = self.mca.step(*self.last_reference, measured)
        flags = protocol.FLAG_CLOSED_LOOP if measured is not None else 0
        replies = self._reply(command, packet.seq, packet.timestamp_s, flags, start)
        self.next_tick_at = now + 1.5 * self.config.dt_s  # a reference half a step late: the clock steps
        return replies

    def tick(self, now: float) -> list:
        """The server's own clock, for the robot: when a reference is late by half a step, one step on
        the last reference per ``dt_s`` (``FLAG_HELD``; only with a robot configured, whose command
        stream must not stall); after ``watchdog_s`` of silence, one washout step towards neutral per
        ``dt_s`` (``FLAG_WATCHDOG``, to the robot if one is configured; without one the model still
        washes out, so the stream resumes from neutral)."""
        if self.last_reference_at is None or now < self.next_tick_at:
            return []
        watchdog = self._silent(now)
        if not watchdog and self.config.robot is None:
            return []
        start = time.perf_counter()
        if watchdog:
            self.stats.watchdog_steps += 1
            self.measured_q = None  # the washout runs on the model; the robot's joints rejoin with the references
            command, flag = self.mca.step_to_neutral(), protocol.FLAG_WATCHDOG
        else:
            self.stats.held_steps += 1
            measured = self._take_measured()
            command = self.mca.step(*self.last_reference, measured)
            flag = protocol.FLAG_HELD | (protocol.FLAG_CLOSED_LOOP if measured is not None else 0)
        replies = self._reply(command, self.last_seq, self.last_timestamp_s, flag, start, to_vehicle=False)
        self.next_tick_at += self.config.dt_s
        return replies

    def _take_measured(self):
        """The joints the robot last reported, once; None if none came or the MCA runs open loop (``closed_loop``)."""
        measured, self.measured_q = self.measured_q, None
        return measured if self.mca.closed_loop else None

    def _reply(self, command, seq, timestamp_s, flags, start, to_vehicle=True) -> list:
        compute_us = (time.perf_counter() - start) * 1e6
        self.stats.compute_us.append(compute_us)
        if compute_us > self.config.dt_s * 1e6:
            self.stats.deadline_misses += 1
        flags |= (protocol.FLAG_SUPERVISED if command.supervised else 0) | (protocol.FLAG_INPUT_REJECTED if command.input_rejected else 0)
        flags |= protocol.FLAG_COMMAND_LIMITED if command.command_limited else 0
        data = protocol.encode_command(seq, timestamp_s, command.q_rad, flags, round(compute_us))
        targets = ([self.vehicle] if to_vehicle else []) + ([tuple(self.config.robot)] if self.config.robot is not None else [])
        return [(data, target) for target in dict.fromkeys(targets)]

    def _drop(self, reason: str) -> list:
        self.stats.drops[reason] += 1
        return []


def prepare_process(realtime: bool = False, cpu: int | None = None) -> list[str]:
    """Make this process fit to keep a 12 ms clock, before serving: pin it to ``cpu`` (one of the CPUs it
    may run on; ``ValueError`` naming ``--cpu`` otherwise), ask for ``SCHED_FIFO`` with ``realtime``
    (without the privilege it stays on the default scheduler and says so: never an error), then collect
    and freeze every object made so far (``gc.freeze``), so the collector's passes in the loop only walk
    what the loop itself allocates. Returns what it did, one line each, for the log."""
    notes = []
    if cpu is not None:
        allowed = sorted(os.sched_getaffinity(0))
        if cpu not in allowed:
            raise ValueError(f"--cpu {cpu}: this process may run on CPUs {', '.join(map(str, allowed))}")
        os.sched_setaffinity(0, {cpu})
        notes.append(f"pinned to CPU {cpu}")
    if realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
            notes.append(f"SCHED_FIFO priority {REALTIME_PRIORITY}")
        except (PermissionError, OSError, AttributeError) as e:  # AttributeError: no such call on this OS
            notes.append(f"realtime scheduling not granted ({type(e).__name__}: {e}); running on the default scheduler")
    gc.collect()
    gc.freeze()
    notes.append(f"garbage collector: {gc.get_freeze_count()} start-up objects frozen")
    return notes


def serve(server: MCAServer, sock, should_stop, clock=time.monotonic, spin: bool = False) -> None:
    """Run ``server`` on a bound UDP socket until ``should_stop()``: every datagram through
    ``handle``, the watchdog every ``dt_s``, statistics logged every ``stats_interval_s``. ``spin``: poll
    the socket instead of sleeping in ``select`` (for a CPU of its own: a packet is taken up without the
    scheduler's wake-up latency, and the step runs with warm caches)."""
    sock.setblocking(False)
    next_stats = clock() + server.config.stats_interval_s
    wait_s = 0.0 if spin else server.config.dt_s / 4
    while not should_stop():
        ready, _, _ = select.select([sock], [], [], wait_s)
        if ready:
            while True:  # drain a burst
                try:
                    data, addr = sock.recvfrom(2048)
                except (BlockingIOError, InterruptedError):
                    break
                except ConnectionResetError:  # an ICMP port-unreachable from a peer that went away (Windows)
                    continue
                _send(sock, server.handle(data, addr, clock()))
        _send(sock, server.tick(clock()))
        if clock() >= next_stats:
            log.info("stats %s", server.stats.summary())
            next_stats = clock() + server.config.stats_interval_s


def _send(sock, replies) -> None:
    for data, addr in replies:
        try:
            sock.sendto(data, addr)
        except OSError as e:  # a peer that cannot be reached must not stop the server
            log.warning("send to %s failed: %s", addr, e)
