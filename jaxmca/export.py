"""Export a training run's policy to one ``.npz`` for ``jaxmca.deploy.NumpyMCA``.

    python -m jaxmca.export runs/default --out policy.npz            # the best checkpoint (model selection: best.json)
    python -m jaxmca.export runs/default --step 2000000 --out p.npz   # a given checkpoint
    python -m jaxmca.export runs/d2 --out policies/kr500.npz --provenance policies/kr500.json  # ship it
    python -m jaxmca.export --policy old.npz --out new.npz             # add the compiled step to a policy file

Every exported file carries the C source of its step (``jaxmca.deploy.compiled``), generated here from the
array code the NumPy step runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from jaxmca import ppo, run_folder, tools
from jaxmca.deploy import policy_file
from jaxmca.files import write_json


def policy_layers(policy_params, distribution: str):
    """The policy's dense layers in order, as (kernel, bias); the activation follows all but the last.

    'normal' (Brax ``PolicyModuleWithStd``): ``MLP_0`` (activated to the end) then ``Dense_0``, the mean;
    'tanh_normal' (Brax ``MLP``): ``hidden_0..n``, the last giving (loc, scale) of the squashed Gaussian.
    """
    p = policy_params["params"]
    by_index = lambda layers: [layers[k] for k in sorted(layers, key=lambda k: int(k.split("_")[-1]))]  # noqa: E731
    layers = by_index(p["MLP_0"]) + [p["Dense_0"]] if distribution == "normal" else by_index(p)
    return [(np.asarray(layer["kernel"], np.float64), np.asarray(layer["bias"], np.float64)) for layer in layers]


def start_params(policy: policy_file.Policy, config: ppo.PPOConfig, robot, platform_config, key):
    """Brax PPO params (normaliser, policy, value) whose policy is ``policy``'s network (``PPOConfig.start_policy``):
    its layers, its observation mean and std (a normaliser that its count keeps where it is), for 'normal' the
    log-std of ``config.init_noise_std``; the value network fresh. ``ValueError`` naming the field that does not match
    (the network built by ``config``, the robot or the platform)."""
    import jax
    import jax.numpy as jnp
    from brax.training.types import UInt64

    mirror = ppo.mirror_signs(robot) if config.mirror_symmetric else None
    checks = {"activation": (policy.activation, config.activation), "output": (policy.output, "tanh" if config.distribution == "tanh_normal" else "mean"),
              "layer sizes": ([k.shape[1] for k, _ in policy.layers[:-1]], list(config.policy_hidden)),
              "mirror_symmetric": (policy.mirror is not None, mirror is not None), "robot": (policy.robot.to_dict(), robot.to_dict()),
              "platform": (policy.platform.to_dict(), platform_config.to_dict())}
    for name, (have, want) in checks.items():
        if have != want:
            raise ValueError(f"PPO config 'start_policy': the policy's {name} {have!r} does not match the run's {want!r}")
    if mirror is not None and not all(np.array_equal(a, b) for a, b in zip(policy.mirror, mirror)):
        raise ValueError("PPO config 'start_policy': the policy's mirror signs are not the run robot's")
    fresh_normalizer, fresh, value = ppo.fresh_params(config, robot, key)
    kernels = [{"kernel": jnp.asarray(k, jnp.float32), "bias": jnp.asarray(b, jnp.float32)} for k, b in policy.layers]
    if config.distribution == "normal":  # the file's layers, then the exploration std of config.init_noise_std
        layers = {"MLP_0": {f"hidden_{i}": layer for i, layer in enumerate(kernels[:-1])}, "Dense_0": kernels[-1],
                  "std_logparam": fresh["params"]["std_logparam"]}
    else:  # 'tanh_normal': the file keeps the whole last layer, (loc, scale)
        layers = {f"hidden_{i}": layer for i, layer in enumerate(kernels)}
    count = 2**40  # observations the statistics stand for: a later update (PPO's) barely moves them
    variance = np.maximum(policy.obs_std**2 - config.obs_std_eps, 0.0)  # the normaliser's std is sqrt(variance + std_eps)
    real = jnp.asarray(0.0).dtype  # as Brax's update makes them: float64 under jax_enable_x64 (float64_platform)
    normalizer = fresh_normalizer.replace(
        mean=jnp.asarray(policy.obs_mean, real), std=jnp.asarray(policy.obs_std, real),
        summed_variance=jnp.asarray(variance * count, real), count=UInt64(hi=count >> 32, lo=count & 0xFFFFFFFF))
    return normalizer, jax.tree_util.tree_map(jnp.asarray, {"params": layers}), value


def network_policy(params, config: ppo.PPOConfig, robot, platform_config, **fields) -> policy_file.Policy:
    """The deployable policy of Brax PPO params (normaliser, policy, value) of a network built by ``config``
    for ``robot`` and ``platform_config``; ``fields``: the policy file's other fields (metadata, base, ...)."""
    normalizer = params[0]
    return policy_file.Policy(
        layers=policy_layers(params[1], config.distribution),
        activation=config.activation,
        output="tanh" if config.distribution == "tanh_normal" else "mean",
        obs_mean=np.asarray(normalizer.mean, dtype=np.float64),
        obs_std=np.asarray(normalizer.std, dtype=np.float64),
        robot=robot,
        platform=platform_config,
        mirror=ppo.mirror_signs(robot, perceived=config.observe_perceived) if config.mirror_symmetric else None,
        **fields,
    )


