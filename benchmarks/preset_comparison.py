"""Compare PPO settings on this machine: training return and test J against wall time.

    python benchmarks/preset_comparison.py [--steps 4000000]

Each candidate trains from scratch (`jaxmca.training.run`, generated references, seed 0) into a temporary
folder; the table lists, per candidate, the wall time, the mean training-episode return per step at the
start and at the end (Brax's episode metrics, stochastic policy), and the best test J of the
deterministic policy over the 5-minute test drive.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from jaxmca.cueing import RewardWeights
from jaxmca.ppo import preset

CANDIDATES = {
    "large batches (1024 envs, 65,536 transitions per update)": dict(
        num_envs=1024, batch_size=256, unroll_length=32, num_minibatches=8, init_noise_std=0.1
    ),
    "small batches (256 envs, 8,192 transitions per update)": dict(
        num_envs=256, batch_size=64, unroll_length=16, num_minibatches=8, init_noise_std=0.1
    ),
}


def per_step_returns(run_dir):
    rows = [json.loads(line) for line in open(os.path.join(run_dir, "training_metrics.jsonl"))]
    rows = [r for r in rows if "episode/sum_reward" in r and r.get("episode/length")]
    returns = [r["episode/sum_reward"] / r["episode/length"] for r in rows]
    k = max(1, len(returns) // 10)
    return sum(returns[:k]) / k, sum(returns[-k:]) / k


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=4_000_000)
    args = parser.parse_args()
    from jaxmca import training

    print("| candidate | wall (s) | return/step, first 10 % | return/step, last 10 % | best test J |\n|---|---|---|---|---|")
    for name, overrides in CANDIDATES.items():
        with tempfile.TemporaryDirectory() as tmp:
            config = preset("default", num_timesteps=args.steps, num_evals=8, **overrides)
            start = time.perf_counter()
            summary = training.run(os.path.join(tmp, "run"), config, RewardWeights(), progress=False)
            wall = time.perf_counter() - start
            first, last = per_step_returns(os.path.join(tmp, "run"))
        print(f"| {name} | {wall:.0f} | {first:.2f} | {last:.2f} | {summary['test_J']:.2f} |")


if __name__ == "__main__":
    main()
