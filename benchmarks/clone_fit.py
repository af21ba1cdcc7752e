"""How well a clone fits the NMPC's labels, on the windows it was fitted on and on windows it never saw.

    python benchmarks/clone_fit.py runs/nmpc_demos                       # the run's fit (each entry in units of its std)
    python benchmarks/clone_fit.py runs/nmpc_demos --weighting window    # every window counting alike
    python benchmarks/clone_fit.py runs/nmpc_demos --updates 800 --out runs/clone_fit_800.json

Reads the labelled windows an NMPC warm start saved (``RUN/demonstrations.npz``: each window and its
mirror image) and the run's config; holds out ``--held-out`` windows (with their mirror images), fits a
clone on the rest exactly as the warm start does (``warm_start.clone``, the run's network and settings,
``--updates`` of them), and prints per window the labels' std and the share of their variance the clone
explains (R^2, mean over the six entries, and pooled), fitted and held out apart. Offline: no NMPC solve.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform as pyplatform
import time

import numpy as np


def r_squared(predicted: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """(mean over the entries of 1 - MSE / variance, pooled 1 - MSE / mean variance) of (T, 6) arrays."""
    mse, variance = np.mean((predicted - labels) ** 2, axis=0), np.var(labels, axis=0)
    return float(np.mean(1.0 - mse / np.maximum(variance, 1e-12))), float(1.0 - mse.mean() / max(variance.mean(), 1e-12))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", help="a run folder with demonstrations.npz (an NMPC warm start)")
    parser.add_argument("--weighting", choices=("entry", "window"), default="entry",
                        help="entry: the warm start's loss; window: besides, each window's entries in units of their std there")
    parser.add_argument("--updates", type=int, default=None, help="cloning updates (default: the run's warm_start_updates)")
    parser.add_argument("--held-out", default="3,10,17,24", help="windows left out of the fit (drive indices)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)  # as the training run's float64 platform: the normaliser's dtype
    import jax.numpy as jnp

    from jaxmca import ppo, run_folder, warm_start
    from jaxmca.warm_start import Demonstrations

    run_config = run_folder.read_config(args.run)
    config = run_config.ppo if args.updates is None else dataclasses.replace(run_config.ppo, warm_start_updates=args.updates)
    data = np.load(os.path.join(args.run, run_folder.DEMONSTRATIONS))
    first = data["set"] == 0
    windows = int(first.sum())
    held_out = sorted({int(i) for i in args.held_out.split(",") if i})
    fitted = [i for i in range(windows) if i not in held_out]
    rows_of = lambda ids: np.concatenate([np.flatnonzero(first)[ids], np.flatnonzero(data["set"] == 1)[ids]])  # noqa: E731
    train = rows_of(fitted)
    demos = Demonstrations(data["observations"][train], data["actions"][train], data["rewards"][train], data["felt"][train])
    weights = warm_start.window_weights(demos.actions) if args.weighting == "window" else None

    class Shape:  # what clone reads of an env
        observation_size, action_size, robot = data["observations"].shape[-1], data["actions"].shape[-1], run_config.robot

    t0 = time.perf_counter()
    params, figures = warm_start.clone(Shape, config, demos, args.seed, progress=True, weights=weights)
    network = ppo.networks(config, run_config.robot)
    apply = jax.jit(lambda obs: warm_start._mean(network.policy_network.apply(params[0], params[1], obs), Shape.action_size))
    rows = []
    for i in range(windows):
        index = np.flatnonzero(first)[i]
        labels = data["actions"][index]
        mean_r2, pooled_r2 = r_squared(np.asarray(apply(jnp.asarray(data["observations"][index], jnp.float32))), labels)
        rows.append({"window": i, "held_out": i in held_out, "label_std": float(labels.std(axis=0).mean()), "r2_mean": mean_r2, "r2_pooled": pooled_r2})
    summary = {part: {"windows": len(chosen), "r2_mean": float(np.mean([r["r2_mean"] for r in chosen])),
                      "r2_pooled": float(np.mean([r["r2_pooled"] for r in chosen])),
                      "r2_mean_of_the_faintest_half": float(np.mean([r["r2_mean"] for r in sorted(chosen, key=lambda r: r["label_std"])[: max(len(chosen) // 2, 1)]]))}
               for part, chosen in (("fitted", [r for r in rows if not r["held_out"]]), ("held_out", [r for r in rows if r["held_out"]]))}
    record = {"date": datetime.date.today().isoformat(), "machine": f"{pyplatform.machine()}, {os.cpu_count()} cores", "run": args.run,
              "weighting": args.weighting, "updates": config.warm_start_updates, "held_out": held_out, "fit_s": round(time.perf_counter() - t0, 1),
              "fit_mse_over_variance": figures["action_mse_after"] / figures["action_variance"], "summary": summary, "windows": rows}
    print("| window | part | label std | R^2 (mean of entries) | R^2 (pooled) |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window']} | {'held out' if r['held_out'] else 'fitted'} | {r['label_std']:.4f} | {r['r2_mean']:.3f} | {r['r2_pooled']:.3f} |")
    print(json.dumps({k: record[k] for k in ("date", "machine", "weighting", "updates", "fit_s", "summary")}, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
