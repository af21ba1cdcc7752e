"""Does the NMPC teacher's label reproduce the NMPC? Per training window: its label-driven rollout
(``imitation.nmpc_expert.rollout``, the NMPC's own label drives ``step_jerk``) against the NMPC's own run.

    python benchmarks/nmpc_label_rollouts.py --jerk-scale 400 --ang-acc-scale 20 --windows 0,3,18,21
    python benchmarks/nmpc_label_rollouts.py --student runs/nmpc_replan/clone.npz --replan-every-step --windows 0 --steps 1500

One window of ``--steps`` from each generated training drive (seed 0, as ``warm_start_params`` draws them);
per window: envelope exits and the first, the fraction of labels outside [-1, 1] (clipped), failed NMPC
solves, the perception score of the rollout and of the NMPC's own ``run_loop`` on the same cues. Prints
one JSON line per window and a Markdown table.

``--student POLICY`` (an exported clone): per window, the student's action against the NMPC's label on two
runs, the NMPC's labels driving (the states the clone was fitted on) and the student driving (DAgger's
states): the labels' variance, the student's mean squared error, the first exit and the mean absolute error
per action entry over the first 100 steps; the platform scales are the student's.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform as pyplatform

import numpy as np

from jaxmca import envelope, metrics, platform
from jaxmca.baselines import nmpc, tune_nmpc
from jaxmca.cueing import RewardWeights
from jaxmca.deploy.loop import run_loop
from jaxmca.envelope import CockpitEnvelope
from jaxmca.imitation.nmpc_expert import ExpertJob, rollout, windows
from jaxmca.reference import datasets
from jaxmca.robot import kr500


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jerk-scale", type=float, default=400.0, help="PlatformConfig.jerk_scale_m_s3")
    parser.add_argument("--ang-acc-scale", type=float, default=20.0, help="PlatformConfig.ang_acc_scale_rad_s2")
    parser.add_argument("--windows", default="0,3,6,9,12,15,18,21,24,27", help="training windows (drive indices)")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--noise", type=float, default=0.0, help="DART noise on the action")
    parser.add_argument("--replan-every-step", action="store_true", help="the NMPC re-plans at every step it labels")
    parser.add_argument("--student", help="a policy file (an exported clone): compare its actions with the labels (module note)")
    args = parser.parse_args(argv)
    robot = kr500()
    config = platform.PlatformConfig(jerk_scale_m_s3=args.jerk_scale, ang_acc_scale_rad_s2=args.ang_acc_scale)
    settings = tune_nmpc.load_tuned()
    train, _ = datasets.split_arrays(None, 0)
    cues = windows(np.asarray(train, np.float64), args.steps, 0)
    if args.student:
        return compare_student(args, robot, settings, cues)
    print(f"date {datetime.date.today()}, {pyplatform.machine()}, {os.cpu_count()} cores; {config}; re-plan every step: {args.replan_every_step}")
    rows = []
    for i in map(int, args.windows.split(",")):
        w = cues[i]
        r = rollout(ExpertJob(w, robot, config, settings, RewardWeights(), CockpitEnvelope(), None, args.noise, i, args.replan_every_step))
        own = run_loop(nmpc.NMPCMCA(robot, config, settings), w[:, :3], w[:, 3:])
        row = {"window": i, "exits": int(r["outside"].sum()), "first_exit": first_exit(r["outside"]),
               "clipped": float(np.mean(r["label_excess"] > 0)), "failed_solves": r["failed_solves"],
               "perception": float(metrics.perceived_error(w, r["felt"])), "own_perception": float(metrics.perceived_error(w, own.felt)),
               "own_exits": envelope.run_check(robot, own.q_rad, own.felt)["envelope_exits"]}
        print(json.dumps(row), flush=True)
        rows.append(row)
    print("| window | exits | labels clipped | failed solves | perception (labels drive) | perception (NMPC's own) |\n|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window']} | {r['exits']} | {100 * r['clipped']:.1f} % | {r['failed_solves']} | {r['perception']:.3f} | {r['own_perception']:.3f} |")


def first_exit(outside) -> int | None:
    """The first step (T,) outside the envelope, None if none."""
    return int(np.argmax(outside)) if outside.any() else None


def compare_student(args, robot, settings, cues):
    """``--student``: the student's actions against the NMPC's labels on ``cues`` (windows, T, 6), the NMPC
    driving and the student driving."""
    from jaxmca.deploy import policy_file

    student = policy_file.read(args.student)
    print(f"date {datetime.date.today()}, {pyplatform.machine()}, {os.cpu_count()} cores; student {args.student}; {student.platform}")
    rows = []
    for i in map(int, args.windows.split(",")):
        for driver in ("NMPC", "student"):
            job = ExpertJob(cues[i], robot, student.platform, settings, RewardWeights(), CockpitEnvelope(), student if driver == "student" else None,
                            args.noise, i, args.replan_every_step)
            r = rollout(job)
            error = student.action(r["observations"]) - r["actions"]
            row = {"window": i, "driver": driver, "label_variance": float(np.mean(np.var(r["actions"], axis=0))), "mse": float(np.mean(error**2)),
                   "first_exit": first_exit(r["outside"]), "clipped": float(np.mean(r["label_excess"] > 0)),
                   "first_100_abs_error": np.round(np.abs(error[:100]).mean(axis=0), 4).tolist(),
                   "first_100_abs_label": np.round(np.abs(r["actions"][:100]).mean(axis=0), 4).tolist()}
            print(json.dumps(row), flush=True)
            rows.append(row)
    print("| window | driver | labels' variance | student's MSE | first exit | labels clipped |\n|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window']} | {r['driver']} | {r['label_variance']:.2e} | {r['mse']:.2e} | {r['first_exit']} | {100 * r['clipped']:.1f} % |")


if __name__ == "__main__":
    main()
