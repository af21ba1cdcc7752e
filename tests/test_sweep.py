"""The reward-weight sweep: a smoke sweep with two workers on SQLite, and bad input failing at once."""

import json
import os

import pytest

from jaxmca import sweep, train

ROOT = os.path.join(os.path.dirname(__file__), "..")


def test_smoke_sweep_with_two_workers(tmp_path):
    out = tmp_path / "sweep"
    assert train.main(["--sweep", "--config", os.path.join(ROOT, "sweeps", "smoke.json"), "--out", str(out)]) == 0
    rows = [line for line in (out / "trials.md").read_text().splitlines()[2:]]
    assert len(rows) == 4 and all("| COMPLETE |" in r for r in rows)
    weights = {tuple(r.split("|")[4:7]) for r in rows}
    assert len(weights) == 4  # two workers, four distinct samples
    best = json.loads((out / "best_reward_weights.json").read_text())
    assert train.read_reward_weights(out / "best_reward_weights.json") == train.RewardWeights(**best["reward_weights"])
    for plot in ("optimization_history", "slice", "param_importances"):
        assert (out / f"{plot}.png").stat().st_size > 5_000
    # Rerunning the same study with the same trial count resumes it: nothing more to do.
    assert sweep.main(["--config", os.path.join(ROOT, "sweeps", "smoke.json"), "--out", str(out)]) == 0
    assert len((out / "trials.md").read_text().splitlines()) == 6


def test_bad_sweep_input_fails_before_training(tmp_path):
    with pytest.raises(SystemExit, match="cannot read the sweep config"):
        sweep.main(["--config", str(tmp_path / "missing.json"), "--out", str(tmp_path / "a")])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"trails": 3}))
    with pytest.raises(SystemExit, match="unknown parameter\\(s\\) trails"):
        sweep.main(["--config", str(bad), "--out", str(tmp_path / "b")])
    with pytest.raises(SystemExit, match="cannot be used"):
        sweep.main(["--storage", "sqlite:////nonexistent-dir/x/study.db", "--out", str(tmp_path / "c"), "--preset", "smoke"])
    assert not (tmp_path / "c" / "trials").exists()


def test_killed_worker_leaves_completed_trials_and_a_rerun_finishes(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    import optuna

    config = tmp_path / "ft.json"
    config.write_text(json.dumps({"study_name": "ft", "trials": 3, "workers": 1, "preset": "smoke", "prune": False, "heartbeat_s": 2}))
    out = tmp_path / "ft"
    cmd = [sys.executable, "-m", "jaxmca.sweep", "--config", str(config), "--out", str(out)]
    log = open(tmp_path / "worker.log", "w")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    second_trial = out / "trials" / "0001"  # made when trial 1 starts, after trial 0 finished (one worker)
    deadline = time.time() + 300
    while time.time() < deadline and not second_trial.exists() and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)
    assert proc.poll() is None, (tmp_path / "worker.log").read_text()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    log.close()
    url = f"sqlite:///{out / 'study.db'}"
    time.sleep(5)  # past the grace period of the dead worker's heartbeat
    subprocess.run(cmd, cwd=ROOT, check=True, timeout=600, capture_output=True)
    trials = optuna.load_study(study_name="ft", storage=url).trials
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 3  # the requested count, the killed trial not counted twice
    assert any(t.state == optuna.trial.TrialState.FAIL for t in trials)  # the killed trial, marked failed


def test_sweep_on_a_journal_file(tmp_path):
    """In a subprocess: training runs in float32 (this test session runs JAX in float64)."""
    import subprocess
    import sys

    journal = tmp_path / "study.log"
    args = ["--storage", f"journal:{journal}", "--preset", "smoke", "--trials", "1", "--out", str(tmp_path / "j")]
    subprocess.run([sys.executable, "-m", "jaxmca.sweep", *args], cwd=ROOT, check=True, timeout=600, capture_output=True)
    assert journal.stat().st_size > 0
    assert "| COMPLETE |" in (tmp_path / "j" / "trials.md").read_text()
