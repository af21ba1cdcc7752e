"""Tune the classical washout with SHGO (the paper's optimiser) on the objective J over training drives.

    python -m jaxmca.baselines.tune_washout                      # writes jaxmca/baselines/washout_tuned.json
    python -m jaxmca.baselines.tune_washout --windows 1 --window-s 5 --max-evals 80 --out runs/cw.json   # a quick look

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

from jaxmca.baselines.washout import WashoutParams
from jaxmca.files import git_revision, write_json

TUNED = os.path.join(os.path.dirname(__file__), "washout_tuned.json")
"""The shipped tuned parameters (``python -m jaxmca.baselines.tune_washout`` writes it)."""

BOUNDS = {
    # name: (low, high); the other fields keep their defaults (limits, zeta 1, tilt_max 20 deg)
    "k_f_xy": (0.01, 1.0),
    "k_f_z": (0.01, 1.0),
    "k_omega": (0.01, 1.0),
    "hp_f_omega_xy_rad_s": (0.3, 6.0),
    "hp_f_omega_z_rad_s": (0.3, 6.0),
    "hp_f_break_rad_s": (0.0, 1.0),
    "lp_tilt_omega_rad_s": (0.3, 6.0),
    "tilt_rate_max_rad_s": (math.radians(0.5), math.radians(10.0)),
    "hp_omega_rad_s": (0.05, 6.0),
}
"""SHGO's box: gains (-), break frequencies (rad/s), the tilt-rate limit (rad/s, 0.5-10 deg/s)."""


def params_from_vector(x, base: WashoutParams = WashoutParams()) -> WashoutParams:
    """``base`` with the tuned fields set from ``x`` (clipped into ``BOUNDS``)."""
    return dataclasses.replace(base, **{name: float(np.clip(v, *BOUNDS[name])) for name, v in zip(BOUNDS, x)})


def load_tuned(path: str = TUNED) -> WashoutParams:
    """The tuned parameters of a file this tool wrote; ``ValueError`` naming the file if unusable."""
    try:
        with open(path) as f:
            values = json.load(f)["params"]
        return WashoutParams.from_dict(values)
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: not a tuned-washout file ({type(e).__name__}: {e})") from None


def j_per_drive(robot, config, references):
    """``J(params)`` of the washout on each drive (N, T, 6): a NumPy array (N,), compiled once.

    In float64 (``jax.enable_x64``), as the NumPy washout runs: the third-order high-pass has its poles
    within 0.2 % of z = 1, where float32 coefficients misplace them and the filter leaks DC (the first
    tuning, in float32, scored 1.20 on validation for parameters that score 0.23 in float64)."""
    import jax
    import jax.numpy as jnp

    from jaxmca import metrics
    from jaxmca.baselines import washout

    washout.register_jax_pytrees()
    with jax.enable_x64(True):
        refs = jnp.asarray(np.asarray(references), jnp.float64)

    @jax.jit
    def per_drive(params, refs):
        felt, _ = jax.vmap(lambda r: washout.rollout(robot, config, params, r))(refs)
        return metrics.objective(refs, felt, jnp)

    def evaluate(params):
        with jax.enable_x64(True):
            return np.asarray(per_drive(jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), params), refs))

    return evaluate


class _Budget(Exception):
    """The evaluation budget is spent."""


def tune(references, robot, config, n: int = 64, local: int = 3, max_evals: int = 500, start: WashoutParams = WashoutParams(),
         progress: bool = True) -> dict:
    """SHGO over ``BOUNDS`` (stopped after ``max_evals`` evaluations of J, keeping the best point seen);
    returns the best parameters, J before (``start``) and after, the count of evaluations and the wall time."""
    from scipy.optimize import shgo
    from tqdm import tqdm

    per_drive = j_per_drive(robot, config, references)
    j_of = lambda params: float(np.mean(per_drive(params)))  # noqa: E731
    bar = tqdm(desc="J evaluations", unit="eval", total=max_evals, disable=not progress, mininterval=2.0)
    best = {"J": math.inf, "x": None}

    def f(x):
        if bar.n >= max_evals:
            raise _Budget
        j = j_of(params_from_vector(x, start))
        j = j if math.isfinite(j) else 1e6
        if j < best["J"]:
            best.update(J=j, x=np.array(x))
        bar.update()
        bar.set_postfix(best_J=f"{best['J']:.3f}")
        return j

    t0 = time.perf_counter()
    j_before = j_of(start)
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
    x = best["x"]
    tuned = params_from_vector(x, start)
    return {"params": tuned, "J_before": j_before, "J_after": j_of(tuned), "evaluations": bar.n, "wall_s": round(time.perf_counter() - t0, 1),
            "shgo_message": message}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.baselines.tune_washout", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--window-s", type=float, default=20.0, help="length of each tuning window, s (default 20)")
    parser.add_argument("--windows", type=int, default=3, help="windows per training drive, spread over it (default 3)")
    parser.add_argument("--n", type=int, default=64, help="SHGO's Sobol sampling points (default 64)")
    parser.add_argument("--local", type=int, default=3, help="local (Powell) searches from the best sampling points (default 3)")
    parser.add_argument("--max-evals", type=int, default=500, help="evaluations of J in all (default 500)")
    parser.add_argument("--seed", type=int, default=0, help="the generated datasets' seed")
    parser.add_argument("--out", default=TUNED, help="JSON to write (default: the shipped jaxmca/baselines/washout_tuned.json)")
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
    result = tune(train, robot, config, args.n, args.local, args.max_evals)

    validation = [log for log in drives(None, args.seed, prep)][:-1]  # the 15 generated drives (equal lengths)
    validation_j = j_per_drive(robot, config, np.stack([log.cues for log in validation]))
    names = [log.name for log in validation]
    before = dict(zip(names, validation_j(WashoutParams()).tolist()))
    after = dict(zip(names, validation_j(result["params"]).tolist()))
    record = {
        "params": result["params"].to_dict(),
        "tuned": list(BOUNDS),
        "bounds": {k: list(v) for k, v in BOUNDS.items()},
        "provenance": {
            "date": datetime.date.today().isoformat(), "git_revision": revision,
            "data": f"generated training split (seed {args.seed}), pre-processed: {args.windows} windows of {steps * config.dt_s:.0f} s from each of its {len(logs)} drives (starts {starts.tolist()} steps), each from rest",
            "arithmetic": "float64 (jax.enable_x64), as the NumPy washout",
            "optimiser": f"scipy.optimize.shgo, sobol n={args.n}, iters=1, bounded Powell from the best {args.local}, at most {args.max_evals} evaluations",
            "evaluations": result["evaluations"], "wall_s": result["wall_s"], "shgo_message": result["shgo_message"],
        },
        "J_train_subset": {"before": result["J_before"], "after": result["J_after"]},
        "J_validation": {"before": before, "after": after},
    }
    write_json(args.out, record)
    print(f"J on the tuning subset: {result['J_before']:.3f} (defaults) -> {result['J_after']:.3f} (tuned)")
    print(f"J on the validation drives, mean: {np.mean(list(before.values())):.3f} -> {np.mean(list(after.values())):.3f}")
    at_bound = [k for k, (lo, hi) in BOUNDS.items() if min(abs(getattr(result["params"], k) - lo), abs(getattr(result["params"], k) - hi)) < 1e-3 * (hi - lo)]
    print(f"parameters at a bound: {', '.join(at_bound) or 'none'}")
    print(json.dumps(record["params"], indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
