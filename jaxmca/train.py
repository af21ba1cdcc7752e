"""Train the DRL motion cueing algorithm with Brax PPO.

    python -m jaxmca.train --out runs/default                  # default preset, generated references
    python -m jaxmca.train --preset smoke --out runs/smoke      # seconds
    python -m jaxmca.train --out runs/default --resume          # continue a killed run
    python -m jaxmca.train --sweep --out sweeps/default         # the reward-weight sweep (see jaxmca.sweep)

A run folder holds ``config.json`` (everything needed to rebuild the run), ``metrics.jsonl`` (one line
per evaluation: step, test J, test reward, wall time, steps/s), ``checkpoints/<step>`` (orbax, one per
evaluation), ``best.json`` (the evaluation with the lowest test J: how the paper picks its agent) and
``policy.npz``, the best checkpoint exported for ``jaxmca.deploy``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

from jaxmca import ppo
from jaxmca.cueing import RewardWeights
from jaxmca.ppo import PRESETS, PPOConfig, preset

CHECKPOINTS = "checkpoints"


def load_references(data_dir: str | None, seed: int):
    """(train (N, T, 6), test (M, T', 6)) cue arrays, pre-processed; generated in memory if no folder."""
    from jaxmca import data

    if data_dir is None:
        prep = data.ReferencePreprocessing()
        train = [prep.apply(log) for log in data.simulate_split("train", seed)]
        test = [prep.apply(log) for log in data.simulate_split("test", seed)]
    else:
        train, test = data.load_split(data_dir, "train"), data.load_split(data_dir, "test")
    stack = lambda logs: np.stack([log.cues[: min(len(x) for x in logs)] for log in logs])  # noqa: E731
    return stack(train), stack(test)


def read_reward_weights(path: str) -> RewardWeights:
    """Reward weights from a JSON file ``{"f": .., "omega": .., "r": ..}`` (the sweep writes these)."""
    try:
        with open(path) as f:
            values = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise SystemExit(f"error: {path}: cannot read reward weights: {e}") from None
    if isinstance(values, dict):
        values = values.get("reward_weights", values)
    if not isinstance(values, dict):
        raise SystemExit(f"error: {path}: expected a JSON object of reward weights, got {type(values).__name__}")
    names = {f.name for f in dataclasses.fields(RewardWeights)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise SystemExit(f"error: {path}: unknown reward weight(s) {', '.join(unknown)}; expected {', '.join(sorted(names))}")
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise SystemExit(f"error: {path}: reward weight {name!r} must be a finite number >= 0, got {value!r}")
    return RewardWeights(**{k: float(v) for k, v in values.items()})


def checkpoint_steps(run_dir: str) -> list[int]:
    folder = os.path.join(run_dir, CHECKPOINTS)
    if not os.path.isdir(folder):
        return []
    return sorted(int(n) for n in os.listdir(folder) if n.isdigit() and os.path.isdir(os.path.join(folder, n)))


def parameters_finite(params) -> bool:
    """Whether every leaf of a parameter pytree (normaliser, policy, value network) is finite."""
    import jax

    return all(bool(np.isfinite(np.asarray(leaf)).all()) for leaf in jax.tree_util.tree_leaves(params))


def run(run_dir: str, config: PPOConfig, weights: RewardWeights, seed: int = 0, data_dir: str | None = None,
        resume: bool = False, progress: bool = True, on_evaluation=None) -> dict:
    """Train (or resume) into run_dir; returns the summary also written to summary.json.

    ``on_evaluation(step, test_J)`` is called after every evaluation (the sweep reports to Optuna there;
    an exception it raises, such as ``optuna.TrialPruned``, ends the run).
    """
    import jax
    import jax.numpy as jnp
    from brax.training.agents.ppo import checkpoint as brax_checkpoint
    from tqdm import tqdm

    from jaxmca import export
    from jaxmca.env import MotionCueingEnv, objective_per_drive

    run_dir = os.path.abspath(run_dir)  # orbax wants absolute paths
    os.makedirs(run_dir, exist_ok=True)
    config_path = os.path.join(run_dir, "config.json")
    done_steps = 0
    restore = None
    if resume:
        with open(config_path) as f:
            saved = json.load(f)
        config, weights, seed, data_dir = (
            PPOConfig.from_dict(saved["ppo"]), RewardWeights(**saved["reward_weights"]), saved["seed"], saved["data_dir"]
        )
        steps = checkpoint_steps(run_dir)
        if steps:
            done_steps = steps[-1]
            restore = os.path.join(run_dir, CHECKPOINTS, f"{done_steps:012d}")
    else:
        with open(config_path, "w") as f:
            json.dump({"ppo": config.to_dict(), "reward_weights": dataclasses.asdict(weights), "seed": seed, "data_dir": data_dir}, f, indent=2)

    train_refs, test_refs = load_references(data_dir, seed)
    env = MotionCueingEnv(train_refs, reward_weights=weights, window_steps=config.window_steps)
    remaining = max(config.num_timesteps - done_steps, 1)
    bar = tqdm(total=config.num_timesteps, initial=done_steps, unit="step", disable=not progress, dynamic_ncols=True)
    clock = {"start": time.perf_counter(), "last_step": done_steps, "last_time": time.perf_counter()}
    best = {"step": None, "test_J": float("inf")}
    best_path = os.path.join(run_dir, "best.json")
    if resume and os.path.exists(best_path):
        with open(best_path) as f:
            best = json.load(f)
    ckpt_config = brax_checkpoint.network_config(env.observation_size, env.action_size, True, ppo.network_factory(config))
    compiled = {}

    def evaluate(make_policy, params):
        """Mean test J and test return of the deterministic policy over the whole test drive(s)."""
        if "rollout" not in compiled:  # make_policy is the same function at every evaluation

            def test_rollout(p, refs):
                policy = make_policy(p, deterministic=True)
                j, returns = objective_per_drive(env, lambda obs: policy(obs, jax.random.PRNGKey(0))[0], refs)
                return jnp.mean(j), jnp.mean(returns)

            compiled["rollout"] = jax.jit(test_rollout)
        test_j, test_reward = compiled["rollout"](params, jnp.asarray(test_refs))
        return float(test_j), float(test_reward)

    def policy_params_fn(step, make_policy, params):
        global_step = done_steps + int(step)
        if resume and step == 0 and restore is not None:
            return  # the restored checkpoint was evaluated and saved by the run that wrote it
        if not parameters_finite(params):  # checked here: the platform brakes on NaN actions, so test J stays finite
            raise FloatingPointError(f"training diverged: non-finite network or normaliser parameters at step {global_step}")
        test_j, test_reward = evaluate(make_policy, params)
        brax_checkpoint.save(os.path.join(run_dir, CHECKPOINTS), global_step, params, ckpt_config)
        now = time.perf_counter()
        sps = (global_step - clock["last_step"]) / max(now - clock["last_time"], 1e-9)
        clock.update(last_step=global_step, last_time=now)
        record = {"step": global_step, "test_J": test_j, "test_reward": test_reward, "wall_s": round(now - clock["start"], 2), "steps_per_s": round(sps, 1)}
        with open(os.path.join(run_dir, "metrics.jsonl"), "a") as f:
            f.write(json.dumps(record) + "\n")
        if test_j < best["test_J"]:
            best.update(step=global_step, test_J=test_j)
            with open(best_path, "w") as f:
                json.dump(best, f, indent=2)
        bar.update(global_step - bar.n)
        bar.set_postfix(sps=f"{sps:,.0f}", test_J=f"{test_j:.3f}", test_reward=f"{test_reward:.0f}", best_J=f"{best['test_J']:.3f}")
        if on_evaluation is not None:
            on_evaluation(global_step, test_j)

    def progress_fn(step, training_metrics):
        """Brax's training metrics (episode returns and reward terms), one line per evaluation."""
        keep = {k: round(float(v), 4) for k, v in training_metrics.items() if k.startswith("episode/")}
        with open(os.path.join(run_dir, "training_metrics.jsonl"), "a") as f:
            f.write(json.dumps({"step": done_steps + int(step)} | keep) + "\n")

    ppo.train(env, config, remaining, seed, progress_fn, policy_params_fn, restore_checkpoint_path=restore)
    bar.close()
    total_steps = checkpoint_steps(run_dir)[-1]
    export.export_run(run_dir, step=best["step"], out=os.path.join(run_dir, "policy.npz"))
    summary = best | {"total_steps": total_steps, "wall_s": round(time.perf_counter() - clock["start"], 2)}
    with open(os.path.join(run_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--sweep" in argv:  # the reward-weight sweep: its own options (python -m jaxmca.sweep --help)
        from jaxmca import sweep

        return sweep.main([a for a in argv if a != "--sweep"])
    parser = argparse.ArgumentParser(prog="python -m jaxmca.train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="default", choices=sorted(PRESETS))
    parser.add_argument("--steps", type=int, default=None, help="environment steps (default: the preset's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reward-weights", default=None, help="JSON file with f, omega, r (e.g. the sweep's best)")
    parser.add_argument("--data", default=None, help="a folder written by `python -m jaxmca.data generate` (default: generate in memory)")
    parser.add_argument("--out", default="runs/default", help="run folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a PPOConfig field, e.g. --set gae_lambda=0.99")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    weights = read_reward_weights(args.reward_weights) if args.reward_weights else RewardWeights()
    overrides = {} if args.steps is None else {"num_timesteps": args.steps}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--set {item!r}: expected FIELD=VALUE")
        try:
            overrides[name] = json.loads(value)
        except json.JSONDecodeError:
            parser.error(f"--set {item!r}: VALUE must be JSON (a number, true/false, null, a list or a quoted string)")
    try:
        config = preset(args.preset, **overrides)
    except (TypeError, ValueError) as e:
        parser.error(str(e))
    summary = run(args.out, config, weights, args.seed, args.data, args.resume, progress=not args.no_progress)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
