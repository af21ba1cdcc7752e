"""How well the warm start's clone drives: J on the test drive of the generated split (seed 0) of the
shipped teacher, of its clone and of zero motion, all through the training env's platform model.

    python benchmarks/warm_start_quality.py                       # 2 x 256, DART noise 0.01, 3000 updates
    python benchmarks/warm_start_quality.py --hidden 64,64 --noise 0 --updates 2000
"""

import argparse
import json
import time

import jax
import jax.numpy as jnp

from jaxmca import ppo, warm_start
from jaxmca.env import MotionCueingEnv, objective_per_drive
from jaxmca.reference.datasets import split_arrays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hidden", default="256,256")
    parser.add_argument("--noise", type=float, default=0.01)
    parser.add_argument("--updates", type=int, default=3000)
    args = parser.parse_args()
    train, test = split_arrays(None, 0)
    config = ppo.preset("robust", policy_hidden=tuple(int(n) for n in args.hidden.split(",")), warm_start="feedback_washout",
                        warm_start_updates=args.updates, warm_start_noise=args.noise)
    env = MotionCueingEnv(train, window_steps=config.window_steps, min_window_steps=config.min_window_steps)
    start = time.perf_counter()
    params, figures = warm_start.warm_start_params(env, config, seed=0, progress=True)
    network = warm_start._networks(env, config)
    policy = lambda obs: jnp.clip(warm_start._mean(network.policy_network.apply(params[0], params[1], obs), 6), -1, 1)  # noqa: E731
    clone_j, _, _ = jax.jit(lambda r: objective_per_drive(env, policy, r))(jnp.asarray(test))
    zero_j, _, _ = objective_per_drive(env, lambda obs: jnp.zeros(obs.shape[:-1] + (6,)), jnp.asarray(test))
    teacher_j = warm_start.teacher_objective(env, test)(warm_start.load_teacher())
    print(json.dumps({"hidden": args.hidden, "noise": args.noise, "updates": args.updates, "wall_s": round(time.perf_counter() - start, 1),
                      "test_J_teacher": float(teacher_j.mean()), "test_J_clone": float(clone_j.mean()), "test_J_zero_motion": float(zero_j.mean()),
                      "action_mse_after": figures["action_mse_after"], "action_variance": figures["action_variance"]}, indent=1))


if __name__ == "__main__":
    main()
