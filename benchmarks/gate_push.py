"""How many validation drives a network that always pushes the cockpit takes out of its envelope, per authority gate.

Each push is a constant action of the shaped washout at full authority (6 m/s^2, 0.6 rad/s, the perception-tuned
washout ``washout_felt``): lateral force and roll rate together (``fy+wx+``, ``fy-wx-``), longitudinal force
against pitch rate (``fx+wy-``), lateral force alone (``fy+``), roll rate alone (``wx+``). Every validation drive
runs from rest (``env.rollout_drives``, JAX, float64, the drives cut to the shortest), once with no gate and once
per ``--gates`` (``Shaping.gate_full_margin`` / ``gate_zero_margin``); printed: the drives with any step outside
the envelope, out of 15.

    python benchmarks/gate_push.py --gates 0.4/0.2 0.3/0.1
"""

from __future__ import annotations

import argparse

import numpy as np

PUSHES = {"fy+wx+": [0, 1, 0, 1, 0, 0], "fy-wx-": [0, -1, 0, -1, 0, 0], "fx+wy-": [1, 0, 0, 0, -1, 0], "fy+": [0, 1, 0, 0, 0, 0],
          "wx+": [0, 0, 0, 1, 0, 0]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--gates", nargs="*", default=["0.4/0.2"], help="FULL/ZERO margins of each gate to try (default 0.4/0.2)")
    args = parser.parse_args(argv)
    try:
        gates = [(0.0, 0.0)] + [tuple(float(x) for x in g.split("/")) for g in args.gates]
    except ValueError:
        parser.error(f"--gates: expected FULL/ZERO pairs such as 0.4/0.2, got {args.gates}")

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxmca import shaped_washout as sw
    from jaxmca.baselines import tune_washout
    from jaxmca.env import MotionCueingEnv, rollout_drives
    from jaxmca.reference.preprocessing import ReferencePreprocessing
    from jaxmca.validation.validate import load_drives

    logs = load_drives(["validation"], ReferencePreprocessing())[:-1]
    drives = np.stack([log.cues[: min(len(x) for x in logs)] for log in logs])
    params = tune_washout.load_tuned(tune_washout.TUNED_FELT)
    print(f"drives leaving the envelope, of {len(drives)}: " + ", ".join(PUSHES))
    for gate in gates:
        env = sw.ShapedWashoutEnv(MotionCueingEnv(drives, window_steps=400), params, sw.Shaping(6.0, 0.6, 0, *gate))
        counts = []
        for push in PUSHES.values():
            action = jnp.asarray(push, dtype=jnp.float64)
            outside = jax.jit(lambda r: rollout_drives(env, lambda obs: jnp.broadcast_to(action, obs.shape[:-1] + (6,)), r)[3])(jnp.asarray(drives))
            counts.append(int(np.sum(np.asarray(outside).any(axis=1))))
        print(f"gate {gate[0]}/{gate[1]}" if gate[0] else "no gate", counts, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
