"""Train the DRL motion cueing algorithm with Brax PPO.

    python -m jaxmca.train --out runs/default                  # default preset, generated references
    python -m jaxmca.train --preset smoke --out runs/smoke      # seconds
    python -m jaxmca.train --out runs/default --resume          # continue a killed run
    python -m jaxmca.train --sweep --out sweeps/default         # the reward-weight sweep (see jaxmca.sweep)

The training library is ``jaxmca.training``; the run folder's layout ``jaxmca.run_folder``; the sweep
``jaxmca.sweep``. This module is the command line only.
"""

from __future__ import annotations

import argparse
import json
import sys

from jaxmca import run_folder, sweep, tools, training
from jaxmca.cueing import RewardWeights
from jaxmca.platform import PlatformConfig
from jaxmca.ppo import PRESET_PLATFORMS, PRESET_REWARD_WEIGHTS, PRESETS, preset
from jaxmca.reference.cuelog import LogError


def config_overrides(items: list[str], option: str = "--set") -> dict:
    """Config overrides from ``FIELD=VALUE`` items (VALUE as JSON); ``ValueError`` naming the ``option`` and item."""
    overrides = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{option} {item!r}: expected FIELD=VALUE")
        try:
            overrides[name] = json.loads(value)
        except json.JSONDecodeError:
            raise ValueError(f"{option} {item!r}: VALUE must be JSON (a number, true/false, null, a list or a quoted string)") from None
    return overrides


def parse_args(argv: list[str]):
    """(args, PPOConfig, RewardWeights) from train's command line (not ``--sweep``); exits with the
    parser's message naming the bad option or field."""
    parser = argparse.ArgumentParser(prog="python -m jaxmca.train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, epilog=tools.epilog("jaxmca.train"))
    parser.add_argument("--preset", default="default", choices=sorted(PRESETS))
    parser.add_argument("--steps", type=int, default=None, help="environment steps (default: the preset's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reward-weights", default=None, help="JSON file of RewardWeights fields, e.g. {\"f\": 1, \"direction\": 2} (the sweep writes one: best_reward_weights.json)")
    parser.add_argument("--data", default=None, help="a folder written by `python -m jaxmca.reference generate` (default: generate in memory)")
    parser.add_argument("--out", default="runs/default", help="run folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a PPOConfig field, e.g. --set gae_lambda=0.99")
    parser.add_argument("--platform-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a PlatformConfig field (after the preset's), e.g. --platform-set jerk_scale_m_s3=100")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        weights = training.read_reward_weights(args.reward_weights) if args.reward_weights else RewardWeights(**PRESET_REWARD_WEIGHTS.get(args.preset, {}))
    except training.RewardWeightsError as e:
        parser.error(str(e))
    try:
        overrides = ({} if args.steps is None else {"num_timesteps": args.steps}) | config_overrides(args.set)
        config = preset(args.preset, **overrides)
        platform_config = PlatformConfig.from_dict(PRESET_PLATFORMS.get(args.preset, {}) | config_overrides(args.platform_set, "--platform-set"))
    except (TypeError, ValueError) as e:
        parser.error(str(e))
    return args, config, weights, platform_config


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--sweep" in argv:  # the reward-weight sweep: its own options (python -m jaxmca.sweep --help)
        return sweep.main([a for a in argv if a != "--sweep"])
    args, config, weights, platform_config = parse_args(argv)
    try:
        provenance = {"command": " ".join(["python -m jaxmca.train", *argv]), "preset": args.preset}
        summary = training.run(args.out, config, weights, args.seed, args.data, args.resume, progress=not args.no_progress,
                               platform_config=platform_config, provenance=provenance)
    except (run_folder.RunFolderError, LogError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
