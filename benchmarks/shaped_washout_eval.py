"""Held-out scores of a shaped-washout policy file against its washout alone, every set in one go.

For each set (the 15 validation drives, comma2k19, the 45 bank drives, the nine foreign drives), every drive
from rest through the shaped washout in JAX (``env.rollout_drives``; the drives padded to one length with
their last sample, scored on their own length) under the file's network (``Policy.action``, what the deployed
``ShapedWashoutMCA`` runs) and under a zero action (its washout alone: the perception-tuned washout, as
``validate``'s ``cw_felt`` runs it; for a file that learnt its washout, ``PPOConfig.shaping_washout_rate``, the
learnt one, not its start, which ``scripts/washout_alone.py`` writes): mean perception score, mean J, f_x / f_y
amplitude, drives leaving the envelope, drives the policy scores better on, and each joint's RMS jerk (the joints' third
difference over 12 ms cubed, rad/s^3, the mean over the drives): how much the motion shakes. Faster than ``validate`` (one compiled rollout per set); its
figures are the JAX platform's, which rounding makes differ slightly from the NumPy MCA's on a feedback policy.

    python benchmarks/shaped_washout_eval.py runs/apg_shaped/policy.npz --out runs/apg_shaped/heldout.json
    python benchmarks/shaped_washout_eval.py runs/emalw_s0/policy.npz --gate-lookahead-s 0.3   # a file trained without the look-ahead, with it
"""

from __future__ import annotations

import argparse
import os

import numpy as np

FOREIGN = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "foreign")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a shaped-washout policy file (python -m jaxmca.export of an apg_shaped run)")
    parser.add_argument("--foreign", default=FOREIGN, help="folder of the foreign drives (default ../shared/data/foreign)")
    parser.add_argument("--out", default=None, help="JSON to write")
    parser.add_argument("--gate-lookahead-s", type=float, default=None,
                        help="score the file with its gate's look-ahead set to this (Shaping.gate_lookahead_s; default: the file's)")
    parser.add_argument("--copies", type=int, default=1, help="runs of each drive, all but the first with perturbed references (default 1)")
    parser.add_argument("--noise", type=float, default=1e-6, help="the perturbation's standard deviation, m/s^2 and rad/s (default 1e-6)")
    args = parser.parse_args(argv)
    if args.copies < 1:
        parser.error("--copies: expected at least 1")

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import metrics
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines.washout import WashoutParams
    from jaxmca.deploy import policy_file
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.reference import datasets
    from jaxmca.validation.validate import load_drives

    policy = policy_file.read(args.policy)
    if policy.variant != "shaped":
        parser.error(f"{args.policy}: a {policy.variant} policy, not a shaped-washout one")
    shaping = policy.shaping | ({} if args.gate_lookahead_s is None else {"gate_lookahead_s": args.gate_lookahead_s})
    prep = policy.preprocessing
    sets = {"validation": load_drives(["validation"], prep)[:-1], "comma2k19": [datasets.real_drive(prep)], "bank": load_drives(["bank"], prep),
            "foreign": load_drives([args.foreign], prep)}
    rest = np.tile(np.concatenate([[0.0, 0.0, 9.81], np.zeros(3)]), (1, 2, 1))
    env = sw.ShapedWashoutEnv(MotionCueingEnv(rest, robot=policy.robot, platform_config=policy.platform, window_steps=1),
                              WashoutParams.from_dict(policy.washout), sw.Shaping.from_dict(shaping))
    mcas = {"shaped": lambda obs: policy.action(obs, jnp), "washout": lambda obs: jnp.zeros(obs.shape[:-1] + (6,))}
    rollouts = {name: jax.jit(lambda r, p=p: (lambda out: (out[0], out[3], out[1]))(rollout_drives(env, p, r))) for name, p in mcas.items()}
    result = {"policy": args.policy, "copies": args.copies, "noise": args.noise}
    noise = np.random.default_rng(0)
    for set_name, logs in sets.items():
        lengths = [len(log) for log in logs]
        padded = np.stack([np.concatenate([log.cues, np.repeat(log.cues[-1:], max(lengths) - len(log), axis=0)]) for log in logs])
        rows = {}
        for name, rollout in rollouts.items():
            perturbed = [padded + noise.normal(0.0, args.noise, padded.shape) for _ in range(args.copies - 1)]
            felt, outside, q = (np.asarray(x) for x in rollout(jnp.asarray(np.concatenate([padded] + perturbed))))
            left_any = [any(outside[k * len(logs) + i, :n].any() for k in range(args.copies)) for i, n in enumerate(lengths)]
            felt, outside, q = felt[:len(logs)], outside[:len(logs)], q[:len(logs)]
            jerk = [np.sqrt(np.mean(np.square(np.diff(q[i, :n], 3, axis=0)), axis=0)) / policy.platform.dt_s ** 3 for i, n in enumerate(lengths)]
            per = [(metrics.perceived_error(log.cues, felt[i, :n]), float(metrics.objective(log.cues, felt[i, :n])),
                    metrics.amplitude_ratio(log.cues, felt[i, :n])[:2], bool(outside[i, :n].any())) for i, (log, n) in enumerate(zip(logs, lengths))]
            rows[name] = {"perception": [float(p[0]) for p in per], "J": [p[1] for p in per], "amplitude_f_xy": np.mean([p[2] for p in per], axis=0).tolist(),
                          "exits": int(sum(p[3] for p in per)), "exit_drives": [log.name for log, p in zip(logs, per) if p[3]],
                          "exit_drives_any_copy": [log.name for log, left in zip(logs, left_any) if left],
                          "joint_jerk_rms_rad_s3": np.mean(jerk, axis=0).tolist()}
        better = int(np.sum(np.array(rows["shaped"]["perception"]) < np.array(rows["washout"]["perception"])))
        result[set_name] = {"drives": [log.name for log in logs], "better_on_perception": better} | rows
        print(f"{set_name} ({len(logs)}): perception {np.mean(rows['washout']['perception']):.4f} -> {np.mean(rows['shaped']['perception']):.4f}, "
              f"J {np.mean(rows['washout']['J']):.3f} -> {np.mean(rows['shaped']['J']):.3f}, exits {rows['washout']['exit_drives']} -> {rows['shaped']['exit_drives']}"
              + (f" (in any of {args.copies} copies: {rows['washout']['exit_drives_any_copy']} -> {rows['shaped']['exit_drives_any_copy']})" if args.copies > 1 else "") + ", "
              f"better on {better}, f_x/f_y amplitude {np.round(rows['shaped']['amplitude_f_xy'], 2).tolist()}, "
              f"joint jerk RMS {np.round(rows['washout']['joint_jerk_rms_rad_s3'], 0).tolist()} -> {np.round(rows['shaped']['joint_jerk_rms_rad_s3'], 0).tolist()} rad/s^3", flush=True)
    if args.out:
        from jaxmca.files import write_json

        write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
