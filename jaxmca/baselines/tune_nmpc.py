"""Tune the envelope NMPC's cost weights on the perception score or on J over training drives (Optuna).

    python -m jaxmca.baselines.tune_nmpc --objective perceived                   # writes jaxmca/baselines/nmpc_felt.json
    python -m jaxmca.baselines.tune_nmpc --objective perceived --cost physical   # writes jaxmca/baselines/nmpc_felt_physical.json
    python -m jaxmca.baselines.tune_nmpc --objective J                           # writes jaxmca/baselines/nmpc_j.json
    python -m jaxmca.baselines.tune_nmpc --windows 2 --window-s 5 --trials 3 --out runs/nmpc.json   # a quick look

The NMPC tuned is ``BASE``: the cockpit envelope as constraints, the current reference held over the horizon
(``preview="hold"``: what a live simulator knows), 50 stages of 48 ms (2.4 s), with its cost (``--cost``, ``COSTS``)
``physical`` (the felt cues' error, and the joints') or ``perceived`` (besides that, the vestibular model's
perceived error above the thresholds and the tilt rate above the canals', ``NMPCConfig.perceived_weight``;
the default for ``--objective perceived``). Tuned: the weights of the cost's bounds (log-uniform; the
specific-force weight stays 1, the scale of the others). Each trial runs the
NMPC from rest over ``--windows`` windows of ``--window-s``, one from each of that many training drives
(spread over the drive), in ``--workers`` processes; the objective is ``tune_washout.objective_value``'s
(``J``: mean J; ``perceived``: mean perception score plus ``Penalties``), so the washout and the NMPC are
tuned alike. Optuna's TPE sampler (seeded) proposes ``--trials`` points, the defaults first. Never tuned on
validation, bank or foreign drives. The file records the weights, the objective before and after on the
tuning windows, and its provenance; ``load_tuned`` reads it.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import sys
import time

import numpy as np

from jaxmca import envelope, kinematics, metrics, tools
from jaxmca.baselines.nmpc import NMPCConfig
from jaxmca.baselines.tune_washout import Penalties, add_penalty_arguments, objective_value, penalties_from_arguments
from jaxmca.files import git_revision, write_json
from jaxmca.records import load_params

TUNED_FELT = os.path.join(os.path.dirname(__file__), "nmpc_felt.json")
"""The shipped perception-tuned NMPC with the perceived cost (the ``nmpc`` and ``nmpc_full`` of ``validate``)."""
TUNED_FELT_PHYSICAL = os.path.join(os.path.dirname(__file__), "nmpc_felt_physical.json")
"""The shipped perception-tuned NMPC with the physical cost only (``nmpc_physical``)."""
TUNED_J = os.path.join(os.path.dirname(__file__), "nmpc_j.json")
"""The shipped J-tuned weights, physical cost (``nmpc_j``)."""
OBJECTIVES = ("perceived", "J")
TUNED_FILES = {("perceived", "perceived"): TUNED_FELT, ("perceived", "physical"): TUNED_FELT_PHYSICAL, ("J", "physical"): TUNED_J}
"""The shipped file of each (objective, cost) tuning (another one needs ``--out``)."""
BASE = NMPCConfig(horizon_stages=50, envelope=True, preview="hold")
"""What is tuned: the envelope NMPC in ``hold`` mode at a 2.4 s horizon."""
PHYSICAL_BOUNDS = {
    # name: (low, high), log-uniform
    "omega_weight": (1.0, 300.0),
    "q_weight": (0.03, 30.0),
    "qd_weight": (0.003, 10.0),
    "qdd_weight": (1e-5, 1e-1),
    "terminal_qd_weight": (1e-3, 100.0),
}
"""Per squared unit, as ``NMPCConfig`` names them (the f weight is 1 per (m/s^2)^2)."""
PERCEIVED_BOUNDS = PHYSICAL_BOUNDS | {"perceived_weight": (1e-3, 10.0), "tilt_rate_weight": (1e-3, 10.0)}
"""Those, and the perceived cost's weights (per squared threshold unit)."""
COSTS = {"physical": (BASE, PHYSICAL_BOUNDS),
         "perceived": (BASE.replace(perceived_weight=0.1, tilt_rate_weight=0.1), PERCEIVED_BOUNDS)}
