"""Tune the classical washout with SHGO (the paper's optimiser) on J or on the perception score over
training drives.

    python -m jaxmca.baselines.tune_washout                      # J: writes jaxmca/baselines/washout_tuned.json
    python -m jaxmca.baselines.tune_washout --objective perceived  # writes jaxmca/baselines/washout_felt.json
    python -m jaxmca.baselines.tune_washout --windows 1 --window-s 5 --max-evals 80 --out runs/cw.json   # a quick look

Objectives (``OBJECTIVES``): ``J``, the mean J (the paper's); ``perceived``, the mean perception score
(``metrics.perception``) plus ``Penalties.exit`` per unit fraction of windows on which the cockpit leaves
its envelope (``jaxmca.envelope``, defaults) and, optionally, ``Penalties.false_cue`` per threshold unit
of false cue above 1 on any channel (mean over windows of the sum over channels).

One evaluation of J runs the washout through the platform model (``washout.rollout``, one ``lax.scan``)
over every tuning window at once (vmapped): ``--windows`` windows of ``--window-s`` spread over each of
the 28 mixed training drives (a stratified subset: every drive holds every scenario kind). SHGO samples
``--n`` Sobol points in the bounds below, then runs bounded Powell searches from the best ``--local`` of
them, within ``--max-evals`` evaluations in all. The result, with
its provenance (date, data, evaluations, J before and after on the tuning subset and on the validation
drives), is written as JSON; ``load_tuned()`` reads the shipped one.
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

from jaxmca import metrics, tools
from jaxmca.baselines.washout import WashoutParams
from jaxmca.files import git_revision, write_json
from jaxmca.records import load_params

TUNED = os.path.join(os.path.dirname(__file__), "washout_tuned.json")
"""The shipped J-tuned parameters (``python -m jaxmca.baselines.tune_washout`` writes it)."""
TUNED_FELT = os.path.join(os.path.dirname(__file__), "washout_felt.json")
"""The shipped perception-tuned parameters (``--objective perceived``)."""
OBJECTIVES = {"J": TUNED, "perceived": TUNED_FELT}
"""The objectives and the file each writes by default."""


@dataclasses.dataclass(frozen=True)
class Penalties:
    """What the ``perceived`` objective adds to the mean perception score."""

    exit: float = 10.0
    """Per unit fraction of windows that leave the cockpit envelope."""
    false_cue: float = 0.0
    """Per threshold unit (RMS) of false cue above 1, summed over the channels, mean over the windows (the
    shipped perception-tuned washout: 0, the perception score alone; BENCHMARKS.md has the frontier)."""


BOUNDS = {
    # name: (low, high); the other fields keep their defaults (limits, zeta 1)
    "k_f_xy": (0.01, 1.0),
    "k_f_z": (0.01, 1.0),
    "k_omega": (0.01, 1.0),
    "hp_f_omega_xy_rad_s": (0.3, 12.0),
    "hp_f_omega_z_rad_s": (0.3, 12.0),
    "hp_f_break_rad_s": (0.0, 1.0),
    "lp_tilt_omega_rad_s": (0.3, 30.0),
    "tilt_rate_max_rad_s": (math.radians(0.5), math.radians(20.0)),
    "hp_omega_rad_s": (0.05, 12.0),
    "tilt_max_rad": (math.radians(5.0), math.radians(28.0)),
    "k_tilt_ratio": (0.0, 2.0),
}
"""SHGO's box: gains (-), break frequencies (rad/s), the tilt-rate limit (rad/s, 0.5-20 deg/s), the
largest tilt (rad, 5-28 deg: inside the envelope's 30 deg). A file records the box it was tuned in: the
J-tuned file's was 0.3-6 rad/s for the frequencies, 0.5-10 deg/s for the tilt rate, and left the largest
tilt at 20 deg. For the perception score the frequencies' upper bounds were widened to 12 rad/s and the
largest tilt added (its good points sat near 6 rad/s), then the tilt low-pass to 30 rad/s and the tilt
rate to 20 deg/s (its optimum sat on 12 rad/s and 10 deg/s); ``k_tilt_ratio`` (tilt coordination's
gain apart from the translation's, 0-2) came last."""


def params_from_vector(x, base: WashoutParams = WashoutParams()) -> WashoutParams:
    """``base`` with the tuned fields set from ``x`` (clipped into ``BOUNDS``)."""
    return dataclasses.replace(base, **{name: float(np.clip(v, *BOUNDS[name])) for name, v in zip(BOUNDS, x)})


def load_tuned(path: str = TUNED) -> WashoutParams:
    """The tuned parameters of a file this tool wrote; ``ValueError`` naming the file if unusable."""
    return load_params(path, WashoutParams, "tuned-washout")


def scores_per_drive(robot, config, references):
    """``scores(params) -> dict`` of the washout on each drive (N, T, 6), NumPy arrays, compiled once: ``J``
    (N,), ``perceived_error`` (N,), ``false_cues`` (N, 6) (``metrics.perception``), ``amplitude`` (N, 6)
    (``metrics.amplitude_ratio``) and ``exits`` (N,) bool (the cockpit left its envelope).

    In float64 (``jax.enable_x64``), as the NumPy washout runs: the third-order high-pass has its poles
    within 0.2 % of z = 1, where float32 coefficients misplace them and the filter leaks DC (the first
    tuning, in float32, scored 1.20 on validation for parameters that score 0.23 in float64)."""
    import jax
    import jax.numpy as jnp

    from jaxmca import envelope
    from jaxmca import jax_backend as jb
    from jaxmca.baselines import washout

    washout.register_jax_pytrees()
    with jax.enable_x64(True):
        refs = jnp.asarray(np.asarray(references), jnp.float64)
        origin, rot0 = jb.head_pose(robot, jnp.asarray(robot.q_neutral_rad))

    @jax.jit
    def per_drive(params, refs):
        felt, q = jax.vmap(lambda r: washout.rollout(robot, config, params, r))(refs)
        pos, rot = jb.head_pose(robot, q)
        inside = envelope.margin(envelope.CockpitEnvelope(), origin, rot0, pos, rot, felt[..., :3], jnp) >= 0.0
        p = metrics.perception(refs, felt, config.dt_s, jnp)
        return {"J": metrics.objective(refs, felt, jnp), "perceived_error": p["perceived_error"], "false_cues": p["false_cues"],
                "amplitude": metrics.amplitude_ratio(refs, felt, jnp), "exits": ~jnp.all(inside, axis=-1)}

    def evaluate(params):
        with jax.enable_x64(True):
            out = per_drive(jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), params), refs)
            return {k: np.asarray(v) for k, v in out.items()}

    return evaluate


