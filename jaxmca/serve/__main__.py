"""Serve the NumPy MCA over UDP: one joint command per reference packet.

    python -m jaxmca.serve --policy policies/kr500.npz --listen 127.0.0.1:5005
    python -m jaxmca.serve --policy p.npz --listen 0.0.0.0:5005 --robot 192.168.1.20:49152 --allow 192.168.1.10
    python -m jaxmca.serve --policy p.npz --listen 127.0.0.1:5005 --realtime --cpu 1   # SCHED_FIFO on CPU 1

Packets: ``jaxmca.serve.protocol`` (docs/deployment.md). Silence for ``--watchdog-ms`` washes the
cockpit out to neutral; Ctrl-C or SIGTERM exits cleanly, with the statistics.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import socket
import sys

from jaxmca import tools
from jaxmca.deploy.mca import BACKENDS
from jaxmca.deploy.supervisor import Supervisor
from jaxmca.serve.server import MCAServer, ServerConfig, prepare_process, serve
from jaxmca.shaped_mca import load_mca


def host_port(text: str, need_port: bool = True):
    """'HOST:PORT' (or 'HOST' when the port is optional) -> (host, port or None); ``ValueError`` naming it."""
    host, sep, port = text.rpartition(":")
    if not sep:
        if need_port:
            raise ValueError(f"{text!r}: expected HOST:PORT")
        return text, None
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"{text!r}: the port {port!r} is not a number") from None
    if not 0 <= number <= 65535 or not host:
        raise ValueError(f"{text!r}: expected HOST:PORT with a port in 0..65535")
    return socket.gethostbyname(host), number


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.serve", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.serve"))
    parser.add_argument("--policy", required=True, help="policy file (.npz) from python -m jaxmca.export")
    parser.add_argument("--listen", required=True, help="HOST:PORT to receive references and joints on")
    parser.add_argument("--robot", default=None, help="HOST:PORT of the robot controller: gets every command; only it may send joints")
    parser.add_argument("--allow", action="append", default=[], help="HOST or HOST:PORT that may send (repeatable; default: anyone)")
    parser.add_argument("--watchdog-ms", type=float, default=100.0, help="silence before the washout to neutral, ms (default 100)")
    parser.add_argument("--stats-s", type=float, default=10.0, help="seconds between statistics lines (default 10)")
    parser.add_argument("--no-supervisor", action="store_true", help="run the policy without the envelope supervisor")
    parser.add_argument("--realtime", action="store_true", help="ask for SCHED_FIFO (needs CAP_SYS_NICE or root; without it the server says so and runs on)")
    parser.add_argument("--cpu", type=int, default=None, help="pin the server to this CPU (e.g. one isolated from the vehicle model)")
    parser.add_argument("--spin", action="store_true", help="poll the socket instead of sleeping (with --cpu, a CPU of its own: no wake-up latency)")
    parser.add_argument("--backend", choices=BACKENDS, default="compiled",
                        help="the MCA step: the policy file's compiled C (default; NumPy with a warning where it cannot load) or NumPy")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        listen = host_port(args.listen)
        robot = host_port(args.robot) if args.robot else None
        allowed = tuple(host_port(peer, need_port=False) for peer in args.allow)
        config = ServerConfig(watchdog_s=args.watchdog_ms / 1000.0, allowed_peers=allowed, robot=robot, stats_interval_s=args.stats_s)
        mca = load_mca(args.policy, backend=args.backend)
    except (ValueError, OSError) as e:  # PolicyFileError is a ValueError
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.no_supervisor:
        mca.supervisor = Supervisor(mca.robot, mca.config)
    server = MCAServer(mca, config)
    try:
        for note in prepare_process(args.realtime, args.cpu):
            logging.getLogger("jaxmca.serve").info(note)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stop = {"now": False}

    def request_stop(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(listen)
        except OSError as e:
            print(f"error: cannot listen on {args.listen}: {e}", file=sys.stderr)
            return 2
        logging.getLogger("jaxmca.serve").info("listening on %s:%d, policy %s, %s step", *sock.getsockname(), args.policy, mca.backend)
        serve(server, sock, lambda: stop["now"], spin=args.spin)
    print(json.dumps(server.stats.summary()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
