"""Analytic policy gradients for the input shaping of the perception-tuned washout (``jaxmca.shaped_washout``).

Trains the network that shapes the classical washout's input (``apg`` preset's settings unless ``--set``),
from a zero output layer (the washout exactly), and scores the deterministic policy on the test drive and
every third bank drive at each evaluation, as ``jaxmca.train`` selects. Writes ``metrics.jsonl`` (one line per
evaluation) and ``params_<step>.pkl`` (normaliser, policy, value) to ``--out``.

    python benchmarks/shaped_washout_apg.py --steps 2000000 --out runs/shaped
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pickle
import time

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--evals", type=int, default=9)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=JSON", help="a PPOConfig field (JSON value)")
    parser.add_argument("--f-scale", type=float, default=3.0, help="Shaping.f_scale_m_s2")
    parser.add_argument("--omega-scale", type=float, default=0.3, help="Shaping.omega_scale_rad_s")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import apg, ppo
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines import tune_washout
    from jaxmca.cueing import RewardWeights
    from jaxmca.env import MotionCueingEnv, drive_scores
    from jaxmca.reference import datasets

    config = ppo.PPOConfig(**(ppo.PRESETS["apg"] | {"start_policy": None}))
    config = dataclasses.replace(config, **{k: json.loads(v) for k, v in (s.split("=", 1) for s in args.set)})
    weights = RewardWeights(**ppo.PRESET_REWARD_WEIGHTS["apg"])
    train_refs, test_refs = datasets.split_arrays(None, args.seed)
    bank_refs = datasets.bank_array(None, args.seed, every=3)
    base = MotionCueingEnv(train_refs, reward_weights=weights, window_steps=config.window_steps, min_window_steps=config.min_window_steps,
                           perturbed_start_fraction=config.perturbed_start_fraction)
    env = sw.ShapedWashoutEnv(base, tune_washout.load_tuned(tune_washout.TUNED_FELT), sw.Shaping(args.f_scale, args.omega_scale))
    os.makedirs(args.out, exist_ok=True)
    log = open(os.path.join(args.out, "metrics.jsonl"), "a")
    scores = {}

    def policy_params_fn(step, make_policy, params):
        if "fn" not in scores:
            def fn(p, refs):
                policy = make_policy(p, deterministic=True)
                return drive_scores(env, lambda obs: policy(obs.astype(jnp.float32), jax.random.PRNGKey(0))[0], refs)
            scores["fn"] = jax.jit(fn)
        test = {k: np.asarray(v) for k, v in scores["fn"](params, jnp.asarray(test_refs)).items()}
        bank = {k: np.asarray(v) for k, v in scores["fn"](params, jnp.asarray(bank_refs)).items()}
        record = {"step": int(step), "test_perceived_error": float(test["perceived_error"].mean()), "test_J": float(test["J"].mean()),
                  "bank_perceived_error": float(bank["perceived_error"].mean()), "bank_J": float(bank["J"].mean()),
                  "envelope_exits": int(test["exits"].sum() + bank["exits"].sum()), "wall_s": round(time.perf_counter() - start, 1)}
        log.write(json.dumps(record) + "\n")
        log.flush()
        print(record, flush=True)
        with open(os.path.join(args.out, f"params_{int(step)}.pkl"), "wb") as f:
            pickle.dump(jax.tree_util.tree_map(np.asarray, params), f)

    def progress_fn(step, figures):
        print(step, {k: round(v, 5) for k, v in figures.items()}, flush=True)

    start = time.perf_counter()
    apg.train(env, dataclasses.replace(config, num_evals=args.evals), args.steps, args.seed, progress_fn, policy_params_fn)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
