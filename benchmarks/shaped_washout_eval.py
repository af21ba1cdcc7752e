"""Held-out scores of a shaped-washout policy (``benchmarks/shaped_washout_apg.py``) against its washout alone.

For each set (the 15 validation drives, comma2k19, the 45 bank drives, the nine foreign drives), every drive
from rest through the shaped washout in JAX (``env.rollout_drives``; the drives padded to
one length with their last sample, scored on their own length) under the checkpoint's deterministic policy
and under a zero action (the perception-tuned washout, as ``validate``'s ``cw_felt`` runs it): mean
perception score, mean J, f_x / f_y amplitude, drives leaving the envelope, drives the policy scores better on.

    python benchmarks/shaped_washout_eval.py runs/shaped_k/params_4915200.pkl --out runs/shaped_k/eval_4915200.json
"""

from __future__ import annotations

import argparse
import os
import pickle

import numpy as np

FOREIGN = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "foreign")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("params", help="a params_<step>.pkl of shaped_washout_apg.py")
    parser.add_argument("--foreign", default=FOREIGN, help="folder of the foreign drives (default ../shared/data/foreign)")
    parser.add_argument("--f-scale", type=float, default=3.0)
    parser.add_argument("--omega-scale", type=float, default=0.3)
    parser.add_argument("--out", default=None, help="JSON to write")
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from brax.training.agents.ppo import networks as ppo_networks

    from jaxmca import metrics, ppo
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines import tune_washout
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.reference import datasets
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.validation.validate import load_drives

    prep = ReferencePreprocessing()
    sets = {"validation": load_drives(["validation"], prep)[:-1], "comma2k19": [datasets.real_drive(prep)], "bank": load_drives(["bank"], prep),
            "foreign": load_drives([args.foreign], prep)}
    config = ppo.PPOConfig(**(ppo.PRESETS["apg"] | {"start_policy": None}))
    train_refs, _ = datasets.split_arrays(None, 0)
    env = sw.ShapedWashoutEnv(MotionCueingEnv(train_refs), tune_washout.load_tuned(tune_washout.TUNED_FELT), sw.Shaping(args.f_scale, args.omega_scale))
    make_policy = ppo_networks.make_inference_fn(ppo.networks(config, env.robot))
    with open(args.params, "rb") as f:
        params = pickle.load(f)
    policy = make_policy(params, deterministic=True)
    mcas = {"shaped": lambda obs: policy(obs.astype(jnp.float32), jax.random.PRNGKey(0))[0],
            "washout": lambda obs: jnp.zeros(obs.shape[:-1] + (6,))}
    rollouts = {name: jax.jit(lambda r, p=p: (lambda out: (out[0], out[3]))(rollout_drives(env, p, r))) for name, p in mcas.items()}
    result = {"params": args.params}
    for set_name, logs in sets.items():
        lengths = [len(log) for log in logs]
        padded = np.stack([np.concatenate([log.cues, np.repeat(log.cues[-1:], max(lengths) - len(log), axis=0)]) for log in logs])
        rows = {}
        for name, rollout in rollouts.items():
            felt, outside = (np.asarray(x) for x in rollout(jnp.asarray(padded)))
            per = [(metrics.perceived_error(log.cues, felt[i, :n]), float(metrics.objective(log.cues, felt[i, :n])),
                    metrics.amplitude_ratio(log.cues, felt[i, :n])[:2], bool(outside[i, :n].any())) for i, (log, n) in enumerate(zip(logs, lengths))]
            rows[name] = {"perception": [float(p[0]) for p in per], "J": [p[1] for p in per], "amplitude_f_xy": np.mean([p[2] for p in per], axis=0).tolist(),
                          "exits": int(sum(p[3] for p in per))}
        better = int(np.sum(np.array(rows["shaped"]["perception"]) < np.array(rows["washout"]["perception"])))
        result[set_name] = {"drives": [log.name for log in logs], "better_on_perception": better} | rows
        print(f"{set_name} ({len(logs)}): perception {np.mean(rows['washout']['perception']):.4f} -> {np.mean(rows['shaped']['perception']):.4f}, "
              f"J {np.mean(rows['washout']['J']):.3f} -> {np.mean(rows['shaped']['J']):.3f}, exits {rows['washout']['exits']} -> {rows['shaped']['exits']}, "
              f"better on {better}, f_x/f_y amplitude {np.round(rows['shaped']['amplitude_f_xy'], 2).tolist()}", flush=True)
    if args.out:
        from jaxmca.files import write_json

        write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