"""The NMPC each ``--cost`` starts from (its weights the first trial) and the bounds of its tuned weights:
0.1 per squared threshold unit weighs a perceived f error of 1 m/s^2 (16 thresholds) as about 20 of f's."""


def load_tuned(path: str = TUNED_FELT) -> NMPCConfig:
    """The tuned NMPC of a file this tool wrote; ``ValueError`` naming the file if unusable."""
    return load_params(path, NMPCConfig, "tuned-NMPC")


def scores_per_window(robot, config, settings: NMPCConfig, windows, workers: int) -> dict:
    """The NMPC with ``settings`` from rest over each window (N, T, 6), in ``workers`` processes: ``J``,
    ``perceived_error``, ``false_cues`` (N, 6), ``amplitude`` (N, 6), ``exits`` (N,) bool, and the solve
    times (``ms_mean``, ``ms_p99`` over all solves)."""
    from jaxmca.validation.nmpc_runs import NMPCJob, run_all

    results = run_all([NMPCJob(robot, config, settings, "rti", False, w) for w in windows], None, workers)
    felt = np.stack([report.felt for report, _ in results])
    pos0, rot0 = kinematics.head_pose(robot, robot.q_neutral_rad)
    exits = []
    for report, _ in results:
        pos, rot = kinematics.head_pose(robot, report.q_rad)
        exits.append(bool(np.any(envelope.margin(envelope.CockpitEnvelope(), pos0, rot0, pos, rot, report.felt[:, :3]) < 0.0)))
    p = metrics.perception(windows, felt, config.dt_s)
    return {"J": metrics.objective(windows, felt), "perceived_error": p["perceived_error"], "false_cues": p["false_cues"],
            "amplitude": metrics.amplitude_ratio(windows, felt), "exits": np.array(exits),
            "ms_mean": float(np.mean([s["ms_mean"] for _, s in results])), "ms_p99": float(max(s["ms_p99"] for _, s in results))}


def summary(scores: dict) -> dict:
    """Means over the windows, for the file's record."""
    return {"J": float(np.mean(scores["J"])), "perceived_error": float(np.mean(scores["perceived_error"])),
            "false_cues_max": float(np.max(scores["false_cues"])), "amplitude_f_xy": np.mean(scores["amplitude"][:, :2], axis=0).tolist(),
            "exits": int(np.sum(scores["exits"])), "ms_mean": scores["ms_mean"], "ms_p99": scores["ms_p99"]}


def tune(windows, robot, config, trials: int, objective: str, penalties: Penalties = Penalties(), workers: int = 2, seed: int = 0,
         progress: bool = True, base: NMPCConfig = BASE, bounds: dict = PHYSICAL_BOUNDS) -> dict:
    """Optuna TPE over ``bounds`` for the NMPC ``base`` (its weights enqueued first); returns the best settings, the objective
    of the defaults and of the best, every trial's value and the wall time."""
    import optuna
    from tqdm import tqdm

    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial({name: getattr(base, name) if getattr(base, name) > 0 else bounds[name][0] for name in bounds})
    records = {}

    def run(trial):
        settings = base.replace(**{name: trial.suggest_float(name, *bounds[name], log=True) for name in bounds})
        scores = scores_per_window(robot, config, settings, windows, workers)
        value = objective_value(scores, objective, penalties)
        records[trial.number] = summary(scores)
        return value if math.isfinite(value) else 1e6

    t0 = time.perf_counter()
    with tqdm(total=trials, desc=f"NMPC {objective} trials", disable=not progress) as bar:
        study.optimize(run, n_trials=trials, callbacks=[lambda s, t: (bar.update(), bar.set_postfix(best=f"{s.best_value:.3f}"))])
    best = study.best_trial
    return {"params": base.replace(**best.params), "before": study.trials[0].value, "after": best.value, "best_trial": best.number,
            "trials": [{"params": t.params, "value": t.value, **records[t.number]} for t in study.trials],
            "before_scores": records[0], "after_scores": records[best.number], "wall_s": round(time.perf_counter() - t0, 1)}


