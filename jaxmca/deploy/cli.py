"""``python -m jaxmca.deploy``: the NumPy MCA in a real-time loop through a drive.

    python -m jaxmca.deploy policies/kr500.npz --realtime --lag-steps 2 --out runs/loop

runs the MCA in a real-time loop (one step per 12 ms tick) through a drive, closed loop with a
simulated platform that reaches each command ``--lag-steps`` ticks late (the MCA told so by
``--delay-steps``, default the same), and reports the step times, missed deadlines and the objective J
(``jaxmca.deploy.run_loop``). The supervisor (``jaxmca.deploy.supervisor``) runs unless
``--no-supervisor``; the steps it took are counted and written with the commands.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from jaxmca import metrics, tools
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.deploy.loop import run_loop
from jaxmca.deploy.policy_file import PolicyFileError
from jaxmca.deploy.supervisor import Supervisor
from jaxmca.files import atomic_path
from jaxmca.reference.cuelog import CueLog, LogError, read_csv, resample
from jaxmca.reference.datasets import REAL_DRIVE
from jaxmca.reference.plots import plot_cues
from jaxmca.shaped_mca import load_mca


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.deploy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.deploy"))
    parser.add_argument("policy", help="a policy file written by `python -m jaxmca.export`")
    parser.add_argument("--drive", default=REAL_DRIVE, help="cue log CSV (default: the real comma2k19 minute)")
    parser.add_argument("--lag-steps", type=int, default=None, help="close the loop with a platform this many ticks late (default: open loop)")
    parser.add_argument("--delay-steps", type=int, default=None, help="the MCA's measurement_delay_steps (default: --lag-steps)")
    parser.add_argument("--realtime", action="store_true", help="pace the steps on a 12 ms clock and count missed deadlines")
    parser.add_argument("--no-supervisor", action="store_true", help="run without the supervisor (default: with it, see jaxmca.deploy.supervisor)")
    parser.add_argument("--out", default=None, help="folder for commands.csv and cues.png")
    args = parser.parse_args(argv)
    for name in ("lag_steps", "delay_steps"):
        if getattr(args, name) is not None and getattr(args, name) < 0:
            parser.error(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 0")
    try:
        mca = load_mca(args.policy)
        log = mca.preprocessing.apply(resample(read_csv(args.drive), mca.config.dt_s))
    except (PolicyFileError, LogError) as e:
        parser.error(str(e))
    if not args.no_supervisor:
        mca.supervisor = Supervisor(mca.robot, mca.config)
    mca.measurement_delay_steps = args.delay_steps if args.delay_steps is not None else (args.lag_steps or 0)
    if args.realtime:
        print(f"running {len(log)} steps in real time ({len(log) * mca.config.dt_s:.0f} s), no progress bar: it costs deadlines")
    report = run_loop(mca, log.f_m_s2, log.omega_rad_s, args.lag_steps, args.realtime, progress=not args.realtime)
    loop = "open loop" if args.lag_steps is None else f"closed loop, platform {args.lag_steps} ticks late, MCA expects {mca.measurement_delay_steps}"
    t = report.step_ms
    print(f"{os.path.basename(args.drive)}: {len(t)} steps, {loop}{', real time' if args.realtime else ''}, {mca.policy.variant} policy")
    print(f"step time: median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms, max {t.max():.3f} ms (budget {mca.config.dt_s * 1e3:g} ms)")
    if args.realtime:
        print(f"missed deadlines: {report.missed_deadlines}")
    print(f"commands changed by the command-stream limiter: {int(report.command_limited.sum())}; inputs rejected: {int(report.input_rejected.sum())}; "
          f"steps taken by the supervisor: {'off' if args.no_supervisor else int(report.supervised.sum())}")
    ref = log.cues
    print(f"J {metrics.objective(ref, report.felt):.3f} (zero motion {metrics.objective(ref, zero_motion(ref)):.3f})")
    if args.out is not None:
        table = np.column_stack([log.time_s, report.q_rad, report.felt, report.step_ms, report.command_limited, report.input_rejected, report.supervised])
        header = "time_s," + ",".join(f"q{i}_rad" for i in range(1, 7)) + ",f_x,f_y,f_z,omega_x,omega_y,omega_z,step_ms,command_limited,input_rejected,supervised"
        with atomic_path(os.path.join(args.out, "commands.csv"), ".csv") as tmp:
            np.savetxt(tmp, table, fmt="%.9g", delimiter=",", header=header, comments="")
        plot_cues(CueLog(log.time_s, report.felt[:, :3], report.felt[:, 3:], name="MCA"), os.path.join(args.out, "cues.png"), reference=log)
    return 0
