"""The reward-weight sweep: Optuna TPE over lambda_f, lambda_omega, lambda_r, each trial a training run.

    python -m jaxmca.sweep --out sweeps/default --trials 20 --workers 2 [--preset default] [--steps N]
    python -m jaxmca.sweep --config sweeps/smoke.json --out sweeps/smoke

Each trial trains an agent with its weights (``jaxmca.train.run``, the same code path as training),
reports the test J at every evaluation (a MedianPruner stops bad trials early) and returns its best
test J. A diverging trial (NaN) is recorded as failed with the reason; the study goes on. Storage:
an SQLite file in the sweep folder by default, any Optuna RDB URL (``--storage``), or a journal file
(``--storage journal:PATH``, no heartbeats); rerunning with the same study name resumes it. ``--workers K`` runs K processes on this machine sharing the study, each
with XLA limited to one CPU thread. A worker that dies mid-trial leaves the finished trials intact;
its trial stops sending heartbeats, is marked failed after ``2 * heartbeat_s`` and is retried once,
and a rerun of the study finishes the requested number of trials.

Results in the sweep folder: ``best_reward_weights.json`` (for ``python -m jaxmca.train
--reward-weights``), ``trials.md`` (a table of all trials), and Optuna's plots (optimisation history,
parameter importances, slice) as PNG. ``optuna-dashboard sqlite:///<folder>/study.db`` browses it live.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import os
import sys

SEARCH_SPACE = {"f": (0.1, 10.0), "omega": (0.1, 50.0), "r": (0.05, 20.0)}
"""Log-uniform ranges of the reward weights (per m/s^2, per rad/s, per m)."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A sweep: what to train per trial and how many trials."""

    study_name: str = "reward_weights"
    trials: int = 20
    workers: int = 1
    preset: str = "default"
    steps: int | None = None
    seed: int = 0
    storage: str | None = None  # default: sqlite:///<out>/study.db
    prune: bool = True  # MedianPruner on the test J reported at every evaluation
    heartbeat_s: int = 30  # a RUNNING trial without a heartbeat for 2x this is failed and retried once

    @classmethod
    def from_file(cls, path: str) -> "SweepConfig":
        try:
            with open(path) as f:
                values = json.load(f)
        except (OSError, json.JSONDecodeError) as e:
            raise SystemExit(f"error: {path}: cannot read the sweep config: {e}") from None
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise SystemExit(f"error: {path}: unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
        return cls(**values)


def storage_url(config: SweepConfig, out_dir: str) -> str:
    return config.storage or f"sqlite:///{os.path.abspath(os.path.join(out_dir, 'study.db'))}"


def open_study(config: SweepConfig, out_dir: str, worker: int = 0):
    """Create or load the study; fails at once with a clear message if the storage cannot be reached.
    Each worker samples with its own seed (``seed + worker``), so workers do not repeat each other."""
    import optuna

    pruner = optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=1) if config.prune else optuna.pruners.NopPruner()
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
                failed_trial_callback=optuna.storages.RetryFailedTrialCallback(max_retry=1),
            )
        return optuna.create_study(
            study_name=config.study_name,
            storage=storage,
            direction="minimize",
            sampler=optuna.samplers.TPESampler(seed=config.seed + worker),
            pruner=pruner,
            load_if_exists=True,
        )
    except Exception as e:  # noqa: BLE001  (any storage backend's connection error)
        raise SystemExit(f"error: storage {url!r} cannot be used: {type(e).__name__}: {e}") from None


def objective(trial, config: SweepConfig, out_dir: str) -> float:
    import optuna

    from jaxmca import train
    from jaxmca.cueing import RewardWeights
    from jaxmca.ppo import preset

    weights = RewardWeights(**{k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in SEARCH_SPACE.items()})
    overrides = {} if config.steps is None else {"num_timesteps": config.steps}

    def report(step, test_j):
        trial.report(test_j, step)
        if trial.should_prune():
            raise optuna.TrialPruned(f"test J {test_j:.3f} at step {step}")

    run_dir = os.path.join(out_dir, "trials", f"{trial.number:04d}")
    try:
        summary = train.run(run_dir, preset(config.preset, **overrides), weights, config.seed, progress=False, on_evaluation=report)
    except FloatingPointError as e:
        trial.set_user_attr("fail_reason", str(e))
        raise
    trial.set_user_attr("run_dir", run_dir)
    return float(summary["test_J"])


def _finished(study) -> int:
    import optuna

    return sum(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED) for t in study.trials)


def _worker(config: SweepConfig, out_dir: str, worker: int, n_trials: int) -> None:
    """One worker process: run its share of the trials (failed trials are recorded and skipped)."""
    study = open_study(config, out_dir, worker)
    study.optimize(lambda t: objective(t, config, out_dir), n_trials=n_trials, catch=(FloatingPointError,))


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

    study = open_study(config, out_dir)
    best = study.best_trial
    result = {"trial": best.number, "test_J": best.value, "reward_weights": best.params}
    with open(os.path.join(out_dir, "best_reward_weights.json"), "w") as f:
        json.dump(result, f, indent=2)
    lines = ["| trial | state | test J | f | omega | r | note |", "|---|---|---|---|---|---|---|"]
    for t in study.trials:
        p = t.params
        value = "" if t.value is None or not math.isfinite(t.value) else f"{t.value:.3f}"
        note = t.user_attrs.get("fail_reason", "")
        lines.append(f"| {t.number} | {t.state.name} | {value} | {p.get('f', 0):.3g} | {p.get('omega', 0):.3g} | {p.get('r', 0):.3g} | {note} |")
    with open(os.path.join(out_dir, "trials.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxmca.sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=None, help="JSON file with SweepConfig fields")
    parser.add_argument("--out", default="sweeps/default")
    parser.add_argument("--trials", type=int, default=None)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--preset", default=None)
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--storage", default=None, help="Optuna storage URL (default: SQLite in --out)")
    parser.add_argument("--study-name", default=None)
    args = parser.parse_args(argv)
    config = SweepConfig.from_file(args.config) if args.config else SweepConfig()
    cli = {"trials": args.trials, "workers": args.workers, "preset": args.preset, "steps": args.steps, "storage": args.storage, "study_name": args.study_name}
    config = dataclasses.replace(config, **{k: v for k, v in cli.items() if v is not None})
    from jaxmca.ppo import PRESETS

    if config.preset not in PRESETS:
        raise SystemExit(f"error: unknown preset {config.preset!r}; choose one of {', '.join(PRESETS)}")
    print(json.dumps(run_sweep(config, args.out), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
