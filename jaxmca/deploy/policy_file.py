"""The policy file (``.npz``): written by ``python -m jaxmca.export``, read by ``NumpyMCA.load``.

Entries (all NumPy arrays, no pickles): ``format`` ("jaxmca-policy"), ``layout_version`` (the
observation layout, ``jaxmca.cueing``), ``activation``, ``output`` ("mean": the Gaussian's mean,
clipped to [-1, 1] by the platform; "tanh": tanh of a squashed Gaussian's location), ``policy_layers``
and ``policy/W{i}``, ``policy/b{i}`` (dense layers), ``obs_mean`` and ``obs_std`` (the observation
normaliser), ``robot/<field>`` and ``robot/limits/<field>`` (``jaxmca.robot.Robot``), ``platform/<field>``
(``PlatformConfig``), ``preprocessing`` (JSON of ``ReferencePreprocessing``; older files without it get
the default), ``reward/<weight>`` (the training's reward weights), ``metadata`` (JSON: the run and
its config) and, for a residual policy only, ``base/<gain>`` (``FeedbackWashoutParams``: the washout
whose action the network's is added to), for a shaped-washout policy only, ``washout/<field>`` (``WashoutParams``)
and ``shaping/<field>`` (``shaped_mca.Shaping``), and optionally ``compiled/source`` (zlib-compressed UTF-8) and ``compiled/settings``
(the C of the step and what it bakes in, ``jaxmca.deploy.compiled``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
import zlib

import numpy as np

from jaxmca import cueing, mlp
from jaxmca.baselines.feedback_washout import FeedbackWashoutParams, action_from_observation
from jaxmca.files import atomic_path
from jaxmca.platform import PlatformConfig
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.robot import LIMIT_FIELDS, ROBOT_ARRAY_FIELDS, JointLimits, Robot

FORMAT = "jaxmca-policy"
OUTPUTS = {"mean": 6, "tanh": 12}
"""Policy output kinds and the network's output size for each (tanh: location and scale)."""
ACTION_SIZE = 6


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message names the file and the problem."""


@dataclasses.dataclass
class Policy:
    """A deterministic policy and everything its MCA needs: the platform it was trained on and how its
    references were pre-processed."""

    layers: list  # [(kernel (n_in, n_out), bias (n_out,)), ...] float64
    activation: str
    output: str
    obs_mean: np.ndarray  # (n_in,): 42, or 54 for a shaped policy that observes the perceived error
    obs_std: np.ndarray  # (n_in,)
    robot: Robot
    platform: PlatformConfig
    preprocessing: ReferencePreprocessing = ReferencePreprocessing()
    reward_weights: dict = dataclasses.field(default_factory=dict)
    metadata: dict = dataclasses.field(default_factory=dict)
    base: FeedbackWashoutParams | None = None
    """A residual policy's base (its action = the base's + the network's; a separate variant of the MCA,
    reported as such); None: a pure policy, the network alone."""
    washout: dict | None = None
    """A shaped-washout policy's classical washout, its ``baselines.washout.WashoutParams`` as numbers by field:
    the network's action shapes the cues it is fed (``jaxmca.shaped_mca``, which checks the fields; a separate
    variant, reported as such); None: not one."""
    shaping: dict | None = None
    """A shaped-washout policy's ``shaped_mca.Shaping`` as numbers by field (with ``washout`` only)."""
    mirror: tuple[np.ndarray, np.ndarray] | None = None
    """(observation signs (42,), action signs (6,)) of a left-right symmetric network
    (``PPOConfig.mirror_symmetric``): its output is the mean of the network's at the observation and,
    mirrored back, at its mirror image; None: the network as it is."""
    compiled_source: str | None = None
    """C source of this policy's step (``jaxmca.deploy.compiled``, written by export); None: NumPy only."""
    compiled_settings: dict | None = None
    """What the compiled step bakes in: the supervisor's settings and cockpit envelope, and a fingerprint
    of the policy's robot, platform and network structure (``compiled.fingerprint``)."""

    def __post_init__(self):
        if self.output not in OUTPUTS:
            raise PolicyFileError(f"policy output {self.output!r}: choose one of {', '.join(OUTPUTS)}")
        if self.activation not in mlp.ACTIVATIONS:
            raise PolicyFileError(f"policy activation {self.activation!r}: choose one of {', '.join(mlp.ACTIVATIONS)}")
        n_in, n_out = self.layers[0][0].shape[0], self.layers[-1][0].shape[1]
        observed = cueing.observation_size(bool((self.shaping or {}).get("observe_perceived")))
        if n_in != observed or n_out != OUTPUTS[self.output]:
            raise PolicyFileError(f"network shape {n_in} -> {n_out} does not fit {observed} -> {OUTPUTS[self.output]}")
        if (self.washout is None) != (self.shaping is None) or (self.washout is not None and self.base is not None):
            raise PolicyFileError("a shaped-washout policy needs its washout and its shaping, and no residual base")
        if self.mirror is not None and (np.shape(self.mirror[0]) != (n_in,) or np.shape(self.mirror[1]) != (ACTION_SIZE,)
                                        or not all(np.all(np.abs(s) == 1) for s in self.mirror)):
            raise PolicyFileError(f"mirror signs: expected +-1 entries of shapes ({n_in},) and ({ACTION_SIZE},)")

    @property
    def variant(self) -> str:
        """'pure' (the network is the MCA), 'residual' (added to the base washout's action) or 'shaped' (it
        shapes a classical washout's input)."""
        return "shaped" if self.washout is not None else "pure" if self.base is None else "residual"

    def action(self, obs, xp=np):
        """The deterministic action (..., 42) -> (..., 6) (a residual policy's: the base's plus the network's)."""
        if self.mirror is None:
            x = self._mean(obs, xp)
        else:  # the network at both observations in one pass (one read of each weight matrix)
            obs_signs, action_signs = self.mirror
            both = self._mean(xp.stack([obs, obs * obs_signs]), xp)
            x = 0.5 * (both[0] + action_signs * both[1])
        x = xp.tanh(x) if self.output == "tanh" else x
        return x if self.base is None else x + action_from_observation(self.base, self.robot, self.platform, obs, xp)

    def _mean(self, obs, xp):
        """The network's action mean (..., 6), before a 'tanh' output's squashing."""
        return mlp.forward(self.layers, self.activation, (obs - self.obs_mean) / self.obs_std, xp)[..., :ACTION_SIZE]


