"""Export a training run's policy to one ``.npz`` for ``jaxmca.deploy.NumpyMCA``.

    python -m jaxmca.export runs/default --out policy.npz            # the best checkpoint by test J
    python -m jaxmca.export runs/default --step 2000000 --out p.npz   # a given checkpoint
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from jaxmca import cueing
from jaxmca.deploy import FORMAT, LIMIT_FIELDS, PLATFORM_FIELDS, ROBOT_FIELDS
from jaxmca.files import atomic_path
from jaxmca.platform import PlatformConfig
from jaxmca.robot import kr500


def policy_layers(policy_params, distribution: str):
    """The policy's dense layers in order, as (kernel, bias); the activation follows all but the last.

    'normal' (Brax ``PolicyModuleWithStd``): ``MLP_0`` (activated to the end) then ``Dense_0``, the mean;
    'tanh_normal' (Brax ``MLP``): ``hidden_0..n``, the last giving (loc, scale) of the squashed Gaussian.
    """
    p = policy_params["params"]
    by_index = lambda layers: [layers[k] for k in sorted(layers, key=lambda k: int(k.split("_")[-1]))]  # noqa: E731
    layers = by_index(p["MLP_0"]) + [p["Dense_0"]] if distribution == "normal" else by_index(p)
    return [(np.asarray(layer["kernel"], np.float64), np.asarray(layer["bias"], np.float64)) for layer in layers]


def policy_arrays(params, activation: str, distribution: str, robot=None, config=None, metadata=None) -> dict:
    """The npz entries for Brax PPO params (normaliser, policy, value)."""
    robot = kr500() if robot is None else robot
    config = PlatformConfig() if config is None else config
    normalizer = params[0]
    layers = policy_layers(params[1], distribution)
    out = {
        "format": np.array(FORMAT),
        "layout_version": np.array(cueing.OBSERVATION_LAYOUT_VERSION),
        "activation": np.array(activation),
        "output": np.array("tanh" if distribution == "tanh_normal" else "mean"),
        "policy_layers": np.array(len(layers)),
        "obs_mean": np.asarray(normalizer.mean, dtype=np.float64),
        "obs_std": np.asarray(normalizer.std, dtype=np.float64),
        "robot/name": np.array(robot.name),
        "metadata": np.array(json.dumps(metadata or {})),
    }
    for i, (kernel, bias) in enumerate(layers):
        out[f"policy/W{i}"], out[f"policy/b{i}"] = kernel, bias
    out |= {f"robot/{k}": np.asarray(getattr(robot, k)) for k in ROBOT_FIELDS}
    out |= {f"robot/limits/{k}": np.asarray(getattr(robot.limits, k)) for k in LIMIT_FIELDS}
    out |= {f"platform/{k}": np.asarray(getattr(config, k)) for k in PLATFORM_FIELDS}
    return out


def write_npz(path, arrays: dict) -> None:
    """Atomic write: the file appears whole or not at all."""
    with atomic_path(path, ".npz") as tmp:
        np.savez(tmp, **arrays)


def export_run(run_dir, step=None, out=None) -> str:
    """Export checkpoint ``step`` of a run (default: its best by test J) to ``out`` (default run/policy.npz)."""
    from brax.training.agents.ppo import checkpoint as brax_checkpoint

    from jaxmca.train import CHECKPOINTS, checkpoint_steps

    run_dir = os.path.abspath(run_dir)  # orbax wants absolute paths
    config_path = os.path.join(run_dir, "config.json")
    try:
        with open(config_path) as f:
            config = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise SystemExit(f"error: {config_path}: not a training run's config ({type(e).__name__}: {e})") from None
    steps = checkpoint_steps(run_dir)
    if not steps:
        raise SystemExit(f"error: {run_dir}: no checkpoints")
    if step is None:
        best_path = os.path.join(run_dir, "best.json")
        if os.path.exists(best_path):
            with open(best_path) as f:
                step = json.load(f)["step"]
        else:
            step = steps[-1]
    if step not in steps:
        raise SystemExit(f"error: {run_dir}: no checkpoint at step {step} (have {', '.join(map(str, steps))})")
    params = brax_checkpoint.load(os.path.join(run_dir, CHECKPOINTS, f"{step:012d}"))
    metadata = {"run_dir": os.path.abspath(run_dir), "step": step, "training": config}
    out = os.path.join(run_dir, "policy.npz") if out is None else out
    arrays = policy_arrays(params, config["ppo"]["activation"], config["ppo"]["distribution"], metadata=metadata)
    arrays |= {f"reward/{k}": np.asarray(v) for k, v in config["reward_weights"].items()}
    write_npz(out, arrays)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--step", type=int, default=None, help="checkpoint step (default: the best by test J)")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    print(export_run(args.run_dir, args.step, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
