"""A shaped-washout policy file with its network's output layer zero: the washout it shapes, alone, on the policy's
own follower (``shaping/follower_weight_power``), which is where the network's training started.

    python scripts/washout_alone.py policies/kr500_shaped.npz runs/washout_alone.npz
    python -m jaxmca.validate --mca drl,zero --policy runs/washout_alone.npz --out reports/shaped/washout_alone/validation

So a report can tell what the network adds from what its follower does: the classical washout MCA (``cw_felt``)
runs the unweighted follower.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np


def washout_alone(policy):
    """``policy`` (a shaped-washout ``Policy``) with its last layer's weights and bias zero; ``ValueError`` if it is not
    a shaped-washout policy."""
    if policy.variant != "shaped":
        raise ValueError(f"a {policy.variant} policy, not a shaped-washout one")
    *hidden, (weights, bias) = policy.layers
    return dataclasses.replace(policy, layers=[*hidden, (np.zeros_like(weights), np.zeros_like(bias))], compiled_source=None,
                               metadata=policy.metadata | {"washout_alone": True})


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a shaped-washout policy file")
    parser.add_argument("out", help="the policy file to write")
    args = parser.parse_args(argv)
    from jaxmca.deploy import policy_file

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
