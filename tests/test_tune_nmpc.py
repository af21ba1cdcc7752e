"""The NMPC tuning: a tiny study runs the defaults first and keeps the best trial; the shipped files are
envelope NMPCs that hold the reference, at a horizon of at least 2.4 s; a bad file is named."""

import json

import numpy as np
import pytest

from jaxmca.baselines import tune_nmpc
from jaxmca.baselines.tune_washout import objective_value
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.platform import PlatformConfig
from jaxmca.robot import kr500


def test_a_tiny_study_tries_the_defaults_first_and_keeps_the_best():
    t = np.arange(0.0, 2.0, 0.012)
    windows = np.zeros((2, len(t), 6))
    windows[:, :, 2] = GRAVITY_M_S2
    windows[0, :, 0] = -3.0 * np.clip(t - 0.3, 0.0, 0.5) / 0.5  # a braking
    windows[1, :, 1] = 2.0 * np.sin(2.0 * t)  # a sway
    settings = tune_nmpc.BASE.replace(horizon_stages=15)
    result = tune_nmpc.tune(windows, kr500(), PlatformConfig(), trials=2, objective="perceived", workers=1, progress=False, base=settings)
    assert len(result["trials"]) == 2 and result["trials"][0]["params"]["omega_weight"] == settings.omega_weight
    assert result["after"] == min(t["value"] for t in result["trials"]) <= result["before"] == result["trials"][0]["value"]
    assert result["params"].envelope and result["params"].preview == "hold" and result["params"].horizon_stages == 15
    scores = tune_nmpc.scores_per_window(kr500(), PlatformConfig(), result["params"], windows, 1)
    assert objective_value(scores, "perceived") == pytest.approx(result["after"])  # the record's value is the objective
    assert not scores["exits"].any()


@pytest.mark.parametrize("path", [tune_nmpc.TUNED_FELT, tune_nmpc.TUNED_FELT_PHYSICAL, tune_nmpc.TUNED_J])
def test_the_shipped_nmpcs_keep_the_envelope_and_know_only_the_present(path):
    settings = tune_nmpc.load_tuned(path)
    assert settings.envelope and settings.preview == "hold"
    assert settings.horizon_stages * settings.stage_steps * PlatformConfig().dt_s >= 2.4 - 1e-9
    with open(path) as f:
        record = json.load(f)
    assert record["train_subset"]["after"]["exits"] == 0 and "training split" in record["provenance"]["data"]


def test_a_bad_file_is_named(tmp_path):
    bad = tmp_path / "nmpc.json"
    bad.write_text(json.dumps({"params": {"omega_weight": "heavy"}}))
    with pytest.raises(ValueError, match="nmpc.json: not a tuned-NMPC file"):
        tune_nmpc.load_tuned(str(bad))
