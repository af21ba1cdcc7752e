"""The layout of a training run's folder, in one place (``training.run`` writes it, ``export`` reads it).

    config.json              RunConfig: PPO settings, reward weights, seed, data, robot, platform, preprocessing
    provenance.json          how the run was started: command, preset, git revision, date, machine
    metrics.jsonl            one line per evaluation: step, test J and reward, bank J, selection J, envelope exits, wall time, steps/s
    training_metrics.jsonl   Brax's training metrics (episode returns, reward terms, PPO losses) per evaluation
    checkpoints/<step>       orbax checkpoints, one per evaluation, numbered by the global step
    best.json                the best evaluation by ``training.selection_key`` (exits, then test and bank J)
    summary.json             the best evaluation's record, total steps, wall time
    policy.npz               the best checkpoint exported for ``jaxmca.deploy``
    warm_start.json          the warm start's figures (a run with a warm start)
    demonstrations.npz       the NMPC expert's labelled windows (``warm_start="nmpc"``)
"""

from __future__ import annotations

import dataclasses
import json
import os

from jaxmca.cueing import RewardWeights
from jaxmca.files import write_json
from jaxmca.platform import PlatformConfig
from jaxmca.ppo import PPOConfig
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.robot import Robot, kr500

CONFIG = "config.json"
METRICS = "metrics.jsonl"
TRAINING_METRICS = "training_metrics.jsonl"
CHECKPOINTS = "checkpoints"
BEST = "best.json"
SUMMARY = "summary.json"
PROVENANCE = "provenance.json"
WARM_START = "warm_start.json"
"""What the warm start did (``jaxmca.warm_start``): the cloning's figures and the teacher."""
DEMONSTRATIONS = "demonstrations.npz"
"""The NMPC expert's labelled windows (``imitation.nmpc_expert.save_demonstrations``)."""
SHAPED_WASHOUT = "shaped_washout.json"
"""A shaped-washout run's washout parameters and shaping (``shaped_washout.run_parts``), as its policy file carries them."""
POLICY = "policy.npz"


class RunFolderError(ValueError):
    """A run folder that cannot be used; the message names the file and the problem."""


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Everything needed to rebuild a run and its MCA."""

    ppo: PPOConfig
    reward_weights: RewardWeights = RewardWeights()
    seed: int = 0
    data_dir: str | None = None
    """A folder written by ``python -m jaxmca.reference generate``; None: generated in memory from ``seed``."""
    robot: Robot = dataclasses.field(default_factory=kr500)
    platform: PlatformConfig = PlatformConfig()
    preprocessing: ReferencePreprocessing = ReferencePreprocessing()

    def to_dict(self) -> dict:
        return {
            "ppo": self.ppo.to_dict(),
            "reward_weights": dataclasses.asdict(self.reward_weights),
            "seed": self.seed,
            "data_dir": self.data_dir,
            "robot": self.robot.to_dict(),
            "platform": self.platform.to_dict(),
            "preprocessing": self.preprocessing.to_dict(),
        }

    @classmethod
    def from_dict(cls, values: dict) -> "RunConfig":
        """The inverse of ``to_dict``; ``ValueError``/``KeyError``/``TypeError`` on a malformed config."""
        return cls(
            ppo=PPOConfig.from_dict(values["ppo"]),
            reward_weights=RewardWeights(**values["reward_weights"]),
            seed=int(values["seed"]),
            data_dir=values["data_dir"],
            robot=Robot.from_dict(values["robot"]),
            platform=PlatformConfig.from_dict(values["platform"]),
            preprocessing=ReferencePreprocessing.from_dict(values["preprocessing"]),
        )


def write_config(run_dir: str, config: RunConfig) -> None:
    write_json(os.path.join(run_dir, CONFIG), config.to_dict())


def read_config(run_dir: str) -> RunConfig:
    """The run's config; ``RunFolderError`` naming the file if it is missing, unreadable or incomplete."""
    path = os.path.join(run_dir, CONFIG)
    try:
        with open(path) as f:
            values = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise RunFolderError(f"{path}: not a training run's config ({type(e).__name__}: {e})") from None
    try:
        return RunConfig.from_dict(values)
    except KeyError as e:
        raise RunFolderError(f"{path}: missing entry {e.args[0]!r} (a run from an older jaxmca: retrain)") from None
    except (TypeError, ValueError) as e:
        raise RunFolderError(f"{path}: {e}") from None


def checkpoint_steps(run_dir: str) -> list[int]:
    """The global steps of the run's finished checkpoints, ascending (orbax's temporary folders excluded)."""
    folder = os.path.join(run_dir, CHECKPOINTS)
    if not os.path.isdir(folder):
        return []
    return sorted(int(n) for n in os.listdir(folder) if n.isdigit() and os.path.isdir(os.path.join(folder, n)))


def checkpoint_path(run_dir: str, step: int) -> str:
    return os.path.join(os.path.abspath(run_dir), CHECKPOINTS, f"{step:012d}")


def read_best(run_dir: str) -> dict | None:
    """The best evaluation's record so far (``step``, ``test_J``, ``selection_J``, ...), or None."""
    return read_json(run_dir, BEST)


def write_best(run_dir: str, best: dict) -> None:
    write_json(os.path.join(run_dir, BEST), best)


def append_record(run_dir: str, name: str, record: dict) -> None:
    """One JSON line appended to a log of the run (``METRICS``, ``TRAINING_METRICS``)."""
    with open(os.path.join(run_dir, name), "a") as f:
        f.write(json.dumps(record) + "\n")


def read_json(run_dir: str, name: str) -> dict | None:
    """A JSON file of the run (``PROVENANCE``, ``SUMMARY``, ``WARM_START``), or None if it has none."""
    path = os.path.join(run_dir, name)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def read_records(run_dir: str, name: str) -> list[dict]:
    """The lines of a log of the run (``METRICS``, ``TRAINING_METRICS``), oldest first ([] if none)."""
    path = os.path.join(run_dir, name)
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]
