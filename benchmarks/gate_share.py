"""How much of the time the authority gate holds a shaped-washout file's network back, and on which bound (NumPy MCA).

Each drive from rest (supervisor off), per drive: the mean share of the network's action that reaches the washout
(``shaped_mca.authority``), the share of steps on which the gate acts (share below 1) and on which it silences the
network (share 0), and, over the steps where it acts, how often each pose bound of ``envelope.MARGIN_NAMES`` is the
one that sets the share (``shaped_mca.bound_shares``). ``--tilt-band F Z``: the file run with the tilt's own gate
band (``Shaping.gate_tilt_full_margin``, ``gate_tilt_zero_margin``), nothing retrained.

    python benchmarks/gate_share.py policies/kr500_shaped.npz --drives braking_acceleration_0 circle_0 slalom_0 normal_0
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import shaped_drives


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    shaped_drives.add_arguments(parser)
    parser.add_argument("--tilt-band", nargs=2, type=float, metavar=("FULL", "ZERO"), help="run the file with the tilt's own gate band")
    args = parser.parse_args(argv)

    from jaxmca import envelope
    from jaxmca.shaped_mca import ShapedWashoutMCA, bound_shares

    policy, logs = shaped_drives.policy_and_drives(parser, args)
    if args.tilt_band:
        policy = dataclasses.replace(policy, shaping=policy.shaping | {"gate_tilt_full_margin": args.tilt_band[0],
                                                                        "gate_tilt_zero_margin": args.tilt_band[1]})
    mca = ShapedWashoutMCA(policy)
    if not mca.shaping.gate_full_margin:
        parser.error(f"{args.policy}: its shaping has no authority gate")
    names = envelope.MARGIN_NAMES[:6]
    print("| drive | mean share | steps gated (%) | steps silenced (%) | " + " | ".join(f"{n} sets it (%)" for n in names) + " |")
    print("|---" * (4 + len(names)) + "|")
    for name, log in logs.items():
        if name not in args.drives:
            continue
        mca.reset()
        shares = []
        for f_ref, omega_ref in zip(log.cues[:, :3], log.cues[:, 3:]):
            shares.append(bound_shares(mca.shaping, mca.head_origin_m, mca.head_rot0, mca.state, mca.filters))
            mca.step(f_ref, omega_ref)
        shares = np.array(shares)
        least = shares.min(axis=1)
        gated = least < 1.0
        setter = np.argmin(shares[gated], axis=1)
        print(f"| {name} | {least.mean():.3f} | {100 * gated.mean():.1f} | {100 * (least == 0.0).mean():.1f} | "
              + " | ".join(f"{100 * np.mean(setter == k):.1f}" if gated.any() else "-" for k in range(len(names))) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
