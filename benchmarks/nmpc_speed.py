"""NMPC solve time per horizon, on the comma2k19 drive, without and with the cockpit envelope.

    python benchmarks/nmpc_speed.py                  # the first 20 s of the drive, each horizon
    python benchmarks/nmpc_speed.py --seconds 60 --ipopt-seconds 5

For each (stages, stage length) the unconstrained real-time iteration (``nmpc_free`` of validate: the
reference known in advance) runs from rest through the drive and prints its solve times (mean, std, p99,
max, ms), failures and the J of the segment; then the envelope NMPC in ``hold`` mode with the cost on the
physical cues (``nmpc_physical``, ``baselines/nmpc_felt_physical.json``) at its own horizon, and with the
cost on what the driver perceives (the shipped ``nmpc``, ``baselines/nmpc_felt.json``: 12 more states) at its
own horizon and at 60 x 48 ms, with each one's ratio to the unconstrained 60 x 48 ms solve of the same run (this machine's speed drifts between days: the ratio is
the figure to compare); IPOPT to convergence runs the default horizon on the first ``--ipopt-seconds``.
One process, one core.
"""

import argparse
import json
import sys

import numpy as np

from jaxmca import metrics
from jaxmca.baselines import tune_nmpc
from jaxmca.baselines.nmpc import NMPCMCA, NMPCConfig
from jaxmca.deploy import run_loop
from jaxmca.platform import PlatformConfig
from jaxmca.reference.datasets import real_drive
from jaxmca.robot import kr500

HORIZONS = ((25, 4), (50, 4), (60, 4), (30, 8), (200, 1))  # (stages, 12 ms steps per stage)


def measure(settings: NMPCConfig, solver: str, cues: np.ndarray) -> dict:
    robot, config = kr500(), PlatformConfig()
    mca = NMPCMCA(robot, config, settings, solver)
    mca.preview(cues[:, :3], cues[:, 3:])
    report = run_loop(mca, cues[:, :3], cues[:, 3:])
    horizon_s = settings.horizon_stages * settings.stage_steps * config.dt_s
    return {"solver": solver, "envelope": settings.envelope, "preview": settings.preview, "cost": "perceived" if settings.perceived_weight > 0 else "physical", "stages": settings.horizon_stages, "stage_ms": settings.stage_steps * config.dt_s * 1e3,
            "horizon_s": round(horizon_s, 3), "J": round(float(metrics.objective(cues, report.felt)), 3), **mca.solves.summary()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--ipopt-seconds", type=float, default=5.0)
    args = parser.parse_args()
    cues = real_drive().cues
    rows = [measure(NMPCConfig(horizon_stages=n, stage_steps=k), "rti", cues[: int(args.seconds / 0.012)]) for n, k in HORIZONS]
    shipped, physical = tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT), tune_nmpc.load_tuned(tune_nmpc.TUNED_FELT_PHYSICAL)
    rows += [measure(settings, "rti", cues[: int(args.seconds / 0.012)]) for settings in (physical, shipped, shipped.replace(horizon_stages=60, stage_steps=4))]
    rows.append(measure(NMPCConfig(), "ipopt", cues[: int(args.ipopt_seconds / 0.012)]))
    free = next(r for r in rows if r["solver"] == "rti" and not r["envelope"] and (r["stages"], r["stage_ms"]) == (60, 48))
    print("| solver | envelope, preview, cost | stages x stage | horizon | solves | failed | solve ms mean / std / p99 / max | mean, p99 against free 60 x 48 ms | J of the segment |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['solver']} | {'envelope' if r['envelope'] else 'free'}, {r['preview']}, {r['cost']} | {r['stages']} x {r['stage_ms']:.0f} ms | {r['horizon_s']} s | {r['solves']} | {r['failed']} | "
              f"{r['ms_mean']:.1f} / {r['ms_std']:.1f} / {r['ms_p99']:.1f} / {r['ms_max']:.1f} | "
              f"{r['ms_mean'] / free['ms_mean']:.2f} x, {r['ms_p99'] / free['ms_p99']:.2f} x | {r['J']} |")
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
