"""The NumPy platform step of this checkout against a git revision, timed in alternation.

    python benchmarks/numpy_step_ab.py 98bae9d            # 10 rounds of 5,000 steps each
    python benchmarks/numpy_step_ab.py HEAD~3 --rounds 20

A shared or throttled machine drifts by more than the difference being measured, so each round
times the revision and then this checkout (``platform_speed.numpy_step_times_us``, each in a fresh
process), and the figure is the median over rounds of the per-round ratio. The revision is checked
out into a temporary git worktree.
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
    "print(json.dumps(float(np.median(B.numpy_step_times_us(int(sys.argv[3]))))))"
)


def median_step_us(package_root: str, steps: int) -> float:
    """Median NumPy step time (us) of the jaxmca package under ``package_root``, in a new process."""
    benchmarks = os.path.join(ROOT, "benchmarks")
    out = subprocess.run([sys.executable, "-c", TIMER, package_root, benchmarks, str(steps)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("revision", help="git revision to compare with (e.g. a commit before a change)")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=5000, help="steps per timing")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        worktree = os.path.join(tmp, "base")
        subprocess.run(["git", "-C", ROOT, "worktree", "add", "--detach", worktree, args.revision], check=True, capture_output=True)
        try:
            base, this = [], []
            for _ in tqdm(range(args.rounds), desc="rounds"):
                base.append(median_step_us(worktree, args.steps))
                this.append(median_step_us(ROOT, args.steps))
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", worktree], check=True)
    ratio = np.median(np.array(this) / np.array(base))
    print(f"{args.revision}: median step {np.median(base):.1f} us; this checkout: {np.median(this):.1f} us")
    print(f"ratio this / {args.revision} (median of {args.rounds} rounds): {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
