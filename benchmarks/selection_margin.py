"""Does a checkpoint's smallest envelope margin on the selection drives foretell its exits on held-out drives?

For every checkpoint of each shaped-washout run: the JAX rollout (as ``benchmarks/shaped_washout_eval.py``, under the checkpoint's network and learnt washout) on the
drives model selection scores (the run's test drives and every ``bank_every``-th bank drive,
``training.train``'s ``evaluate``) and on the held-out sets (the 15 validation drives, the 45 bank drives, the nine
foreign drives); per drive the smallest relative envelope margin over the drive (``envelope.margin``: 1 at neutral,
0 on the edge, negative outside). Then, for each required margin, the checkpoint model selection would keep if
a checkpoint whose smallest margin on the selection drives falls below it counted as leaving the envelope
(``training.selection_key`` ranks exits first): its selection score, held-out perception and held-out exits.

    python benchmarks/selection_margin.py runs/gtp3_s1 runs/gtp3_s2 --margins 0,0.05,0.1,0.15
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os

import numpy as np

FOREIGN = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "foreign")


def _padded(cue_list):
    """Drives (T_i, 6) padded with their last sample to one length (N, T, 6), and their lengths."""
    lengths = [len(c) for c in cue_list]
    return np.stack([np.concatenate([c, np.repeat(c[-1:], max(lengths) - len(c), axis=0)]) for c in cue_list]), lengths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="shaped-washout run folders (python -m jaxmca.train --preset apg_shaped)")
    parser.add_argument("--margins", default="0,0.05,0.1,0.15,0.2", help="required smallest margins on the selection drives, comma-separated")
    parser.add_argument("--foreign", default=FOREIGN, help="folder of the foreign drives (default ../shared/data/foreign)")
    parser.add_argument("--out", default=None, help="JSON to write (every checkpoint's figures)")
    args = parser.parse_args(argv)
    try:
        required = [float(m) for m in args.margins.split(",")]
    except ValueError:
        parser.error(f"--margins: expected comma-separated numbers, got {args.margins!r}")

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from brax.training.agents.ppo import checkpoint as brax_checkpoint
    from tqdm import tqdm

    from jaxmca import envelope, export, kinematics, metrics, run_folder
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines.washout import WashoutParams
    from jaxmca.baselines.washout import coefficients as washout_coefficients
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.reference import datasets
    from jaxmca.validation.validate import load_drives

    results = {}
    for run_dir in args.runs:
        run_dir = os.path.abspath(run_dir)
        run_config = run_folder.read_config(run_dir)
        config, prep = run_config.ppo, run_config.preprocessing
        if config.shaped_washout is None:
            parser.error(f"{run_dir}: not a shaped-washout run")
        shaped = sw.run_parts(run_dir)
        _, test_refs = datasets.split_arrays(run_config.data_dir, run_config.seed, prep)
        selection = list(np.asarray(test_refs))
        if config.bank_every:
            selection += list(datasets.bank_array(run_config.data_dir, run_config.seed, prep, config.bank_every))
        held = {"validation": [log.cues for log in load_drives(["validation"], prep)[:-1]], "bank": [log.cues for log in load_drives(["bank"], prep)],
                "foreign": [log.cues for log in load_drives([args.foreign], prep)]}
        sets = {"selection": selection} | held
        scores = {r["step"]: r for r in run_folder.read_records(run_dir, run_folder.METRICS)}
        steps = [s for s in run_folder.checkpoint_steps(run_dir) if s in scores]
        first = export.policy_from_params(brax_checkpoint.load(run_folder.checkpoint_path(run_dir, steps[0])), run_config, {}, None, shaped)
        rest = np.tile(np.concatenate([[0.0, 0.0, 9.81], np.zeros(3)]), (1, 2, 1))
        env = sw.ShapedWashoutEnv(MotionCueingEnv(rest, robot=first.robot, platform_config=first.platform, window_steps=1),
                                  WashoutParams.from_dict(first.washout), sw.Shaping.from_dict(first.shaping))
        pos0, rot0 = kinematics.head_pose(first.robot, first.robot.q_neutral_rad)
        cockpit = envelope.CockpitEnvelope()

        @jax.jit
        def rollout(network, washout_params, refs):
            policy = dataclasses.replace(first, **network)
            learnt = copy.copy(env)  # the checkpoint's learnt washout (ShapedWashoutEnv.for_policy)
            learnt.params, learnt.coeffs = washout_params, washout_coefficients(washout_params, first.platform.dt_s, jnp)
            felt, q, _, _ = rollout_drives(learnt, lambda obs: policy.action(obs, jnp), refs)
            return felt, q

        rows = []
        for step in tqdm(steps, desc=os.path.basename(run_dir), unit="checkpoint"):
            policy = export.policy_from_params(brax_checkpoint.load(run_folder.checkpoint_path(run_dir, step)), run_config, {}, None, shaped)
            network = {"layers": policy.layers, "obs_mean": policy.obs_mean, "obs_std": policy.obs_std}
            row = {"step": step, "selection_score": scores[step]["selection"], "selection_exits": scores[step]["envelope_exits"]}
            for name, cue_list in sets.items():
                refs, lengths = _padded(cue_list)
                felt, q = (np.asarray(x) for x in rollout(network, WashoutParams.from_dict(policy.washout), jnp.asarray(refs)))
                pos, rot = kinematics.head_pose(policy.robot, q)
                margin = envelope.margin(cockpit, pos0, rot0, pos, rot, felt[..., :3])
                smallest = [float(margin[i, :n].min()) for i, n in enumerate(lengths)]
                row[name] = {"smallest_margin": min(smallest), "exits": int(sum(m < 0.0 for m in smallest)),
                             "perception": float(np.mean([metrics.perceived_error(c, felt[i, :n]) for i, (c, n) in enumerate(zip(cue_list, lengths))]))}
            rows.append(row)
        results[run_dir] = rows
        print(f"\n{run_dir}\n\n| step | selection score | selection: smallest margin, exits | "
              + " | ".join(f"{k}: perception, smallest margin, exits" for k in held) + " |")
        print("|---" * (3 + len(held)) + "|")
        for row in rows:
            print(f"| {row['step']:,} | {row['selection_score']:.3f} | {row['selection']['smallest_margin']:.3f}, {row['selection']['exits']} | "
                  + " | ".join(f"{row[k]['perception']:.3f}, {row[k]['smallest_margin']:.3f}, {row[k]['exits']}" for k in held) + " |")
        print("\n| required selection margin | kept step | selection score | " + " | ".join(f"{k}: perception, exits" for k in held) + " |")
        print("|---" * (3 + len(held)) + "|")
        for m in required:
            kept = min(rows, key=lambda r: (r["selection"]["smallest_margin"] < m, r["selection_exits"], r["selection_score"]))
            inside = kept["selection"]["smallest_margin"] >= m
            print(f"| {m:g} | {kept['step']:,}{'' if inside else ' (none inside)'} | {kept['selection_score']:.3f} | "
                  + " | ".join(f"{kept[k]['perception']:.3f}, {kept[k]['exits']}" for k in held) + " |", flush=True)
    if args.out:
        from jaxmca.files import write_json

        write_json(args.out, results, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
