"""Where a shaped-washout policy's J comes from: J's terms per channel on the 15 validation drives.

Each drive from rest through the shaped washout in JAX (``env.rollout_drives``, as ``benchmarks/shaped_washout_eval.py``)
under the file's network and under a zero action (its washout alone); per channel (f_x, f_y, f_z, omega_x, omega_y,
omega_z) the mean over the drives of the weighted RMSE (``metrics.RMSE_WEIGHTS`` times ``metrics.objective_terms``'
RMSE, J's units) and of the PCC, and the mean J (the weighted RMSE's sum minus the PCC's). J pays for rotation the
driver does not perceive (below the canals' thresholds); the perception score does not: this says which channel
a policy that scores better on perception and worse on J pays in.

    python benchmarks/j_terms.py runs/gtp3b25_s1/policy.npz policies/kr500_shaped.npz
"""

from __future__ import annotations

import argparse

import numpy as np

CHANNELS = ("f_x", "f_y", "f_z", "omega_x", "omega_y", "omega_z")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policies", nargs="+", help="shaped-washout policy files")
    args = parser.parse_args(argv)

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import metrics
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines.washout import WashoutParams
    from jaxmca.deploy import policy_file
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.validation.validate import load_drives

    print("| policy | MCA | " + " | ".join(f"weighted RMSE {c}" for c in CHANNELS) + " | " + " | ".join(f"PCC {c}" for c in CHANNELS) + " | J |")
    print("|---" * (3 + 2 * len(CHANNELS)) + "|")
    for path in args.policies:
        policy = policy_file.read(path)
        if policy.variant != "shaped":
            parser.error(f"{path}: a {policy.variant} policy, not a shaped-washout one")
        logs = load_drives(["validation"], policy.preprocessing)[:-1]  # the generated drives (the last log is comma2k19)
        lengths = [len(log) for log in logs]
        refs = np.stack([np.concatenate([log.cues, np.repeat(log.cues[-1:], max(lengths) - len(log), axis=0)]) for log in logs])
        rest = np.tile(np.concatenate([[0.0, 0.0, 9.81], np.zeros(3)]), (1, 2, 1))
        env = sw.ShapedWashoutEnv(MotionCueingEnv(rest, robot=policy.robot, platform_config=policy.platform, window_steps=1),
                                  WashoutParams.from_dict(policy.washout), sw.Shaping.from_dict(policy.shaping))
        for name, act in (("network", lambda obs: policy.action(obs, jnp)), ("washout alone", lambda obs: jnp.zeros(obs.shape[:-1] + (6,)))):
            felt = np.asarray(jax.jit(lambda r, act=act: rollout_drives(env, act, r)[0])(jnp.asarray(refs)))
            terms = [metrics.objective_terms(log.cues, felt[i, :n]) for i, (log, n) in enumerate(zip(logs, lengths))]
            rmse = np.mean([np.asarray(metrics.RMSE_WEIGHTS) * e for e, _ in terms], axis=0)
            pcc = np.mean([r for _, r in terms], axis=0)
            j = np.mean([float(metrics.objective(log.cues, felt[i, :n])) for i, (log, n) in enumerate(zip(logs, lengths))])
            print(f"| {path} | {name} | " + " | ".join(f"{v:.3f}" for v in rmse) + " | " + " | ".join(f"{v:.3f}" for v in pcc) + f" | {j:.3f} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