def add_penalty_arguments(parser) -> None:
    """``--exit-penalty``, ``--false-cue-penalty``: one option per ``Penalties`` field."""
    for field in dataclasses.fields(Penalties):
        parser.add_argument(f"--{field.name.replace('_', '-')}-penalty", dest=f"{field.name}_penalty", type=float, default=field.default,
                            help=f"perceived: {field.name} penalty (default {field.default}; see tune_washout.Penalties)")


def penalties_from_arguments(args) -> Penalties:
    """The ``Penalties`` of the options ``add_penalty_arguments`` added."""
    return Penalties(**{f.name: getattr(args, f"{f.name}_penalty") for f in dataclasses.fields(Penalties)})


def objective_value(scores: dict, objective: str, penalties: Penalties = Penalties()) -> float:
    """The value SHGO minimises for the per-drive ``scores`` (``scores_per_drive``)."""
    if objective == "J":
        return float(np.mean(scores["J"]))
    if objective == "perceived":
        return float(np.mean(scores["perceived_error"]) + penalties.exit * np.mean(scores["exits"])
                     + penalties.false_cue * np.mean(metrics.false_cue_excess(scores["false_cues"])))
    raise ValueError(f"objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")


class _Budget(Exception):
    """The evaluation budget is spent."""


def tune(references, robot, config, n: int = 64, local: int = 3, max_evals: int = 500, start: WashoutParams = WashoutParams(),
         progress: bool = True, objective: str = "J", penalties: Penalties = Penalties()) -> dict:
    """SHGO over ``BOUNDS`` on ``objective`` (stopped after ``max_evals`` evaluations, keeping the best
    point seen); returns the best parameters, the objective before (``start``) and after, the count of
    evaluations and the wall time."""
    from scipy.optimize import shgo
    from tqdm import tqdm

    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    per_drive = scores_per_drive(robot, config, references)
    value_of = lambda params: objective_value(per_drive(params), objective, penalties)  # noqa: E731
    bar = tqdm(desc=f"{objective} evaluations", unit="eval", total=max_evals, disable=not progress, mininterval=2.0)
    best = {"value": math.inf, "x": None}

    def f(x):
        if bar.n >= max_evals:
            raise _Budget
        value = value_of(params_from_vector(x, start))
        value = value if math.isfinite(value) else 1e6
        if value < best["value"]:
            best.update(value=value, x=np.array(x))
        bar.update()
        bar.set_postfix(best=f"{best['value']:.3f}")
        return value

    t0 = time.perf_counter()
    before = value_of(start)
    try:
        result = shgo(f, list(BOUNDS.values()), n=n, iters=1, sampling_method="sobol",
                      minimizer_kwargs={"method": "Powell", "bounds": list(BOUNDS.values()), "options": {"xtol": 1e-3, "ftol": 1e-4}},
                      options={"local_iter": local})
        message = str(result.message)
    except _Budget:
        message = f"stopped after {max_evals} evaluations (the budget)"
    bar.close()
    if best["x"] is None:
        raise RuntimeError(f"SHGO evaluated nothing ({message}); raise --n")
    tuned = params_from_vector(best["x"], start)
    return {"params": tuned, "before": before, "after": value_of(tuned), "evaluations": bar.n, "wall_s": round(time.perf_counter() - t0, 1),
            "shgo_message": message}


