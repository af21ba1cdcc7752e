"""A training run (the library behind ``python -m jaxmca.train``): Brax PPO on the platform model, with
evaluation on the test drive, checkpoints, resume, and export of the best policy.

The run folder's layout is ``jaxmca.run_folder``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time

import numpy as np

from jaxmca import files, ppo, run_folder
from jaxmca.cueing import RewardWeights
from jaxmca.files import write_json
from jaxmca.platform import PlatformConfig
from jaxmca.ppo import PPOConfig
from jaxmca.reference import datasets
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.robot import Robot, kr500


class RewardWeightsError(ValueError):
    """A reward-weight file that cannot be used; the message names the file and the weight."""


def read_reward_weights(path: str) -> RewardWeights:
    """Reward weights from a JSON file of ``RewardWeights`` fields, e.g. ``{"f": .., "omega": .., "r": ..}``
    (the sweep writes these); fields left out keep their defaults."""
    try:
        with open(path) as f:
            values = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise RewardWeightsError(f"{path}: cannot read reward weights: {e}") from None
    if isinstance(values, dict):
        values = values.get("reward_weights", values)
    if not isinstance(values, dict):
        raise RewardWeightsError(f"{path}: expected a JSON object of reward weights, got {type(values).__name__}")
    names = {f.name for f in dataclasses.fields(RewardWeights)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise RewardWeightsError(f"{path}: unknown reward weight(s) {', '.join(unknown)}; expected {', '.join(sorted(names))}")
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
            raise RewardWeightsError(f"{path}: reward weight {name!r} must be a finite number >= 0, got {value!r}")
    return RewardWeights(**{k: float(v) for k, v in values.items()})


def parameters_finite(params) -> bool:
    """Whether every leaf of a parameter pytree (normaliser, policy, value network) is finite."""
    import jax

    return all(bool(np.isfinite(np.asarray(leaf)).all()) for leaf in jax.tree_util.tree_leaves(params))


def selection_key(scores: dict) -> tuple:
    """How checkpoints are ranked (lower is better): first the number of whole drives (test and bank)
    on which the cockpit left its envelope, then ``selection``, the figure ``PPOConfig.selection`` names
    as the mean of the test drive's and the bank's mean (``selection_J`` or ``selection_perceived_error``).
    A record from before ``selection`` ranks by ``selection_J``, one from before the bank by its test J."""
    return scores.get("envelope_exits", 0), scores.get("selection", scores.get("selection_J", scores["test_J"]))


def start_from_policy(config: PPOConfig, run_config: run_folder.RunConfig, seed: int):
    """The Brax params that ``config.start_policy`` names ('shipped': the shipped policy), for ``run_config``'s
    network, robot and platform (``export.start_params``; ``ValueError`` naming what does not match)."""
    import jax

    from jaxmca import export
    from jaxmca.deploy import policy_file
    from jaxmca.policies import SHIPPED_POLICY

    path = SHIPPED_POLICY if config.start_policy == "shipped" else config.start_policy
    try:
        policy = policy_file.read(path)
    except (OSError, policy_file.PolicyFileError) as e:
        raise ValueError(f"PPO config 'start_policy': {e}") from None
    try:
        return export.start_params(policy, config, run_config.robot, run_config.platform, jax.random.PRNGKey(seed))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def run(run_dir: str, config: PPOConfig, weights: RewardWeights, seed: int = 0, data_dir: str | None = None,
        resume: bool = False, progress: bool = True, on_evaluation=None, robot: Robot | None = None,
        platform_config: PlatformConfig | None = None, preprocessing: ReferencePreprocessing | None = None,
        provenance: dict | None = None) -> dict:
    """Train (or resume) into run_dir; returns the summary also written to summary.json.

    ``robot``, ``platform_config``, ``preprocessing``: the platform and the reference pre-processing
    (defaults: ``kr500()``, ``PlatformConfig()``, ``ReferencePreprocessing()``), recorded in the run's
    config so that export rebuilds the same MCA. With ``resume`` everything comes from the run's config.
    ``on_evaluation(step, selection)`` is called after every evaluation (the sweep reports to Optuna there;
    an exception it raises, such as ``optuna.TrialPruned``, ends the run). ``provenance`` (the command, the
    preset) goes into the run's provenance.json with the git revision, the date and the machine.
    """
    import jax
    import jax.numpy as jnp
    from brax.training.agents.ppo import checkpoint as brax_checkpoint
    from tqdm import tqdm

    from jaxmca import export
    from jaxmca.env import MotionCueingEnv, drive_scores, objective_per_drive

    run_dir = os.path.abspath(run_dir)  # orbax wants absolute paths
    os.makedirs(run_dir, exist_ok=True)
    done_steps = 0
    restore = None
    if resume:
        run_config = run_folder.read_config(run_dir)
        steps = run_folder.checkpoint_steps(run_dir)
        if steps:
            done_steps = steps[-1]
            restore = run_folder.checkpoint_path(run_dir, done_steps)
    else:
        run_config = run_folder.RunConfig(
            config, weights, seed, data_dir, kr500() if robot is None else robot,
            PlatformConfig() if platform_config is None else platform_config,
            ReferencePreprocessing() if preprocessing is None else preprocessing,
        )
        run_folder.write_config(run_dir, run_config)
        write_json(os.path.join(run_dir, run_folder.PROVENANCE), (provenance or {}) | files.provenance())
    config, seed = run_config.ppo, run_config.seed
    if config.float64_platform:
        jax.config.update("jax_enable_x64", True)  # before any array of this run is made

    train_refs, test_refs = datasets.split_arrays(run_config.data_dir, seed, run_config.preprocessing)
    env = MotionCueingEnv(train_refs, robot=run_config.robot, platform_config=run_config.platform,
                          reward_weights=run_config.reward_weights, window_steps=config.window_steps,
                          min_window_steps=config.min_window_steps, perturbed_start_fraction=config.perturbed_start_fraction)
    policy_env = env  # where the policy acts: ``env``, for a residual policy ``env.with_base(teacher)`` (below), or the shaped washout
    if config.shaped_washout is not None:
        from jaxmca import shaped_washout

        policy_env = shaped_washout.ShapedWashoutEnv(env, *shaped_washout.run_parts(run_dir, config), washout_rate=config.shaping_washout_rate)
    remaining = max(config.num_timesteps - done_steps, 1)
    bar = tqdm(total=config.num_timesteps, initial=done_steps, unit="step", disable=not progress, dynamic_ncols=True)
    # A resumed run's clock goes on from its last checkpoint's evaluation (the killed run's time after it is not counted).
    earlier_s = max((r["wall_s"] for r in run_folder.read_records(run_dir, run_folder.METRICS) if r["step"] <= done_steps), default=0.0)
    clock = {"start": time.perf_counter() - (earlier_s if restore is not None else 0.0), "last_step": done_steps, "last_time": time.perf_counter()}
    bank_refs = datasets.bank_array(run_config.data_dir, seed, run_config.preprocessing, config.bank_every) if config.bank_every else None
    nothing_yet = {"step": None, "test_J": float("inf"), "selection_J": float("inf"), "selection": float("inf"), "envelope_exits": float("inf")}  # ranks last
    best = (run_folder.read_best(run_dir) if resume else None) or nothing_yet
    ckpt_config = brax_checkpoint.network_config(policy_env.observation_size, env.action_size, True, ppo.network_factory(config, env.robot))
    compiled = {}

    def evaluate(make_policy, params) -> dict:
        """The deterministic policy over whole drives: the test drive(s) and the bank (``selection_key``)."""
        if "scores" not in compiled:  # make_policy is the same function at every evaluation

            def scores(p, refs):
                policy = make_policy(p, deterministic=True)
                return drive_scores(policy_env.for_policy(p[1]), lambda obs: policy(obs, jax.random.PRNGKey(0))[0], refs)

            compiled["scores"] = jax.jit(scores)
            if bank_refs is not None:
                zero = lambda obs: jnp.zeros(obs.shape[:-1] + (env.action_size,))  # noqa: E731
                compiled["bank_zero_J"] = np.asarray(jax.jit(lambda r: objective_per_drive(env, zero, r)[0])(jnp.asarray(bank_refs)))
        test = {k: np.asarray(v) for k, v in compiled["scores"](params, jnp.asarray(test_refs)).items()}
        record = {"test_J": float(test["J"].mean()), "test_reward": float(test["returns"].mean()), "test_perceived_error": float(test["perceived_error"].mean())}
        exits, selection_j, selection_felt = int(test["exits"].sum()), [record["test_J"]], [record["test_perceived_error"]]
        if bank_refs is not None:
            bank = {k: np.asarray(v) for k, v in compiled["scores"](params, jnp.asarray(bank_refs)).items()}
            record |= {"bank_J": float(bank["J"].mean()), "bank_worst_ratio": float(np.max(bank["J"] / compiled["bank_zero_J"])),
                       "bank_beats_zero": int(np.sum(bank["J"] < compiled["bank_zero_J"])), "bank_drives": len(bank["J"]),
                       "bank_perceived_error": float(bank["perceived_error"].mean())}
            exits += int(bank["exits"].sum())
            selection_j.append(record["bank_J"])
            selection_felt.append(record["bank_perceived_error"])
        record |= {"selection_J": float(np.mean(selection_j)), "selection_perceived_error": float(np.mean(selection_felt))}
        return record | {"selection": record["selection_J" if config.selection == "J" else "selection_perceived_error"], "envelope_exits": exits}

    def policy_params_fn(step, make_policy, params):
        global_step = done_steps + int(step)
        if resume and step == 0 and restore is not None:
            return  # the restored checkpoint was evaluated and saved by the run that wrote it
        if not parameters_finite(params):  # checked here: the platform brakes on NaN actions, so test J stays finite
            raise FloatingPointError(f"training diverged: non-finite network or normaliser parameters at step {global_step}")
        scores = evaluate(make_policy, params)
        brax_checkpoint.save(os.path.join(run_dir, run_folder.CHECKPOINTS), global_step, params, ckpt_config)
        now = time.perf_counter()
        sps = (global_step - clock["last_step"]) / max(now - clock["last_time"], 1e-9)
        clock.update(last_step=global_step, last_time=now)
        record = {"step": global_step} | scores | {"wall_s": round(now - clock["start"], 2), "steps_per_s": round(sps, 1)}
        run_folder.append_record(run_dir, run_folder.METRICS, record)
        if selection_key(scores) < selection_key(best):
            best.clear()
            best.update({"step": global_step} | scores | {"wall_s": record["wall_s"]})
            run_folder.write_best(run_dir, best)
        bar.update(global_step - bar.n)
        bar.set_postfix(sps=f"{sps:,.0f}", test_J=f"{scores['test_J']:.3f}", selection=f"{scores['selection']:.3f}",
                        exits=scores["envelope_exits"], best=f"{selection_key(best)[1]:.3f}")
        if on_evaluation is not None:
            on_evaluation(global_step, scores["selection"])

    def progress_fn(step, training_metrics):
        """Brax's training metrics (episode returns and reward terms; PPO's losses, KL, learning rate), one line per evaluation."""
        keep = {k: float(f"{float(v):.6g}") for k, v in training_metrics.items() if k.startswith(("episode/", "training/"))}
        run_folder.append_record(run_dir, run_folder.TRAINING_METRICS, {"step": done_steps + int(step)} | keep)

    restore_params, imitation_target = None, None
    if config.warm_start == "nmpc":  # no teacher in JAX: the clone is the start, PPO has no imitation term
        from jaxmca.imitation import nmpc_expert

        if restore is None:
            restore_params, figures = nmpc_expert.warm_start_params(env, config, seed, progress,
                                                                     demonstrations_path=os.path.join(run_dir, run_folder.DEMONSTRATIONS))
            write_json(os.path.join(run_dir, run_folder.WARM_START), figures)
    elif config.warm_start is not None:
        from jaxmca import warm_start

        teacher_params = warm_start.run_teacher(run_dir) if resume else warm_start.load_teacher(warm_start.TEACHER_FILES[config.warm_start])
        teacher = warm_start.teacher_from_observation(env, teacher_params)
        imitation_target = teacher
        if restore is None and config.algo == "apg" and config.residual:  # APG's zero residual is the teacher: no clone
            write_json(os.path.join(run_dir, run_folder.WARM_START), {"teacher_params": teacher_params.to_dict(), "residual": True, "clone": None})
        elif restore is None:
            restore_params, figures = warm_start.warm_start_params(env, config, seed, progress, teacher_params)
            write_json(os.path.join(run_dir, run_folder.WARM_START), figures)
        if config.residual:  # the policy is the residual on the teacher: its target is zero
            policy_env = env.with_base(teacher)
            imitation_target = lambda obs: jnp.zeros(obs.shape[:-1] + (env.action_size,), obs.dtype)  # noqa: E731
    if config.start_policy is not None and restore is None:
        restore_params = start_from_policy(config, run_config, seed)
    if config.algo == "apg":
        from jaxmca import apg

        if restore is not None:  # APG resumes from the checkpoint's networks (its optimiser starts afresh)
            restore_params = brax_checkpoint.load(restore)
        apg.train(policy_env, config, remaining, seed, progress_fn, policy_params_fn, restore_params=restore_params)
    else:
        ppo.train(policy_env, config, remaining, seed, progress_fn, policy_params_fn, restore_checkpoint_path=restore, restore_params=restore_params,
                  teacher=imitation_target)
    bar.close()
    total_steps = run_folder.checkpoint_steps(run_dir)[-1]
    export.export_run(run_dir, step=best["step"], out=os.path.join(run_dir, run_folder.POLICY))
    summary = best | {"wall_s_best": best.get("wall_s"), "total_steps": total_steps, "wall_s": round(time.perf_counter() - clock["start"], 2)}
    write_json(os.path.join(run_dir, run_folder.SUMMARY), summary)
    return summary
