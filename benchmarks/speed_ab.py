"""The platform model of this checkout against a git revision, timed in alternation.

    python benchmarks/speed_ab.py 98bae9d                  # NumPy step, 10 rounds of 5,000 steps
    python benchmarks/speed_ab.py HEAD~3 --jax --rounds 5  # JAX steps/s on 4096 envs as well

A shared or throttled machine drifts by more than the difference being measured, so each round
times the revision and then this checkout, each in a fresh process, with the functions of
``platform_speed.py`` (``numpy_step_times_us``: median us; ``jax_throughput``: steps/s), and the
figure is the median over rounds of the per-round ratio. The revision is checked out into a
temporary git worktree.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from tqdm import tqdm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIMER = (
    "import json, sys, numpy as np; sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2]);"
    "import jaxmca, platform_speed as B; assert jaxmca.__file__.startswith(sys.argv[1]), jaxmca.__file__;"
    "print(json.dumps(float(np.median(B.numpy_step_times_us(int(sys.argv[3]))) if sys.argv[4] == 'numpy' else B.jax_throughput(4096))))"
)


def measure(package_root: str, what: str, steps: int) -> float:
    """NumPy median step (us) or JAX steps/s on 4096 envs of the jaxmca package under ``package_root``,
    in a new process."""
    benchmarks = os.path.join(ROOT, "benchmarks")
    cmd = [sys.executable, "-c", TIMER, package_root, benchmarks, str(steps), what]
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("revision", help="git revision to compare with (e.g. a commit before a change)")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=5000, help="NumPy steps per timing")
    parser.add_argument("--jax", action="store_true", help="also time the JAX platform on 4096 envs")
    args = parser.parse_args(argv)
    kinds = {"numpy": "NumPy median step (us)"} | ({"jax": "JAX steps/s, 4096 envs"} if args.jax else {})
    with tempfile.TemporaryDirectory() as tmp:
        worktree = os.path.join(tmp, "base")
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", worktree, args.revision], check=True, capture_output=True)
        try:
            figures = {(kind, root): [] for kind in kinds for root in (worktree, ROOT)}
            for _ in tqdm(range(args.rounds), desc="rounds"):
                for kind in kinds:
                    for root in (worktree, ROOT):
                        figures[kind, root].append(measure(root, kind, args.steps))
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", worktree], check=True)
    for kind, label in kinds.items():
        base, this = np.array(figures[kind, worktree]), np.array(figures[kind, ROOT])
        print(f"{label}: {args.revision} {np.median(base):,.1f}, this checkout {np.median(this):,.1f}, "
              f"ratio this / {args.revision} (median of {args.rounds} rounds) {np.median(this / base):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
