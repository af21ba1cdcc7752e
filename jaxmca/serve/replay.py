"""Play a cue log to an MCA server and record its replies.

    python -m jaxmca.serve.replay drive.csv --to 127.0.0.1:5005 --out replies.csv          # 83.3 Hz, real time
    python -m jaxmca.serve.replay drive.csv --to 127.0.0.1:5005 --out replies.csv --fast   # as fast as it answers

The log is resampled to the 12 ms grid (as ``python -m jaxmca.deploy`` does). ``replies.csv`` has one row
per reference sent: seq, time_s, q1..q6 (rad, exact: 17 significant digits), flags, compute_us (the
server's), round_trip_us; NaN where no reply came within ``--timeout-ms``.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import socket
import sys
import time

import numpy as np

from jaxmca import tools
from jaxmca.constants import DT_S
from jaxmca.files import atomic_path
from jaxmca.serve import protocol

COLUMNS = ("seq", "time_s", "q1", "q2", "q3", "q4", "q5", "q6", "flags", "compute_us", "round_trip_us")


def replay(cues: np.ndarray, to, fast: bool = False, timeout_s: float = 0.05, period_s: float = DT_S, sock=None,
           spin: bool = False) -> np.ndarray:
    """Send each row of ``cues`` (T, 6: f_ref, omega_ref) as a reference (seq 1..T), every ``period_s``
    in real time or, with ``fast``, as soon as the last one was answered; returns the table (T, 11) of
    ``COLUMNS`` (NaN for a reference without a reply). ``spin``: poll the socket instead of sleeping in
    ``select`` (a core of its own: the round trip without this process's wake-up latency)."""
    own = sock is None
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if own else sock
    rows = np.full((len(cues), len(COLUMNS)), np.nan)
    rows[:, 0] = np.arange(1, len(cues) + 1)
    rows[:, 1] = np.arange(len(cues)) * period_s
    sent_at = np.full(len(cues), np.nan)

    def receive(until: float) -> None:
        while True:
            wait = until - time.perf_counter()
            ready, _, _ = select.select([sock], [], [], 0.0 if spin else max(wait, 0.0))
            if not ready:
                if spin and wait > 0.0:
                    continue
                return
            data, _ = sock.recvfrom(2048)
            arrived = time.perf_counter()
            try:
                seq, _, q, flags, compute_us = protocol.decode_command(data)
            except protocol.PacketError:
                continue
            index = seq - 1
            if 0 <= index < len(cues) and np.isnan(rows[index, 2]) and not flags & protocol.FLAG_WATCHDOG:
                rows[index, 2:8], rows[index, 8], rows[index, 9] = q, flags, compute_us
                rows[index, 10] = (arrived - sent_at[index]) * 1e6
                if fast and index == current[0]:
                    return

    try:
        start = time.perf_counter()
        current = [0]
        for k, row in enumerate(cues):
            current[0] = k
            if not fast:
                receive(start + k * period_s)  # collect replies while waiting for the send time
            sent_at[k] = time.perf_counter()
            sock.sendto(protocol.encode_reference(k + 1, rows[k, 1], row[:3], row[3:]), to)
            if fast:
                receive(sent_at[k] + timeout_s)
        receive(time.perf_counter() + timeout_s)
    finally:
        if own:
            sock.close()
    return rows


def write_replies(path, rows: np.ndarray) -> None:
    """The replies table as CSV, atomically."""
    with atomic_path(path, ".csv") as tmp, open(tmp, "w", newline="") as f:
        f.write(",".join(COLUMNS) + "\n")
        np.savetxt(f, rows, fmt="%.17g", delimiter=",")


class RepliesError(ValueError):
    """A replies file that cannot be used; the message names the file, the line and the problem."""


def read_replies(path) -> np.ndarray:
    """The table (T, 11) of a replies CSV written by ``write_replies``; ``RepliesError`` naming the file
    and line if the header, a row's width or number, or the sequence (1, 2, ...) is wrong."""
    path = os.fspath(path)
    try:
        with open(path, newline="") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise RepliesError(f"{path}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise RepliesError(f"{path}: not a text file") from None
    if not lines or tuple(c.strip() for c in lines[0].split(",")) != COLUMNS:
        raise RepliesError(f"{path}:1: expected the header {','.join(COLUMNS)}")
    rows = np.empty((len(lines) - 1, len(COLUMNS)))
    for i, line in enumerate(lines[1:]):
        cells = line.split(",")
        if len(cells) != len(COLUMNS):
            raise RepliesError(f"{path}:{i + 2}: expected {len(COLUMNS)} values, got {len(cells)}")
        try:
            rows[i] = [float(c) for c in cells]
        except ValueError:
            raise RepliesError(f"{path}:{i + 2}: not a number in {line!r}") from None
        if rows[i, 0] != i + 1:
            raise RepliesError(f"{path}:{i + 2}: seq {cells[0]}, expected {i + 1}")
    if not len(rows):
        raise RepliesError(f"{path}: no replies")
    return rows


def main(argv=None) -> int:
    from jaxmca.reference.cuelog import read_csv, resample
    from jaxmca.serve.__main__ import host_port

    parser = argparse.ArgumentParser(prog="python -m jaxmca.serve.replay", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.serve.replay"))
    parser.add_argument("drive", help="cue log CSV (the documented format)")
    parser.add_argument("--to", required=True, help="HOST:PORT of the MCA server")
    parser.add_argument("--out", required=True, help="CSV of the replies")
    parser.add_argument("--fast", action="store_true", help="send the next reference as soon as the last is answered")
    parser.add_argument("--timeout-ms", type=float, default=50.0, help="wait for a reply at most this long, ms (default 50)")
    parser.add_argument("--spin", action="store_true", help="poll for replies instead of sleeping (measures the server, not this process's wake-ups)")
    args = parser.parse_args(argv)
    try:
        to = host_port(args.to)
        log = resample(read_csv(args.drive), DT_S)
    except (ValueError, OSError) as e:  # LogError is a ValueError
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = replay(log.cues, to, args.fast, args.timeout_ms / 1000.0, spin=args.spin)
    write_replies(args.out, rows)
    answered = ~np.isnan(rows[:, 2])
    rtt = rows[answered, 10]
    summary = {"sent": len(rows), "answered": int(answered.sum())}
    if rtt.size:
        summary |= {"round_trip_us_p50": round(float(np.percentile(rtt, 50)), 1), "round_trip_us_p99": round(float(np.percentile(rtt, 99)), 1)}
    print(json.dumps(summary))
    return 0 if answered.all() else 1


if __name__ == "__main__":
    sys.exit(main())
