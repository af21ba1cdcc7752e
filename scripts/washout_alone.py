"""A shaped-washout policy file with its network's output layer zero (``shaped_mca.washout_alone``): the washout it
shapes, alone, on the policy's own follower (``shaping/follower_weight_power``), where the network's training started.

    python scripts/washout_alone.py policies/kr500_shaped.npz runs/washout_alone.npz
    python -m jaxmca.validate --mca drl --policy runs/washout_alone.npz --out reports/shaped/washout_alone/validation

So a report can tell what the network adds from what its follower does: the classical washout MCA (``cw_felt``)
runs the unweighted follower.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a shaped-washout policy file")
    parser.add_argument("out", help="the policy file to write")
    args = parser.parse_args(argv)
    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import washout_alone

    try:
        alone = washout_alone(policy_file.read(args.policy))
    except ValueError as e:
        print(f"{args.policy}: {e}", file=sys.stderr)
        return 2
    policy_file.write(args.out, alone)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
