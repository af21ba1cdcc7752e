"""The comparison report (python -m jaxmca.validate) and the amplitude ratio."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxmca import metrics
from jaxmca.baselines.zero_motion import zero_motion
from jaxmca.reference.cuelog import CueLog, read_csv, write_csv
from jaxmca.reference.datasets import REAL_DRIVE
from jaxmca.reference.preprocessing import ReferencePreprocessing
from jaxmca.validation import nmpc_runs, validate


def test_amplitude_ratio_is_the_gain_of_felt_on_reference(rng):
    ref = rng.normal(size=(500, 6))
    np.testing.assert_allclose(metrics.amplitude_ratio(ref, 0.5 * ref + 3.0), 0.5, rtol=1e-12)
    np.testing.assert_allclose(metrics.amplitude_ratio(ref, np.zeros_like(ref)), 0.0, atol=1e-15)
    np.testing.assert_allclose(metrics.pcc(ref, 0.01 * ref), 1.0)  # what PCC alone cannot tell


@pytest.fixture(scope="module")
def short_drive(tmp_path_factory):
    log = read_csv(REAL_DRIVE)
    keep = log.time_s <= 4.0
    path = tmp_path_factory.mktemp("drive") / "short.csv"
    write_csv(path, CueLog(log.time_s[keep], log.f_m_s2[keep], log.omega_rad_s[keep], name="short"))
    return path


def test_validate_compares_all_mcas_on_a_user_drive(short_drive, tmp_path, capsys, monkeypatch):
    out, cache = tmp_path / "report", tmp_path / "cache"
    nmpc = ["--nmpc-horizon", "25", "--cache", str(cache), "--workers", "1"]  # a short horizon: 1.2 s
    assert validate.main(["--mca", "drl,cw,cw_felt,nmpc,nmpc_free,zero", "--data", str(short_drive), "--out", str(out)] + nmpc) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["mcas"] == ["drl", "cw", "cw_felt", "nmpc", "nmpc_free", "zero"] and [r["drive"] for r in report["rows"]] == ["short.csv"]
    settings = report["nmpc_settings"]
    assert settings["nmpc"]["envelope"] and settings["nmpc"]["preview"] == "hold" and settings["nmpc"]["horizon_stages"] == 25
    assert settings["nmpc"]["perceived_weight"] > 0.0  # the default NMPC pays for what the driver perceives
    assert not settings["nmpc_free"]["envelope"] and settings["nmpc_free"]["preview"] == "full"
    from jaxmca.reference.cuelog import resample

    ref = ReferencePreprocessing().apply(resample(read_csv(short_drive))).cues
    zero = report["rows"][0]["mca"]["zero"]
    assert zero["J"] == pytest.approx(float(metrics.objective(ref, zero_motion(ref))))  # independent of the MCA code
    assert zero["amplitude"] == pytest.approx([0.0] * 6, abs=1e-9)
    assert zero["envelope_margin_min"] == pytest.approx(1.0)  # held at neutral
    assert zero["perceived_error"] == pytest.approx(1.0, abs=1e-9) and zero["false_cues"] == pytest.approx([0.0] * 6, abs=1e-9)
    assert zero["tilt_max_deg"] == pytest.approx(0.0, abs=1e-6) and zero["head_excursion_max_m"] == pytest.approx(0.0, abs=1e-9)
    for name in ("drl", "cw", "cw_felt", "nmpc", "nmpc_free"):
        row = report["rows"][0]["mca"][name]
        assert np.isfinite(row["J"]) and np.isfinite(row["perceived_error"]) and len(row["pcc"]) == 6 and len(row["false_cues"]) == 6
        assert report["timing_ms"][name]["steps"] == len(ref)
        assert row["envelope_exits"] == 0 and 0.0 < row["envelope_margin_min"] <= 1.0
    assert set(report["summary"]["wilcoxon"]) == set(report["summary"]["wilcoxon_perceived"]) == {"cw", "cw_felt", "nmpc", "nmpc_free", "zero"}
    solves = report["rows"][0]["mca"]["nmpc"]["solves"]
    assert solves["solves"] == -(-len(ref) // 4) and solves["failed"] == 0 and solves["fallback_brake"] == 0
    assert report["rows"][0]["mca"]["nmpc"]["J"] < zero["J"]
    text = (out / "report.md").read_text()
    assert "| short.csv |" in text and "Wilcoxon" in text and "CW (perception-tuned)" in text and "Perception score per drive" in text
    assert "NMPC (envelope, hold) solves (it holds the current reference over its horizon" in text
    assert "NMPC (no envelope, full preview) solves (it knows the future reference" in text
    for kind in ("cues", "head", "joints"):
        assert (out / f"short_{kind}.png").stat().st_size > 10_000
    assert (out / "felt_f_xy.png").stat().st_size > 10_000
    assert "# Validation report" in capsys.readouterr().out
    # A rerun takes the NMPC from the cache: nothing is solved again, the figures are the same.
    monkeypatch.setattr(nmpc_runs, "_run", lambda job: pytest.fail("the NMPC solved again despite the cache"))
    assert len(list(cache.iterdir())) == 2
    assert validate.main(["--mca", "nmpc", "--data", str(short_drive), "--out", str(tmp_path / "again")] + nmpc) == 0
    again = json.loads((tmp_path / "again" / "report.json").read_text())["rows"][0]["mca"]["nmpc"]
    assert again["J"] == report["rows"][0]["mca"]["nmpc"]["J"] and again["solves"] == solves
    assert validate.main(["--mca", "drl,cw", "--supervisor", "--data", str(short_drive), "--out", str(tmp_path / "supervised")]) == 0
    supervised = json.loads((tmp_path / "supervised" / "report.json").read_text())["rows"][0]["mca"]
    assert supervised["drl"]["supervised_steps"] == 0 == supervised["cw"]["supervised_steps"]  # nothing to catch on an ordinary drive
    assert supervised["drl"]["J"] == pytest.approx(report["rows"][0]["mca"]["drl"]["J"])


def test_nmpc_cache_key_covers_every_module_a_run_imports():
    """The cache key's sources (read from import statements) hold every jaxmca module the NMPC run's modules
    import when run (a fresh interpreter's ``sys.modules``, package ``__init__`` files aside)."""
    code = ("import json, sys; import " + ", ".join(nmpc_runs._RUN_MODULES) +
            "; print(json.dumps([m.__file__ for n, m in sys.modules.items() if n.startswith('jaxmca') and getattr(m, '__file__', None)]))")
    loaded = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    modules = {os.path.realpath(p) for p in loaded if not p.endswith("__init__.py")}
    sources = {os.path.realpath(p) for p in nmpc_runs._SOURCES}
    assert modules and modules <= sources
    assert {"supervisor.py", "loop.py", "so3.py", "envelope.py"} <= {os.path.basename(p) for p in sources}


def test_validate_names_a_bad_drive_or_mca(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,f_x\n0,1\n")
    with pytest.raises(SystemExit) as exit_info:
        validate.main(["--data", str(bad), "--out", str(tmp_path / "r")])
    assert exit_info.value.code == 2 and "bad.csv:1: missing column(s)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        validate.main(["--mca", "drl,nmpcx", "--data", str(bad), "--out", str(tmp_path / "r")])
    assert "choose from drl, cw, cw_felt, nmpc, nmpc_full, nmpc_physical, nmpc_j, nmpc_free, zero" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
