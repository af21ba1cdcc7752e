"""How a shaped-washout policy with the tilt-rate boost uses it: the percentiles of its roll and pitch rate-limit
scale (``shaped_mca.tilt_rate_scale``) over each named validation drive, through the deployed NumPy MCA.

    python benchmarks/tilt_rate_use.py runs/shaped_tb2_s1/policy.npz --drives normal_1 braking_acceleration_0 slalom_1
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", help="a shaped-washout policy file with shaping/tilt_rate_boost > 0")
    parser.add_argument("--drives", nargs="+", required=True, help="validation drive names")
    args = parser.parse_args(argv)

    from jaxmca.deploy import policy_file
    from jaxmca.shaped_mca import ShapedWashoutMCA, tilt_rate_scale
    from jaxmca.validation.validate import load_drives

    policy = policy_file.read(args.policy)
    if policy.variant != "shaped" or not (policy.shaping or {}).get("tilt_rate_boost"):
        parser.error(f"{args.policy}: not a shaped-washout policy with a tilt-rate boost")
    mca = ShapedWashoutMCA(policy)
    names = {name.removesuffix(".csv") for name in args.drives}
    for log in [log for log in load_drives(["validation"], policy.preprocessing) if log.name.removesuffix(".csv") in names]:
        mca.reset()
        scales, network = [], mca.policy.action

        def recorded(obs, xp=np):
            action = network(obs, xp)
            scales.append(tilt_rate_scale(mca.shaping, action))
            return action

        mca.policy = type("Recorded", (), {"action": staticmethod(recorded)})()
        for f, omega in zip(log.f_m_s2, log.omega_rad_s):
            mca.step(f, omega)
        mca.policy = policy
        s = np.array(scales)
        print(f"{log.name}: roll scale p10 / p50 / p90 {np.percentile(s[:, 0], [10, 50, 90]).round(2)}, "
              f"pitch {np.percentile(s[:, 1], [10, 50, 90]).round(2)} (the gate's share not applied)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