def to_arrays(policy: Policy) -> dict:
    """The npz entries of a policy."""
    out = {
        "format": np.array(FORMAT),
        "layout_version": np.array(cueing.OBSERVATION_LAYOUT_VERSION),
        "activation": np.array(policy.activation),
        "output": np.array(policy.output),
        "policy_layers": np.array(len(policy.layers)),
        "obs_mean": np.asarray(policy.obs_mean, dtype=np.float64),
        "obs_std": np.asarray(policy.obs_std, dtype=np.float64),
        "robot/name": np.array(policy.robot.name),
        "preprocessing": np.array(json.dumps(policy.preprocessing.to_dict())),
        "metadata": np.array(json.dumps(policy.metadata)),
    }
    for i, (kernel, bias) in enumerate(policy.layers):
        out[f"policy/W{i}"], out[f"policy/b{i}"] = np.asarray(kernel), np.asarray(bias)
    out |= {f"robot/{k}": np.asarray(getattr(policy.robot, k)) for k in ROBOT_ARRAY_FIELDS}
    out |= {f"robot/limits/{k}": np.asarray(getattr(policy.robot.limits, k)) for k in LIMIT_FIELDS}
    out |= {f"platform/{k}": np.asarray(v) for k, v in policy.platform.to_dict().items()}
    out |= {f"reward/{k}": np.asarray(v) for k, v in policy.reward_weights.items()}
    if policy.base is not None:
        out |= {f"base/{k}": np.asarray(v) for k, v in policy.base.to_dict().items()}
    if policy.washout is not None:
        out |= {f"washout/{k}": np.asarray(v) for k, v in policy.washout.items()}
        out |= {f"shaping/{k}": np.asarray(v) for k, v in policy.shaping.items()}
    if policy.mirror is not None:
        out |= {"mirror/observation_signs": np.asarray(policy.mirror[0], np.float64), "mirror/action_signs": np.asarray(policy.mirror[1], np.float64)}
    if policy.compiled_source is not None:
        out |= {"compiled/source": np.frombuffer(zlib.compress(policy.compiled_source.encode()), np.uint8), "compiled/settings": np.array(json.dumps(policy.compiled_settings))}
    return out


