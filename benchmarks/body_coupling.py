"""How each set's body rotation relates to its specific force, and what that does to the teacher.

    python benchmarks/body_coupling.py [--teacher FILE ...] [--foreign DIR]

Per set of drives (``teacher_quality.evaluation_sets``): the mean over its drives of corr(f_y, roll
angle) and corr(f_x, pitch angle), the angles the running sums of omega_x and omega_y (their scale does
not matter to a correlation). A passive body rolls outward and pitches nose-down under braking: the
first positive, the second negative. Then each teacher's mean J on the foreign drives as they are and
with omega_x, omega_y or both negated (the platform model in float64, from rest): how much of its
foreign score comes from rendering roll and pitch that work against the specific force there.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from teacher_quality import ROOT, evaluation_sets  # noqa: E402


def correlations(drives) -> tuple[float, float]:
    """Mean over the drives (N, T, 6) of corr(f_y, roll angle) and corr(f_x, pitch angle)."""
    import numpy as np

    def corr(a, b):
        return float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")

    roll, pitch = np.cumsum(drives[..., 3], axis=-1), np.cumsum(drives[..., 4], axis=-1)
    return (float(np.nanmean([corr(d[:, 1], r) for d, r in zip(drives, roll)])),
            float(np.nanmean([corr(d[:, 0], p) for d, p in zip(drives, pitch)])))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--teacher", nargs="*", default=[None], help="teacher files (default: the shipped one)")
    parser.add_argument("--foreign", default=os.path.join(ROOT, "..", "shared", "data", "foreign"))
    args = parser.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from jaxmca import warm_start
    from jaxmca.env import MotionCueingEnv

    sets = evaluation_sets(args.foreign)
    print("| set | drives | corr(f_y, roll) | corr(f_x, pitch) |\n|---|---|---|---|")
    for name, arrays in sets.items():
        pairs = np.array([correlations(np.asarray(a)) for a in arrays])
        weights = np.array([len(a) for a in arrays])
        roll, pitch = (weights @ pairs) / weights.sum()
        print(f"| {name} | {weights.sum()} | {roll:+.2f} | {pitch:+.2f} |")
    if "foreign" not in sets:
        return 0
    env = MotionCueingEnv(sets["train"][0], window_steps=1000)
    negations = {"as recorded": [], "omega_x negated": [3], "omega_y negated": [4], "both negated": [3, 4]}
    print("\n| teacher | " + " | ".join(f"foreign J, {n}" for n in negations) + " |\n|---|" + "---|" * len(negations))
    for path in args.teacher:
        teacher = warm_start.load_teacher(path or warm_start.TEACHER)
        row = []
        for channels in negations.values():
            j = []
            for drives in sets["foreign"]:
                flipped = np.array(drives, copy=True)
                flipped[..., channels] *= -1.0
                j += list(np.asarray(warm_start.teacher_scores(env, jnp.asarray(flipped))(teacher)["J"]))
            row.append(f"{np.mean(j):.3f}")
        print(f"| {path or warm_start.TEACHER} | " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
