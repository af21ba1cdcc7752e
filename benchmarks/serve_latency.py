"""Latency of the UDP MCA server on loopback with the shipped policy (its supervisor on, as the CLI runs).

    python benchmarks/serve_latency.py                 # 10 minutes of references at 83.3 Hz
    python benchmarks/serve_latency.py --seconds 60
    python benchmarks/serve_latency.py --server-cpu 1 --no-supervisor   # server pinned to core 1, policy alone

Starts ``python -m jaxmca.serve`` as its own process, plays the comma2k19 drive to it (looped to the
length asked) in real time with ``jaxmca.serve.replay``, stops it with SIGTERM and prints: the server's
compute time p50/p99/max and its deadline misses (compute over 12 ms), the round trip p50/p99 seen by
the client, replies later than 12 ms, and lost replies; and the machine's speed that day, as the median
time of the shipped policy's NumPy step (supervisor on) over 2,000 steps of the drive, measured first.
"""

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np

from jaxmca.constants import DT_S
from jaxmca.reference.cuelog import read_csv, resample
from jaxmca.reference.datasets import REAL_DRIVE
from jaxmca.serve import replay

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def numpy_step_ms(policy: str, cues) -> float:
    """The machine's speed: the median NumPy step (supervisor on) of ``policy`` over 2,000 steps of ``cues``."""
    from jaxmca.deploy import NumpyMCA, Supervisor

    mca = NumpyMCA.load(policy, backend="numpy")
    mca.supervisor = Supervisor(mca.robot, mca.config)
    times = []
    for f, w in zip(cues[:2000, :3], cues[:2000, 3:]):
        t0 = time.perf_counter()
        mca.step(f, w)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--policy", default=os.path.join(ROOT, "policies", "kr500.npz"))
    parser.add_argument("--no-supervisor", action="store_true", help="the server runs the policy without the supervisor")
    parser.add_argument("--server-cpu", type=int, default=None, help="pin the server process to this core (and the client to the others)")
    parser.add_argument("--backend", choices=("compiled", "numpy"), default="compiled", help="the server's MCA step")
    parser.add_argument("--spin", action="store_true", help="server and client poll their sockets instead of sleeping (each on its own core)")
    args = parser.parse_args()
    command = [sys.executable, "-m", "jaxmca.serve", "--policy", args.policy, "--stats-s", "60", "--backend", args.backend] + (["--spin"] if args.spin else []) + (["--no-supervisor"] if args.no_supervisor else [])
    drive = resample(read_csv(REAL_DRIVE), DT_S).cues
    speed_ms = numpy_step_ms(args.policy, drive)
    pin = None
    if args.server_cpu is not None:
        others = set(os.sched_getaffinity(0)) - {args.server_cpu}
        os.sched_setaffinity(0, others or {args.server_cpu})
        pin = lambda: os.sched_setaffinity(0, {args.server_cpu})  # noqa: E731 (runs in the child before exec)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = subprocess.Popen(command + ["--listen", f"127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, preexec_fn=pin)
    try:
        time.sleep(5.0)  # imports and the policy file
        cues = drive
        steps = int(round(args.seconds / DT_S))
        cues = np.concatenate([cues] * (steps // len(cues) + 1))[:steps]
        rows = replay.replay(cues, ("127.0.0.1", port), fast=False, timeout_s=0.05, spin=args.spin)
    finally:
        server.send_signal(signal.SIGTERM)
        out, _ = server.communicate(timeout=30)
    stats = json.loads(out.strip().splitlines()[-1])
    answered = ~np.isnan(rows[:, 2])
    rtt = rows[answered, 10]
    print(json.dumps({
        "seconds": args.seconds, "backend": args.backend, "spin": args.spin, "supervisor": not args.no_supervisor, "server_cpu": args.server_cpu, "references": len(rows), "lost": int((~answered).sum()),
        "compute_us_p50": stats["compute_us_p50"], "compute_us_p99": stats["compute_us_p99"], "compute_us_max": stats["compute_us_max"],
        "server_deadline_misses": stats["deadline_misses"],
        "round_trip_us_p50": round(float(np.percentile(rtt, 50)), 1), "round_trip_us_p99": round(float(np.percentile(rtt, 99)), 1),
        "replies_later_than_12_ms": int(np.sum(rtt > DT_S * 1e6)),
        "machine_numpy_step_ms_median": round(speed_ms, 4), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
