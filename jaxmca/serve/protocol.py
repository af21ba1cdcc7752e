"""The wire protocol between a vehicle simulation, the MCA server and a robot controller (UDP, one
datagram per packet, little-endian, no padding; ``struct`` formats below).

Every packet starts with the same header: magic ``b"JMCA"``, version (uint16, ``VERSION``), type
(uint16), sequence number (uint32), timestamp (float64, s, the sender's clock; echoed in replies).

| type | direction | after the header |
|---|---|---|
| 1 ``REFERENCE`` | vehicle -> MCA | f_ref (3 x float64, m/s^2, head frame, gravity included: (0, 0, 9.81) at rest), omega_ref (3 x float64, rad/s) |
| 2 ``JOINTS`` | robot -> MCA | q (6 x float64, rad): the joints the robot reached (closed loop) |
| 3 ``COMMAND`` | MCA -> vehicle and robot | q (6 x float64, rad), flags (uint32, ``FLAG_*``), compute time (uint32, us) |
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np

MAGIC = b"JMCA"
VERSION = 1
REFERENCE, JOINTS, COMMAND = 1, 2, 3

HEADER = struct.Struct("<4sHHId")
"""magic, version, type, sequence number, timestamp (s): 20 bytes."""
REFERENCE_PACKET = struct.Struct("<4sHHId3d3d")
"""Header, f_ref (3), omega_ref (3): 68 bytes."""
JOINTS_PACKET = struct.Struct("<4sHHId6d")
"""Header, q (6): 68 bytes."""
COMMAND_PACKET = struct.Struct("<4sHHId6dII")
"""Header, q (6), flags, compute time (us): 76 bytes."""

FLAG_SUPERVISED = 1
"""The supervisor (or the watchdog's washout) took this step, not the policy."""
FLAG_INPUT_REJECTED = 2
"""The MCA rejected the step's input as not finite; the platform brakes."""
FLAG_WATCHDOG = 4
"""No valid reference for the watchdog time: the MCA washes out to neutral (the command's seq and
timestamp are the last reference's)."""
FLAG_COMMAND_LIMITED = 8
"""The command stream's limiter changed the command (after a measured jump)."""
FLAG_CLOSED_LOOP = 16
"""A robot joint packet arrived since the last step and was passed to the MCA as ``measured_q``."""
FLAG_HELD = 32
"""No reference came in time for this 12 ms tick (before the watchdog's washout): the MCA stepped on
the last reference, so the robot's command stream does not stall (sent to the robot only)."""


class PacketError(ValueError):
    """A datagram that is not a valid packet; ``reason`` is the drop counter it goes to."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class Packet:
    """A decoded packet: its type, sequence number, timestamp (s) and values (float64: f_ref and
    omega_ref concatenated (6,) for a reference, q (6,) for joints)."""

    kind: int
    seq: int
    timestamp_s: float
    values: np.ndarray


def encode_reference(seq: int, timestamp_s: float, f_ref, omega_ref) -> bytes:
    return REFERENCE_PACKET.pack(MAGIC, VERSION, REFERENCE, seq, timestamp_s, *np.asarray(f_ref, float), *np.asarray(omega_ref, float))


def encode_joints(seq: int, timestamp_s: float, q_rad) -> bytes:
    return JOINTS_PACKET.pack(MAGIC, VERSION, JOINTS, seq, timestamp_s, *np.asarray(q_rad, float))


def encode_command(seq: int, timestamp_s: float, q_rad, flags: int, compute_us: int) -> bytes:
    return COMMAND_PACKET.pack(MAGIC, VERSION, COMMAND, seq, timestamp_s, *np.asarray(q_rad, float), flags, min(max(int(compute_us), 0), 2**32 - 1))


def decode(data: bytes) -> Packet:
    """A reference or joint packet; ``PacketError`` with the reason (size, magic, version, type, nonfinite)."""
    if len(data) < HEADER.size:
        raise PacketError("size", f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, kind, seq, timestamp = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("magic", f"magic {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise PacketError("version", f"version {version}, expected {VERSION}")
    layout = {REFERENCE: REFERENCE_PACKET, JOINTS: JOINTS_PACKET}.get(kind)
    if layout is None:
        raise PacketError("type", f"type {kind}, expected {REFERENCE} (reference) or {JOINTS} (joints)")
    if len(data) != layout.size:
        raise PacketError("size", f"type {kind}: {len(data)} bytes, expected {layout.size}")
    values = np.array(layout.unpack(data)[5:], dtype=np.float64)
    if not (np.isfinite(timestamp) and np.all(np.isfinite(values))):
        raise PacketError("nonfinite", "NaN or inf in the timestamp or the values")
    return Packet(kind, seq, timestamp, values)


def decode_command(data: bytes):
    """A command packet (the replay client): (seq, timestamp_s, q (6,), flags, compute_us);
    ``PacketError`` if it is not one."""
    if len(data) != COMMAND_PACKET.size:
        raise PacketError("size", f"{len(data)} bytes, expected a {COMMAND_PACKET.size}-byte command")
    fields = COMMAND_PACKET.unpack(data)
    if fields[0] != MAGIC or fields[1] != VERSION or fields[2] != COMMAND:
        raise PacketError("magic", f"not a version-{VERSION} command packet")
    return fields[3], fields[4], np.array(fields[5:11]), fields[11], fields[12]