def summary(scores: dict) -> dict:
    """Means over the drives of ``scores_per_drive``'s figures, for the file's record."""
    return {"J": float(np.mean(scores["J"])), "perceived_error": float(np.mean(scores["perceived_error"])),
            "false_cues_max": float(np.max(scores["false_cues"])), "exits": int(np.sum(scores["exits"]))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.baselines.tune_washout", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.baselines.tune_washout"))
    parser.add_argument("--window-s", type=float, default=20.0, help="length of each tuning window, s (default 20)")
    parser.add_argument("--windows", type=int, default=3, help="windows per training drive, spread over it (default 3)")
    parser.add_argument("--n", type=int, default=64, help="SHGO's Sobol sampling points (default 64)")
    parser.add_argument("--local", type=int, default=3, help="local (Powell) searches from the best sampling points (default 3)")
    parser.add_argument("--max-evals", type=int, default=500, help="evaluations of the objective in all (default 500)")
    parser.add_argument("--objective", choices=list(OBJECTIVES), default="J", help="J (the paper's, default) or perceived (the perception score, see above)")
    add_penalty_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="the generated datasets' seed")
    parser.add_argument("--out", default=None, help="JSON to write (default: the shipped file of the objective, washout_tuned.json or washout_felt.json)")
    args = parser.parse_args(argv)
    if args.window_s <= 0 or min(args.windows, args.n, args.local, args.max_evals) < 1:
        parser.error("--window-s must be > 0; --windows, --n, --local and --max-evals >= 1")
    from jaxmca.platform import PlatformConfig
    from jaxmca.reference.datasets import simulate_split
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.robot import kr500
    from jaxmca.validation.evaluate import drives

    robot, config, prep = kr500(), PlatformConfig(), ReferencePreprocessing()
    revision = git_revision()  # of the code that runs, read before the long run
    steps = int(round(args.window_s / config.dt_s))
    logs = [prep.apply(log) for log in simulate_split("train", args.seed)]
    length = min(len(log) for log in logs)
    if steps * args.windows > length:
        parser.error(f"--windows {args.windows} of --window-s {args.window_s} do not fit in a training drive of {length * config.dt_s:.0f} s")
    starts = np.linspace(0, length - steps, args.windows).astype(int)
    train = np.stack([log.cues[s:s + steps] for log in logs for s in starts])
    print(f"tuning on {train.shape[0]} windows of {steps * config.dt_s:.0f} s ({args.windows} per training drive)")
    penalties = penalties_from_arguments(args)
    result = tune(train, robot, config, args.n, args.local, args.max_evals, objective=args.objective, penalties=penalties)
    out = args.out or OBJECTIVES[args.objective]

    validation = [log for log in drives(None, args.seed, prep)][:-1]  # the 15 generated drives (equal lengths)
    validation_scores = scores_per_drive(robot, config, np.stack([log.cues for log in validation]))
    names = [log.name for log in validation]
    per_drive = lambda scores: {n: {"J": float(j), "perceived_error": float(p)} for n, j, p in zip(names, scores["J"], scores["perceived_error"])}  # noqa: E731
    before, after = validation_scores(WashoutParams()), validation_scores(result["params"])
    train_scores = scores_per_drive(robot, config, train)
    record = {
        "params": result["params"].to_dict(),
        "objective": args.objective,
        **({"penalties": dataclasses.asdict(penalties)} if args.objective == "perceived" else {}),
        "tuned": list(BOUNDS),
        "bounds": {k: list(v) for k, v in BOUNDS.items()},
        "provenance": {
            "date": datetime.date.today().isoformat(), "git_revision": revision,
            "data": f"generated training split (seed {args.seed}), pre-processed: {args.windows} windows of {steps * config.dt_s:.0f} s from each of its {len(logs)} drives (starts {starts.tolist()} steps), each from rest",
            "arithmetic": "float64 (jax.enable_x64), as the NumPy washout",
            "optimiser": f"scipy.optimize.shgo on {args.objective}, sobol n={args.n}, iters=1, bounded Powell from the best {args.local}, at most {args.max_evals} evaluations",
            "evaluations": result["evaluations"], "wall_s": result["wall_s"], "shgo_message": result["shgo_message"],
        },
        "train_subset": {"objective_before": result["before"], "objective_after": result["after"],
                         "before": summary(train_scores(WashoutParams())), "after": summary(train_scores(result["params"]))},
        "validation": {"before": summary(before), "after": summary(after), "per_drive_before": per_drive(before), "per_drive_after": per_drive(after)},
    }
    write_json(out, record)
    print(f"{args.objective} on the tuning subset: {result['before']:.3f} (defaults) -> {result['after']:.3f} (tuned)")
    print(f"validation drives (means): {record['validation']['before']} -> {record['validation']['after']}")
    at_bound = [k for k, (lo, hi) in BOUNDS.items() if min(abs(getattr(result["params"], k) - lo), abs(getattr(result["params"], k) - hi)) < 1e-3 * (hi - lo)]
    print(f"parameters at a bound: {', '.join(at_bound) or 'none'}")
    print(json.dumps(record["params"], indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