def policy_from_params(params, run_config: run_folder.RunConfig, metadata: dict, base=None, shaped=None) -> policy_file.Policy:
    """The deployable policy of Brax PPO params (normaliser, policy, value) trained with ``run_config``;
    ``base``: a residual policy's ``FeedbackWashoutParams`` (None: not one); ``shaped``: a shaped-washout
    policy's (WashoutParams, Shaping) (``shaped_washout.run_parts``; None: not one)."""
    if run_config.ppo.residual != (base is not None):
        raise ValueError(f"a {'residual' if run_config.ppo.residual else 'pure'} policy's export needs {'its base' if run_config.ppo.residual else 'no base'}")
    if (run_config.ppo.shaped_washout is not None) != (shaped is not None):
        raise ValueError("a shaped-washout policy's export needs its washout and shaping, and only it")
    if shaped is not None:  # the washout the run started from, or the one this checkpoint learnt
        from jaxmca import shaped_washout

        learnt = shaped_washout.learned_washout(shaped[0], params[1], run_config.ppo.shaping_washout_rate)
        if learnt != shaped[0]:  # where the network's training started (``shaped_mca.washout_alone``)
            metadata = metadata | {"washout_start": shaped[0].to_dict()}
        shaped = (learnt, shaped[1])
    washout, shaping = (None, None) if shaped is None else (shaped[0].to_dict(), shaped[1].to_dict())
    return network_policy(params, run_config.ppo, run_config.robot, run_config.platform, preprocessing=run_config.preprocessing,
                          reward_weights=dataclasses.asdict(run_config.reward_weights), metadata=metadata, base=base, washout=washout,
                          shaping=shaping)


def checkpoint_step(run_dir, step=None) -> int:
    """``step`` if the run has that checkpoint, else (None) its best by ``training.selection_key`` or its
    last; ``RunFolderError`` naming the run if it has no such checkpoint."""
    steps = run_folder.checkpoint_steps(run_dir)
    if not steps:
        raise run_folder.RunFolderError(f"{run_dir}: no checkpoints")
    if step is None:
        best = run_folder.read_best(run_dir)
        step = best["step"] if best else steps[-1]
    if step not in steps:
        raise run_folder.RunFolderError(f"{run_dir}: no checkpoint at step {step} (have {', '.join(map(str, steps))})")
    return step


