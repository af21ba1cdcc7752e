"""The generated C the package ships, regenerated from the array code: the shipped policy's step and the washout's.

    python scripts/compiled_sources.py --write    # after a change to the physics, the policy or the supervisor
    python scripts/compiled_sources.py --check    # exit 1 if a shipped source is not what the code generates (a test runs this)

The shipped policy's step lives in its file (``compiled/source``, ``jaxmca.export.with_compiled_step``); the
washout's in ``jaxmca/baselines/washout_step.c.gz`` (``washout.compiled_source``, for the KR 500 and the
default platform settings). Both are C traced from the code NumPy runs: if that code changes, they must be
generated again, or the compiled MCA would run the old physics.
"""

from __future__ import annotations

import argparse
import gzip
import sys

from jaxmca.baselines import washout
from jaxmca.deploy import compiled, policy_file
from jaxmca.platform import PlatformConfig
from jaxmca.policies import SHIPPED_POLICY
from jaxmca.robot import kr500


def stale() -> list[str]:
    """The shipped sources that differ from what the code generates now."""
    out = []
    policy = policy_file.read(SHIPPED_POLICY)
    if policy.compiled_source != compiled.generate(policy)[0]:
        out.append(str(SHIPPED_POLICY))
    try:
        with gzip.open(washout.COMPILED_SOURCE, "rt") as f:
            shipped = f.read()
    except OSError:
        shipped = None
    if shipped != washout.compiled_source(kr500(), PlatformConfig()):
        out.append(washout.COMPILED_SOURCE)
    return out


def write() -> None:
    from jaxmca.export import with_compiled_step

    policy = policy_file.read(SHIPPED_POLICY)
    if policy.compiled_source != compiled.generate(policy)[0]:  # rewritten only when stale (a rewrite changes the file's bytes)
        policy_file.write(SHIPPED_POLICY, with_compiled_step(policy))
    with gzip.GzipFile(washout.COMPILED_SOURCE, "wb", mtime=0) as f:  # no timestamp: the same source, the same bytes
        f.write(washout.compiled_source(kr500(), PlatformConfig()).encode())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true")
    mode.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    if args.write:
        write()
        return 0
    files = stale()
    for path in files:
        print(f"{path}: its compiled source is not what the code generates; run python scripts/compiled_sources.py --write", file=sys.stderr)
    return 1 if files else 0


if __name__ == "__main__":
    sys.exit(main())
