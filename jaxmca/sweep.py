"""The reward-weight sweep: Optuna TPE over lambda_f, lambda_omega, lambda_r, each trial a training run.

    python -m jaxmca.train --sweep --config sweeps/reward_weights.toml --workers 2
    python -m jaxmca.train --sweep --config sweeps/smoke.toml --out runs/sweeps/smoke
    python -m jaxmca.train --sweep --config sweeps/reward_weights.toml --storage postgresql+psycopg2://user@host/db  # on every machine

The TOML config holds the search space (log-uniform ranges), the per-trial preset and budget, the
training seeds, the sampler seed and the pruner; the command line overrides trials, workers, study,
storage, preset, steps. Each trial trains an agent with its weights once per training seed
(``jaxmca.training.run``, the same code path as training), reports the selection figure (the test drive
and the robustness bank, ``training.selection_key``: J, or the perception score with ``selection =
"perceived"`` in the config's ``[training]`` table) at every evaluation (so the pruner can stop bad
trials early) and returns the mean over the seeds of the best checkpoint's selection figure. A
diverging trial (non-finite parameters) is recorded as failed with the reason; the study goes on.

Storage: an SQLite file in the sweep folder by default, any Optuna RDB URL (``--storage``: PostgreSQL,
MySQL), or a journal file (``--storage journal:PATH``, no heartbeats); rerunning with the same study
name resumes it and runs only the missing trials. ``--workers K`` runs K processes on this machine
sharing the study, each with XLA limited to one CPU thread; the same command on another machine with
the same URL adds workers there. A worker that dies mid-trial leaves the finished trials intact; its
trial stops sending heartbeats, is marked failed after ``2 * heartbeat_s`` and is retried once, and a
rerun of the study finishes the requested number of trials.

Results in the sweep folder: ``best_reward_weights.json`` (for ``python -m jaxmca.train
--reward-weights``), ``trials.md`` (a table of all trials), ``best_validation.md`` (the best trial's
policies on the validation drives against zero motion), and Optuna's plots (optimisation history,
parameter importances, slice) as PNG. ``optuna-dashboard <storage URL>`` browses the study live.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import glob
import json
import math
import multiprocessing
import os
import socket
import sys
import tomllib
import zlib

import numpy as np

from jaxmca.files import write_json, write_text

DEFAULT_SEARCH_SPACE = {"f": (0.1, 10.0), "omega": (0.1, 50.0), "r": (0.05, 20.0)}
"""Log-uniform ranges of the reward weights (lambda_f per m/s^2, lambda_omega per rad/s, lambda_r per m)."""

class SweepError(ValueError):
    """A sweep config or storage that cannot be used; the message names the file or URL and the field."""


PRUNERS = {"median": {"n_startup_trials", "n_warmup_steps"}, "hyperband": {"min_resource", "reduction_factor"}, "none": set()}
"""Pruner kinds and the options each takes (Optuna's MedianPruner, HyperbandPruner, NopPruner)."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: the search space, what to train per trial, the sampler seed, the pruner, the storage.

    ``search_space`` maps a reward weight (``f``, ``omega``, ``r``) or a numeric PPOConfig field to a
    log-uniform ``(low, high)`` range; ``training`` holds PPOConfig overrides of ``preset`` (the per-trial
    budget, e.g. ``num_timesteps``). ``seed`` seeds the workers' TPE samplers (see ``sampler_seed``).
    Each trial trains once per entry of ``training_seeds`` and scores the mean of their best checkpoints' selection J
    (PPO on this task is seed-sensitive: one run may find washout where another drifts into the limits). ``pruner`` is ``{"kind": "median" | "hyperband" | "none", ...its options}``.
    """

    study_name: str = "reward_weights"
    trials: int = 20
    workers: int = 1
    preset: str = "default"
    training: dict = dataclasses.field(default_factory=dict)
    search_space: dict = dataclasses.field(default_factory=lambda: dict(DEFAULT_SEARCH_SPACE))
    seed: int = 0
    training_seeds: tuple = (0,)
    pruner: dict = dataclasses.field(default_factory=lambda: {"kind": "median", "n_startup_trials": 2, "n_warmup_steps": 1})
    storage: str | None = None  # default: sqlite:///<out>/study.db
    heartbeat_s: int = 30  # a RUNNING trial without a heartbeat for 2x this is failed and retried once

    def checked(self, source: str = "sweep config") -> "SweepConfig":
        """This config, or ``SweepError`` naming ``source`` and the offending field."""
        from jaxmca.cueing import RewardWeights
        from jaxmca.ppo import PPOConfig, preset

        def fail(message):
            raise SweepError(f"{source}: {message}")

        if self.trials < 1 or self.workers < 1:
            fail(f"'trials' ({self.trials}) and 'workers' ({self.workers}) must be >= 1")
        if not self.training_seeds or not all(isinstance(s, int) for s in self.training_seeds):
            fail(f"'training_seeds' = {self.training_seeds!r}: expected a non-empty list of integers")
        try:
            preset(self.preset, **self.training)
        except (TypeError, ValueError) as e:
            fail(f"[training] / preset: {e}")
        ppo_numeric = {f.name for f in dataclasses.fields(PPOConfig) if f.type in ("int", "float", "float | None")}
        searchable = {f.name for f in dataclasses.fields(RewardWeights)} | ppo_numeric
        if not self.search_space:
            fail("[search_space] is empty")
        for name, bounds in self.search_space.items():
            if name not in searchable:
                fail(f"[search_space] unknown parameter {name!r}; known: {', '.join(sorted(searchable))}")
            if not (isinstance(bounds, (list, tuple)) and len(bounds) == 2 and 0 < bounds[0] < bounds[1]):
                fail(f"[search_space] {name} = {bounds!r}: expected [low, high] with 0 < low < high (log-uniform)")
        kind = self.pruner.get("kind")
        if kind not in PRUNERS:
            fail(f"[pruner] kind = {kind!r}: choose one of {', '.join(PRUNERS)}")
        unknown = sorted(set(self.pruner) - {"kind"} - PRUNERS[kind])
        if unknown:
            fail(f"[pruner] unknown option(s) {', '.join(unknown)} for kind {kind!r}")
        return self

    @classmethod
    def from_file(cls, path: str) -> "SweepConfig":
        """Read a TOML sweep config (``sweeps/*.toml``); any error names the file (and line, for syntax)."""
        try:
            with open(path, "rb") as f:
                values = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise SweepError(f"{path}: cannot read the sweep config: {e}") from None
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise SweepError(f"{path}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
        return cls(**values).checked(path)


def make_pruner(spec: dict):
    import optuna

    options = {k: v for k, v in spec.items() if k != "kind"}
    return {"median": optuna.pruners.MedianPruner, "hyperband": optuna.pruners.HyperbandPruner,
            "none": optuna.pruners.NopPruner}[spec["kind"]](**options)


def storage_url(config: SweepConfig, out_dir: str) -> str:
    return config.storage or f"sqlite:///{os.path.abspath(os.path.join(out_dir, 'study.db'))}"


def sampler_seed(seed: int, worker: int) -> int:
    """The TPE seed of worker ``worker`` on this host: reproducible here, distinct across workers and hosts."""
    return zlib.crc32(f"{seed}:{socket.gethostname()}:{worker}".encode())


def open_study(config: SweepConfig, out_dir: str, worker: int = 0):
    """Create or load the study; fails at once with a clear message if the storage cannot be reached.
    Each worker samples with its own seed (from ``seed``, this host's name and ``worker``), so workers
    here and on other machines do not repeat each other's samples."""
    import optuna

    url = storage_url(config, out_dir)
    try:
        if url.startswith("journal:"):  # a journal file: many processes, no database server
            from optuna.storages.journal import JournalFileBackend

            storage = optuna.storages.JournalStorage(JournalFileBackend(url[len("journal:"):]))
        else:
            storage = optuna.storages.RDBStorage(
                url,
                heartbeat_interval=config.heartbeat_s,
                grace_period=2 * config.heartbeat_s,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1),
            )
        return optuna.create_study(
            study_name=config.study_name,
            storage=storage,
            direction="minimize",
            sampler=optuna.samplers.TPESampler(seed=sampler_seed(config.seed, worker)),
            pruner=make_pruner(config.pruner),
            load_if_exists=True,
        )
    except Exception as e:  # noqa: BLE001  (any storage backend's connection error)
        raise SweepError(f"storage {url!r} cannot be used: {type(e).__name__}: {e}") from None


def reward_weights(params: dict):
    """The RewardWeights of a trial's parameters (weights not searched keep their defaults)."""
    from jaxmca.cueing import RewardWeights

    return RewardWeights(**{f.name: params[f.name] for f in dataclasses.fields(RewardWeights) if f.name in params})


def objective(trial, config: SweepConfig, out_dir: str) -> float:
    import optuna

    from jaxmca import training
    from jaxmca.cueing import RewardWeights
    from jaxmca.ppo import PPOConfig, preset

    weight_names = {f.name for f in dataclasses.fields(RewardWeights)}
    int_fields = {f.name for f in dataclasses.fields(PPOConfig) if f.type == "int"}
    sampled = {name: trial.suggest_int(name, int(lo), int(hi), log=True) if name in int_fields
               else trial.suggest_float(name, lo, hi, log=True) for name, (lo, hi) in config.search_space.items()}
    weights = reward_weights(sampled)
    overrides = config.training | {k: v for k, v in sampled.items() if k not in weight_names}

    def fail(error):  # recorded with the trial; the study catches it and goes on
        trial.set_user_attr("fail_reason", f"{type(error).__name__}: {error}")
        raise error

    try:
        ppo_config = preset(config.preset, **overrides)
    except ValueError as e:  # a sampled PPO config that is invalid
        fail(e)

    def report(run_index, step, selection):
        trial.report(selection, run_index * ppo_config.num_timesteps + step)  # the seeds' runs, one after another
        if trial.should_prune():
            raise optuna.TrialPruned(f"selection {ppo_config.selection} {selection:.3f} at step {step} of training seed {config.training_seeds[run_index]}")

    trial_dir = os.path.join(out_dir, "trials", f"{trial.number:04d}")
    trial.set_user_attr("run_dir", trial_dir)
    best_js = []
    for run_index, seed in enumerate(config.training_seeds):
        try:
            summary = training.run(os.path.join(trial_dir, f"seed{seed}"), ppo_config, weights, seed, progress=False,
                                on_evaluation=functools.partial(report, run_index))
        except FloatingPointError as e:  # diverged
            fail(e)
        best_js.append(float(summary.get("selection", summary["selection_J"])))
        trial.set_user_attr("selection_per_seed", best_js)
    return float(np.mean(best_js))


def _finished(study) -> int:
    import optuna

    return sum(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED) for t in study.trials)


def _worker(config: SweepConfig, out_dir: str, worker: int, n_trials: int) -> None:
    """One worker process: run its share of the trials (failed trials are recorded and skipped)."""
    import optuna

    study = open_study(config, out_dir, worker)
    # Workers on other machines share the study: stop once it holds the requested number of finished trials.
    enough = optuna.study.MaxTrialsCallback(config.trials, states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED))
    study.optimize(lambda t: objective(t, config, out_dir), n_trials=n_trials, catch=(FloatingPointError, ValueError), callbacks=[enough])


def _single_threaded_env() -> None:
    # Two workers on a 2-core machine: each XLA runtime on one thread, so they do not oversubscribe.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()


def run_sweep(config: SweepConfig, out_dir: str) -> dict:
    """Run the sweep (``config.workers`` processes) and write its results; returns the best trial."""
    os.makedirs(out_dir, exist_ok=True)
    remaining = max(config.trials - _finished(open_study(config, out_dir)), 0)  # fails early on bad storage
    shares = [remaining // config.workers + (i < remaining % config.workers) for i in range(config.workers)]
    if config.workers == 1:
        _worker(config, out_dir, 0, shares[0])
    else:
        context = multiprocessing.get_context("spawn")
        procs = [context.Process(target=_spawned_worker, args=(config, out_dir, i, n)) for i, n in enumerate(shares) if n]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
    return write_results(config, out_dir)


def _spawned_worker(config: SweepConfig, out_dir: str, worker: int, n_trials: int) -> None:
    _single_threaded_env()
    _worker(config, out_dir, worker, n_trials)


def write_results(config: SweepConfig, out_dir: str) -> dict:
    """best_reward_weights.json, trials.md and the plots, from the study as stored."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.visualization import matplotlib as ovm

    from jaxmca.ppo import preset

    study = open_study(config, out_dir)
    best = study.best_trial
    selection = preset(config.preset, **config.training).selection
    result = {"trial": best.number, "selection": selection, "selection_value": best.value, "params": best.params,
              "reward_weights": dataclasses.asdict(reward_weights(best.params))}
    write_json(os.path.join(out_dir, "best_reward_weights.json"), result)
    names = list(config.search_space)
    lines = [f"| trial | state | selection ({selection}) | " + " | ".join(names) + " | note |", "|---" * (len(names) + 4) + "|"]
    for t in study.trials:
        value = "" if t.value is None or not math.isfinite(t.value) else f"{t.value:.3f}"
        params = " | ".join(f"{t.params[n]:.3g}" if n in t.params else "" for n in names)
        per_seed = t.user_attrs.get("selection_per_seed", [])
        note = t.user_attrs.get("fail_reason", "") or (f"per seed: {', '.join(f'{j:.3f}' for j in per_seed)}" if len(per_seed) > 1 else "")
        lines.append(f"| {t.number} | {t.state.name} | {value} | {params} | {note} |")
    write_text(os.path.join(out_dir, "trials.md"), "\n".join(lines) + "\n")
    write_best_validation(best, os.path.join(out_dir, "best_validation.md"), selection)
    completed = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    plots = {"optimization_history": ovm.plot_optimization_history, "slice": ovm.plot_slice}
    if len(completed) >= 2:
        plots["param_importances"] = ovm.plot_param_importances
    for name, plot in plots.items():
        plot(study)
        plt.gcf().set_size_inches(9, 5)
        plt.tight_layout()
        plt.savefig(os.path.join(out_dir, f"{name}.png"), dpi=100)
        plt.close("all")
    return result


def write_best_validation(best, path: str, selection: str = "J") -> None:
    """The best trial's policies (one per training seed) on the validation drives and the real one,
    against zero motion: the sweep scores the test drive only, and a checkpoint picked by it can fail
    elsewhere."""
    from jaxmca.shaped_mca import load_mca
    from jaxmca.validation import evaluate

    policies = sorted(glob.glob(os.path.join(best.user_attrs.get("run_dir", ""), "seed*", "policy.npz")))
    if not policies:
        return
    logs = evaluate.drives(None)
    sections = [f"# Trial {best.number} (mean best selection {selection} {best.value:.3f}) on the validation drives\n"]
    for policy in policies:
        rows = evaluate.evaluate(load_mca(policy), logs)
        better = sum(r["J"] < r["J_zero_motion"] for r in rows)
        sections.append(f"## {os.path.relpath(policy, os.path.dirname(path))}: better than zero motion on {better} of {len(rows)}\n\n{evaluate.table(rows)}\n")
    write_text(path, "\n".join(sections))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.train --sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None, help="TOML sweep config (sweeps/reward_weights.toml, sweeps/smoke.toml)")
    parser.add_argument("--out", default=None, help="sweep folder (default: runs/sweeps/<study>)")
    parser.add_argument("--trials", type=int, default=None, help="trials the study should have finished")
    parser.add_argument("--workers", type=int, default=None, help="worker processes on this machine")
    parser.add_argument("--study", default=None, help="study name (rerun the same name to resume)")
    parser.add_argument("--storage", default=None, help="Optuna RDB URL or journal:PATH (default: SQLite in --out)")
    parser.add_argument("--preset", default=None, help="PPO preset per trial")
    parser.add_argument("--steps", type=int, default=None, help="environment steps per trial")
    args = parser.parse_args(argv)
    try:
        config = SweepConfig.from_file(args.config) if args.config else SweepConfig()
        cli = {"trials": args.trials, "workers": args.workers, "preset": args.preset, "storage": args.storage, "study_name": args.study}
        config = dataclasses.replace(config, **{k: v for k, v in cli.items() if v is not None})
        if args.steps is not None:
            config = dataclasses.replace(config, training=config.training | {"num_timesteps": args.steps})
        config = config.checked("command line" if args.config is None else f"{args.config} (with the command line)")
        out = args.out or os.path.join("runs", "sweeps", config.study_name)
        result = run_sweep(config, out)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