def export_run(run_dir, step=None, out=None) -> str:
    """Export checkpoint ``step`` of a run (default: its best, ``checkpoint_step``) to ``out`` (default
    run/policy.npz), with its compiled step; ``RunFolderError`` naming the run if it has no such checkpoint
    or no usable config."""
    from brax.training.agents.ppo import checkpoint as brax_checkpoint

    run_dir = os.path.abspath(run_dir)  # orbax wants absolute paths
    run_config = run_folder.read_config(run_dir)
    step = checkpoint_step(run_dir, step)
    params = brax_checkpoint.load(run_folder.checkpoint_path(run_dir, step))
    metadata = {"run_dir": run_dir, "step": step, "training": run_config.to_dict()}
    out = os.path.join(run_dir, run_folder.POLICY) if out is None else out
    base = None
    if run_config.ppo.residual:
        from jaxmca import warm_start

        try:
            base = warm_start.run_teacher(run_dir)
        except ValueError as e:
            raise run_folder.RunFolderError(str(e)) from None
    shaped = None
    if run_config.ppo.shaped_washout is not None:
        from jaxmca import shaped_washout

        try:
            shaped = shaped_washout.run_parts(run_dir)
        except ValueError as e:
            raise run_folder.RunFolderError(str(e)) from None
    policy = policy_from_params(params, run_config, metadata, base, shaped)
    policy_file.write(out, policy if shaped is not None else with_compiled_step(policy))
    return out


def with_compiled_step(policy: policy_file.Policy) -> policy_file.Policy:
    """``policy`` with the C source of its step and what that bakes in (``compiled.generate``)."""
    from jaxmca.deploy import compiled

    if policy.washout is not None:
        raise policy_file.PolicyFileError("a shaped-washout policy has no compiled step (its MCA runs the NumPy step)")
    source, settings = compiled.generate(policy)
    return dataclasses.replace(policy, compiled_source=source, compiled_settings=settings)


def provenance_record(run_dir, step: int) -> dict:
    """Where checkpoint ``step`` of a run came from, from the run folder alone: how the run was started
    (``run_folder.PROVENANCE``), its seed, the checkpoint's evaluation (``selection``) and the wall time to
    it, the run's total steps and time, the warm start's figures, the reward weights and the PPO config."""
    run_config = run_folder.read_config(run_dir)
    evaluations = [r for r in run_folder.read_records(run_dir, run_folder.METRICS) if r.get("step") == step]
    summary = run_folder.read_json(run_dir, run_folder.SUMMARY) or {}
    record = (run_folder.read_json(run_dir, run_folder.PROVENANCE) or {}) | {"seed": run_config.seed, "step": step}
    if evaluations:
        selection = {k: v for k, v in evaluations[-1].items() if k not in ("step", "wall_s", "steps_per_s")}
        record |= {"selection": selection, "wall_s_to_step": evaluations[-1].get("wall_s")}
    record |= {"total_steps": summary.get("total_steps"), "wall_s_total": summary.get("wall_s"),
               "warm_start": run_folder.read_json(run_dir, run_folder.WARM_START),
               "reward_weights": dataclasses.asdict(run_config.reward_weights), "ppo": run_config.ppo.to_dict()}
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.export"))
    parser.add_argument("run_dir", nargs="?", help="the training run (or --policy)")
    parser.add_argument("--policy", default=None, help="instead of a run: a policy file to write again with its compiled step")
    parser.add_argument("--step", type=int, default=None, help="checkpoint step (default: the run's best)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--provenance", default=None, help="also write where the checkpoint came from, as JSON")
    args = parser.parse_args(argv)
    if (args.run_dir is None) == (args.policy is None):
        parser.error("give a run folder or --policy, not both")
    if args.policy is not None:
        try:
            policy_file.write(args.out, with_compiled_step(policy_file.read(args.policy)))
        except policy_file.PolicyFileError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(args.out)
        return 0
    try:
        out = export_run(args.run_dir, args.step, args.out)
        if args.provenance:
            write_json(args.provenance, provenance_record(args.run_dir, checkpoint_step(args.run_dir, args.step)))
        print(out)
    except run_folder.RunFolderError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
