"""The reward-weight sweep: a smoke sweep with two workers on SQLite, the perception score as the objective, a
diverging trial, and bad input failing at once (worker processes: ``test_sweep_processes.py``; PostgreSQL:
``test_sweep_postgres.py``, files of their own so that CI's workers, one file each, run the slow sweeps side by side)."""

import dataclasses
import json
import os
import re

import pytest

from jaxmca import sweep, train, training
from jaxmca.cueing import RewardWeights

ROOT = os.path.join(os.path.dirname(__file__), "..")
SMOKE = os.path.join(ROOT, "sweeps", "smoke.toml")


def test_smoke_sweep_with_two_workers(tmp_path):
    out = tmp_path / "sweep"
    assert train.main(["--sweep", "--config", SMOKE, "--out", str(out)]) == 0
    rows = [line for line in (out / "trials.md").read_text().splitlines()[2:]]
    assert len(rows) == 4 and all("| COMPLETE |" in r for r in rows)
    weights = {tuple(r.split("|")[4:7]) for r in rows}
    assert len(weights) == 4  # two workers, four distinct samples
    best = json.loads((out / "best_reward_weights.json").read_text())
    assert training.read_reward_weights(out / "best_reward_weights.json") == RewardWeights(**best["reward_weights"])
    for plot in ("optimization_history", "slice", "param_importances"):
        assert (out / f"{plot}.png").stat().st_size > 5_000
    validation = (out / "best_validation.md").read_text()
    assert f"# Trial {best['trial']} " in validation and validation.count("| normal_") == 4 and "drive_segment40" in validation
    # Rerunning the same study with the same trial count resumes it: nothing more to do.
    assert sweep.main(["--config", SMOKE, "--out", str(out)]) == 0
    assert len((out / "trials.md").read_text().splitlines()) == 6


def fails_naming(capsys, argv, message):
    """``sweep.main(argv)`` exits 2 with an error line matching ``message``."""
    assert sweep.main(argv) == 2
    assert re.search(message, capsys.readouterr().err)


def test_bad_sweep_input_fails_before_training(tmp_path, capsys):
    with pytest.raises(sweep.SweepError, match="missing.toml: cannot read the sweep config"):
        sweep.SweepConfig.from_file(str(tmp_path / "missing.toml"))
    fails_naming(capsys, ["--config", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "a")], "error: .*missing.toml: cannot read")
    cases = {
        'trials = 3\nworkers = = 2\n': r"syntax.toml: cannot read the sweep config: .*line 2",
        'trails = 3\n': r"unknown parameter\(s\) trails",
        '[search_space]\nlambda_f = [0.1, 10.0]\n': r"\[search_space\] unknown parameter 'lambda_f'",
        '[search_space]\nf = [10.0, 0.1]\n': r"\[search_space\] f = \[10.0, 0.1\]: expected \[low, high\]",
        '[pruner]\nkind = "asha"\n': r"\[pruner\] kind = 'asha'",
        '[pruner]\nkind = "median"\nwarmup = 3\n': r"\[pruner\] unknown option\(s\) warmup",
        '[training]\nnum_envz = 8\n': r"\[training\] / preset: .*num_envz",
        'training_seeds = []\n': r"'training_seeds' = \[\]: expected a non-empty list",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = tmp_path / ("syntax.toml" if i == 0 else f"bad{i}.toml")
        path.write_text(text)
        fails_naming(capsys, ["--config", str(path), "--out", str(tmp_path / f"out{i}")], message)
        assert not (tmp_path / f"out{i}").exists()
    for url in ("sqlite:////nonexistent-dir/x/study.db", "postgresql+psycopg2://nobody@127.0.0.1:1/none"):
        fails_naming(capsys, ["--storage", url, "--out", str(tmp_path / "c"), "--preset", "smoke"], "cannot be used")
        assert not (tmp_path / "c" / "trials").exists()


def test_search_space_may_hold_ppo_knobs(tmp_path, monkeypatch):
    """A PPOConfig field in the search space reaches the trial's training config; weights not searched keep
    defaults; a trial trains once per training seed and scores their mean."""
    import optuna

    seen = {}

    def fake_run(run_dir, config, weights, seed, **kwargs):
        seen.update(config=config, weights=weights)
        seen.setdefault("seeds", []).append(seed)
        return {"selection_J": float(seed)}

    monkeypatch.setattr(training, "run", fake_run)
    config = sweep.SweepConfig(preset="smoke", training={"num_timesteps": 1234}, training_seeds=[3, 8],
                               search_space={"omega": [1.0, 2.0], "learning_rate": [1e-4, 1e-3], "unroll_length": [4, 16]}).checked()
    study = optuna.create_study()
    study.optimize(lambda t: sweep.objective(t, config, str(tmp_path)), n_trials=1)
    params = study.best_trial.params
    assert seen["config"].learning_rate == params["learning_rate"] and seen["config"].unroll_length == params["unroll_length"]
    assert isinstance(params["unroll_length"], int) and seen["config"].num_timesteps == 1234
    assert seen["weights"] == RewardWeights(omega=params["omega"])
    assert seen["seeds"] == [3, 8] and study.best_value == 5.5  # one run per training seed, scored by the mean


def test_a_sweep_on_the_perception_score_scores_trials_by_it(tmp_path, monkeypatch):
    """``selection = "perceived"`` in [training] reaches the trial's PPO config, and the trial is scored by the
    runs' ``selection`` (their best perception score), not by their J."""
    import optuna

    def fake_run(run_dir, config, weights, seed, **kwargs):
        assert config.selection == "perceived"
        return {"selection_J": -3.0, "selection_perceived_error": 0.5 + seed, "selection": 0.5 + seed}

    monkeypatch.setattr(training, "run", fake_run)
    config = sweep.SweepConfig.from_file(os.path.join(ROOT, "sweeps", "reward_weights_perceived.toml"))
    study = optuna.create_study()
    study.optimize(lambda t: sweep.objective(t, dataclasses.replace(config, training_seeds=[0, 1]), str(tmp_path)), n_trials=1)
    assert study.best_value == 1.0  # mean of 0.5 and 1.5


def test_a_diverging_trial_is_recorded_as_failed_and_the_study_goes_on(tmp_path, monkeypatch):
    import optuna

    calls = []

    def run_diverging_first(run_dir, config, weights, seed, **kwargs):
        calls.append(run_dir)
        if len(calls) == 1:
            raise FloatingPointError("training diverged: non-finite network or normaliser parameters at step 3072")
        return {"selection_J": 1.0}

    monkeypatch.setattr(training, "run", run_diverging_first)
    config = sweep.SweepConfig(study_name="diverging", trials=2, preset="smoke", training_seeds=[0]).checked()
    sweep._worker(config, str(tmp_path), 0, 3)
    trials = optuna.load_study(study_name="diverging", storage=sweep.storage_url(config, str(tmp_path))).trials
    assert [t.state for t in trials] == [optuna.trial.TrialState.FAIL, optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.COMPLETE]
    assert "non-finite network" in trials[0].user_attrs["fail_reason"]