def tuning_windows(seed: int, windows: int, window_s: float, dt_s: float):
    """``windows`` windows (N, T, 6) of ``window_s``, one from each of the first ``windows`` training drives,
    their starts spread from the drive's start to its end; and the starts (steps)."""
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing

    logs = [ReferencePreprocessing().apply(log) for log in simulate_split("train", seed)]
    steps, length = int(round(window_s / dt_s)), min(len(log) for log in logs)
    if windows > len(logs) or steps > length:
        raise ValueError(f"{windows} windows of {window_s} s: the training split has {len(logs)} drives of {length * dt_s:.0f} s")
    starts = np.linspace(0, length - steps, windows).astype(int)
    return np.stack([logs[i].cues[s:s + steps] for i, s in enumerate(starts)]), starts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.baselines.tune_nmpc", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=tools.epilog("jaxmca.baselines.tune_nmpc"))
    parser.add_argument("--objective", choices=OBJECTIVES, default="perceived", help="perceived (default) or J")
    parser.add_argument("--cost", choices=list(COSTS), default=None,
                        help="the NMPC's cost: physical or perceived (default: perceived for --objective perceived, physical for J)")
    parser.add_argument("--windows", type=int, default=16, help="tuning windows, one per training drive (default 16)")
    parser.add_argument("--window-s", type=float, default=15.0, help="length of each window, s (default 15)")
    parser.add_argument("--trials", type=int, default=40, help="Optuna trials (default 40, the first the defaults)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: the cores)")
    add_penalty_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="the generated datasets' and the sampler's seed")
    parser.add_argument("--out", default=None, help="JSON to write (default: the shipped file of the objective and cost, TUNED_FILES)")
    args = parser.parse_args(argv)
    if args.window_s <= 0 or min(args.windows, args.trials, args.workers) < 1:
        parser.error("--window-s must be > 0; --windows, --trials and --workers >= 1")
    cost = args.cost or ("perceived" if args.objective == "perceived" else "physical")
    out = args.out or TUNED_FILES.get((args.objective, cost))
    if out is None:
        parser.error(f"--objective {args.objective} --cost {cost} has no shipped file: give --out")
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500

    robot, config = kr500(), PlatformConfig()
    revision = git_revision()  # of the code that runs, read before the long run
    try:
        windows, starts = tuning_windows(args.seed, args.windows, args.window_s, config.dt_s)
    except ValueError as e:
        parser.error(str(e))
    penalties = penalties_from_arguments(args)
    base, bounds = COSTS[cost]
    result = tune(windows, robot, config, args.trials, args.objective, penalties, args.workers, args.seed, base=base, bounds=bounds)
    record = {
        "params": result["params"].to_dict(), "objective": args.objective, "cost": cost,
        **({"penalties": dataclasses.asdict(penalties)} if args.objective == "perceived" else {}),
        "tuned": list(bounds), "bounds": {k: list(v) for k, v in bounds.items()},
        "provenance": {
            "date": datetime.date.today().isoformat(), "git_revision": revision,
            "data": f"generated training split (seed {args.seed}), pre-processed: one window of {args.window_s:g} s from each of its first {args.windows} drives (starts {starts.tolist()} steps), each from rest",
            "optimiser": f"optuna TPESampler(seed={args.seed}), {args.trials} trials, the defaults first, log-uniform in the bounds",
            "wall_s": result["wall_s"], "best_trial": result["best_trial"],
        },
        "train_subset": {"objective_before": result["before"], "objective_after": result["after"],
                         "before": result["before_scores"], "after": result["after_scores"]},
        "trials": result["trials"],
    }
    write_json(out, record)
    print(f"{args.objective} on the tuning windows: {result['before']:.3f} (defaults) -> {result['after']:.3f} (trial {result['best_trial']})")
    print(json.dumps(record["params"], indent=2))
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
