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