def write(path, policy: Policy) -> None:
    """Write a policy file atomically: it appears whole or not at all."""
    with atomic_path(path, ".npz") as tmp:
        np.savez(tmp, **to_arrays(policy))


def read(path) -> Policy:
    """Read and check a policy file; ``PolicyFileError`` naming the file and the problem."""
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            files = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise PolicyFileError(f"{path}: not a readable policy file ({type(e).__name__}: {e})") from None
    try:
        if str(files["format"]) != FORMAT:
            raise PolicyFileError(f"{path}: not a jaxmca policy file (format {files['format']!s})")
        version = int(files["layout_version"])
        if version != cueing.OBSERVATION_LAYOUT_VERSION:
            raise PolicyFileError(
                f"{path}: observation layout version {version}, this jaxmca expects {cueing.OBSERVATION_LAYOUT_VERSION}: "
                "retrain or export with a matching version"
            )
        n = int(files["policy_layers"])
        layers = [(files[f"policy/W{i}"].astype(np.float64), files[f"policy/b{i}"].astype(np.float64)) for i in range(n)]
        limits = JointLimits(**{k: files[f"robot/limits/{k}"] for k in LIMIT_FIELDS})
        robot = Robot(**{k: files[f"robot/{k}"] for k in ROBOT_ARRAY_FIELDS}, limits=limits, name=str(files["robot/name"])).checked()
        platform_fields = {f.name for f in dataclasses.fields(PlatformConfig)}
        config = PlatformConfig.from_dict({k: files[f"platform/{k}"].item() for k in platform_fields})
        prep = ReferencePreprocessing.from_dict(json.loads(str(files["preprocessing"]))) if "preprocessing" in files else ReferencePreprocessing()
        weights = {k.split("/", 1)[1]: float(v) for k, v in files.items() if k.startswith("reward/")}
        base_gains = {k.split("/", 1)[1]: files[k].item() for k in files if k.startswith("base/")}
        missing = sorted({f.name for f in dataclasses.fields(FeedbackWashoutParams)} - set(base_gains)) if base_gains else []
        if missing:
            raise PolicyFileError(f"{path}: a residual policy without base gain(s) {', '.join(missing)}")
        base = FeedbackWashoutParams.from_dict(base_gains) if base_gains else None
        washout, shaping = _shaped_parts(files)
        mirror = (files["mirror/observation_signs"].astype(np.float64), files["mirror/action_signs"].astype(np.float64)) if "mirror/action_signs" in files else None
        source = zlib.decompress(files["compiled/source"].tobytes()).decode() if "compiled/source" in files else None
        compiled_settings = json.loads(str(files["compiled/settings"])) if source is not None else None
        return Policy(layers, str(files["activation"]), str(files["output"]), files["obs_mean"].astype(np.float64),
                      files["obs_std"].astype(np.float64), robot, config, prep, weights, json.loads(str(files["metadata"])), base, washout,
                      shaping, mirror, source, compiled_settings)
    except zlib.error as e:
        raise PolicyFileError(f"{path}: entry 'compiled/source' is not zlib-compressed source ({e})") from None
    except KeyError as e:
        raise PolicyFileError(f"{path}: missing entry {e.args[0]!r} (truncated or not a jaxmca policy file)") from None
    except PolicyFileError as e:
        raise PolicyFileError(e.args[0] if e.args[0].startswith(path) else f"{path}: {e}") from None
    except ValueError as e:  # a field that does not check out (robot, platform, preprocessing)
        raise PolicyFileError(f"{path}: {e}") from None


def _shaped_parts(files: dict):
    """The ``washout/`` and ``shaping/`` entries of a shaped-washout policy file as numbers by field, or (None, None)."""
    parts = [{k.split("/", 1)[1]: float(files[k]) for k in files if k.startswith(prefix + "/")} or None for prefix in ("washout", "shaping")]
    if (parts[0] is None) != (parts[1] is None):
        raise PolicyFileError("a shaped-washout policy needs both its washout/ and its shaping/ entries")
    return tuple(parts)
