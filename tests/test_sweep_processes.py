"""The reward-weight sweep's worker processes: a killed worker leaves its completed trials and a rerun finishes the
study; a study on a journal file."""

import os

ROOT = os.path.join(os.path.dirname(__file__), "..")


def test_killed_worker_leaves_completed_trials_and_a_rerun_finishes(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    import optuna

    config = tmp_path / "ft.toml"
    config.write_text('study_name = "ft"\ntrials = 2\nworkers = 1\npreset = "smoke"\nheartbeat_s = 2\n[pruner]\nkind = "none"\n')
    out = tmp_path / "ft"
    cmd = [sys.executable, "-m", "jaxmca.sweep", "--config", str(config), "--out", str(out)]
    log = open(tmp_path / "worker.log", "w")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    second_trial = out / "trials" / "0001"  # made when trial 1 starts, after trial 0 finished (one worker)
    deadline = time.time() + 1200  # a smoke trial compiles in a subprocess: minutes on a loaded 2-core machine
    while time.time() < deadline and not second_trial.exists() and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)
    assert proc.poll() is None and second_trial.exists(), (tmp_path / "worker.log").read_text()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    log.close()
    url = f"sqlite:///{out / 'study.db'}"
    time.sleep(5)  # past the grace period of the dead worker's heartbeat
    subprocess.run(cmd, cwd=ROOT, check=True, timeout=1800, capture_output=True)
    trials = optuna.load_study(study_name="ft", storage=url).trials
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2  # the requested count, the killed trial not counted twice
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
