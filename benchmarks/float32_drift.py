"""How far the platform model moves under zero actions, in float32 (training's precision) and float64.

    python benchmarks/float32_drift.py [--steps 4250]

Zero jerk and zero angular acceleration from rest at neutral should hold the platform still. The
model takes the head's velocity and acceleration by differentiating the FK position (about 2 m from
the base), and the next step integrates the jerk onto that acceleration, so in float32 the rounding of
the position (about 2.4e-7 m, i.e. 1.7e-3 m/s^2 after two differences at 12 ms) is fed back as
acceleration every step. Prints the largest joint excursion and head displacement at a few times, per
precision, and J of holding still on the first validation drive as the training env measures it.
Each precision runs in its own process (x64 cannot be switched reliably inside one).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

SCRIPT = """
import json, sys
import jax
if sys.argv[1] == "float64":
    jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
from jaxmca import jax_backend as jb, metrics
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.env import MotionCueingEnv, rollout_drives
from jaxmca.platform import PlatformConfig
from jaxmca.reference.datasets import simulate_split
from jaxmca.robot import kr500

robot, config, steps = kr500(), PlatformConfig(), int(sys.argv[2])
start = jb.initial_state(robot, config)

def body(state, action):
    state, _ = jb.step_jerk(robot, config, state, action)
    return state, (state.q_rad, state.head_pos_m)

_, (q, pos) = jax.jit(lambda s: jax.lax.scan(body, s, jnp.zeros((steps, 6))))(start)
q_dev = np.abs(np.asarray(q, np.float64) - robot.q_neutral_rad).max(axis=1)
head_dev = np.linalg.norm(np.asarray(pos, np.float64) - np.asarray(start.head_pos_m, np.float64), axis=1)
drive = np.asarray(simulate_split("validation")[0].cues[:steps])
env = MotionCueingEnv(drive[None], window_steps=100)
felt, _, _, _ = jax.jit(lambda r: rollout_drives(env, lambda o: jnp.zeros(o.shape[:-1] + (6,)), r))(jnp.asarray(drive[None]))
marks = [t for t in (83, 250, 500, 1000, 2000, 4000) if t < steps]
print(json.dumps({
    "dtype": str(q.dtype),
    "q_dev_rad": {str(round(t * 0.012, 1)): float(q_dev[t]) for t in marks},
    "head_dev_m": {str(round(t * 0.012, 1)): float(head_dev[t]) for t in marks},
    "J_env_zero_action": float(metrics.objective(drive, np.asarray(felt[0], np.float64))),
    "J_zero_motion": float(metrics.objective(drive, zero_motion(drive))),
}))
"""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=4250, help="12 ms steps (default 4250: a validation drive)")
    args = parser.parse_args(argv)
    print("| precision | time (s) | largest joint excursion (rad) | head displacement (m) |\n|---|---|---|---|")
    results = {}
    for precision in ("float32", "float64"):
        out = subprocess.run([sys.executable, "-c", SCRIPT, precision, str(args.steps)], capture_output=True, text=True, check=True)
        results[precision] = r = json.loads(out.stdout.strip().splitlines()[-1])
        for t in r["q_dev_rad"]:
            print(f"| {r['dtype']} | {t} | {r['q_dev_rad'][t]:.3g} | {r['head_dev_m'][t]:.3g} |")
    for precision, r in results.items():
        print(f"\n{precision}: J of zero actions in the training env on validation drive normal_0: {r['J_env_zero_action']:.3f} "
              f"(holding still exactly: {r['J_zero_motion']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
