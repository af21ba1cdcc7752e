"""How well the warm start's clone drives, against its teacher and zero motion, on every set of drives.

    python benchmarks/warm_start_quality.py                                   # the warm_start preset's clone
    python benchmarks/warm_start_quality.py --set warm_start_dagger_rounds=2  # with DAgger rounds
    python benchmarks/warm_start_quality.py --set 'policy_hidden=[64,64]' --out clone.json
    python benchmarks/warm_start_quality.py --train-drives 84                 # 3 x the training cars and manoeuvres

Builds the warm start exactly as ``python -m jaxmca.train --preset warm_start`` does before PPO (the
training env of the generated split, seed ``--seed``; ``--set`` overrides PPOConfig fields as in train),
then rolls the clone's mean action and the teacher through whole drives, from rest, in the training
env's platform model (float64 when the preset's ``float64_platform``). Per set (``teacher_quality.
evaluation_sets``): mean J of the clone and of the teacher, zero motion's, the drives on which each is
not better than zero motion and on which each leaves the cockpit envelope, and the clone's worst
J / |zero-motion J| ratio; on the validation drives, each against the tuned washout of ``--cw-report``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from teacher_quality import ROOT, against_cw, evaluation_sets  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="warm_start")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a PPOConfig field")
    parser.add_argument("--seed", type=int, default=0, help="the generated training drives' and the fit's seed")
    parser.add_argument("--train-drives", type=int, default=None,
                        help="generate this many training drives (the training split's spec, seed offsets 0..N-1, N < 500) instead of its 28, "
                             "for the clone and its 'train' row")
    parser.add_argument("--foreign", default=os.path.join(ROOT, "..", "shared", "data", "foreign"))
    parser.add_argument("--out", default=None, help="write the figures as JSON")
    parser.add_argument("--cw-report", default=os.path.join(ROOT, "reports", "validation", "report.json"),
                        help="a validate report with the tuned washout ('cw'): the clone and the teacher against it per validation drive")
    args = parser.parse_args(argv)

    from jaxmca import ppo
    from jaxmca.train import config_overrides

    try:
        config = ppo.preset(args.preset, **config_overrides(args.set))
    except (TypeError, ValueError) as e:
        parser.error(str(e))
    if config.warm_start is None:
        parser.error(f"preset {args.preset!r} with these overrides has no warm start")
    import jax

    if config.float64_platform:
        jax.config.update("jax_enable_x64", True)  # before any array is made
    import jax.numpy as jnp
    import numpy as np
    from tqdm import tqdm

    from jaxmca import warm_start
    from jaxmca.env import MotionCueingEnv, objective_per_drive
    from jaxmca.reference import datasets
    from jaxmca.reference.datasets import split_arrays

    if args.train_drives is not None:
        if not 1 <= args.train_drives < 500:  # the test split's seed offset is 500
            parser.error(f"--train-drives {args.train_drives}: choose 1..499")
        spec = datasets.SPLITS["train"][0]
        datasets.SPLITS["train"] = [dataclasses.replace(spec, offset=i) for i in range(args.train_drives)]
    train, _ = split_arrays(None, args.seed)
    env = MotionCueingEnv(train, window_steps=config.window_steps, min_window_steps=config.min_window_steps,
                          perturbed_start_fraction=config.perturbed_start_fraction)
    start = time.perf_counter()
    params, figures = warm_start.warm_start_params(env, config, seed=args.seed, progress=True)
    wall_s = time.perf_counter() - start
    policies = {"clone": warm_start.student_actor(env, config, params), "teacher": warm_start.teacher_from_observation(env, warm_start.load_teacher()),
                "zero": lambda obs: jnp.zeros(obs.shape[:-1] + (env.action_size,))}
    scores = {name: jax.jit(lambda refs, p=policy: objective_per_drive(env, p, refs)) for name, policy in policies.items()}
    rows = {}
    for set_name, arrays in tqdm(evaluation_sets(args.foreign).items(), desc="sets", leave=False):
        figures_by_policy = {name: [np.concatenate(x) for x in zip(*((np.asarray(v) for v in score(jnp.asarray(refs))) for refs in arrays))]
                             for name, score in scores.items()}
        zero_j = figures_by_policy["zero"][0]
        row = {"drives": len(zero_j), "zero_motion_J": float(zero_j.mean())}
        for name in ("clone", "teacher"):
            j, _, exited = figures_by_policy[name]
            row[name] = {"J": float(j.mean()), "not_better": int(np.sum(j >= zero_j)), "envelope_exits": int(np.sum(exited)),
                         "worst_ratio": float(np.max(j / np.abs(zero_j)))}
            if set_name == "validation" and os.path.exists(args.cw_report):
                row[name]["against_cw"] = against_cw(j, args.cw_report, name)
        rows[set_name] = row
    record = {"preset": args.preset, "overrides": args.set, "seed": args.seed, "warm_start_wall_s": round(wall_s, 1),
              "fit": {k: v for k, v in figures.items() if k != "teacher_params"}, "sets": rows}
    print(f"\n{args.preset} {' '.join(args.set)} (seed {args.seed}; warm start {wall_s:.0f} s); DAgger rounds: {figures['dagger']}")
    print("| set | drives | J clone (teacher) | zero motion J | not better than zero, clone (teacher) | envelope exits, clone (teacher) | worst ratio, clone |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        c, t = r["clone"], r["teacher"]
        print(f"| {name} | {r['drives']} | {c['J']:.3f} ({t['J']:.3f}) | {r['zero_motion_J']:.3f} | {c['not_better']} ({t['not_better']}) | "
              f"{c['envelope_exits']} ({t['envelope_exits']}) | {c['worst_ratio']:.3f} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
