"""Datasets, scenarios and the log format: coverage, reproducibility, the reader's rejections, resampling."""

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest

from jaxmca.reference import cli, datasets, scenarios, vehicle
from jaxmca.reference.cuelog import CueLog, LogError, read_csv, resample, write_csv
from jaxmca.reference.datasets import REAL_DRIVE as REAL
from jaxmca.reference.preprocessing import ReferencePreprocessing

HEADER = "time_s,f_x,f_y,f_z,omega_x,omega_y,omega_z"


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("generated")
    datasets.generate(out, seed=0)
    return out


def test_splits_have_the_papers_shape(generated):
    manifest = json.loads((generated / "manifest.json").read_text())
    assert manifest["splits"]["train"]["duration_s"] == pytest.approx(84 * 60)
    assert manifest["splits"]["test"]["duration_s"] == pytest.approx(5 * 60)
    assert len(manifest["splits"]["bank"]["files"]) == 45 and len(manifest["splits"]["bank"]["vehicles"]) == 45
    assert len(manifest["splits"]["train"]["vehicles"]) == 28 and "vehicles" not in manifest["splits"]["validation"]
    validation = manifest["splits"]["validation"]["files"]
    assert len(validation) == 15
    for name in validation:
        assert len(read_csv(generated / "validation" / name)) == round(51 / 0.012)


def test_training_set_covers_the_scenarios(generated):
    cov = datasets.coverage(datasets.load_split(generated, "train", preprocessing=None))
    assert cov["min"]["f_x"] < -8.0  # harsh braking
    assert cov["max"]["f_x"] > 4.0  # full acceleration
    assert cov["min"]["f_y"] < -7.0 and cov["max"]["f_y"] > 7.0  # lateral, both directions
    assert max(-cov["min"]["omega_z"], cov["max"]["omega_z"]) > 0.5  # yaw rate
    assert cov["standstill_share"] >= 0.05


def test_same_seed_gives_byte_identical_files(generated, tmp_path):
    datasets.generate(tmp_path, seed=0)
    for split in ("train", "test", "validation", "bank"):
        for name in sorted(os.listdir(generated / split)):
            assert (generated / split / name).read_bytes() == (tmp_path / split / name).read_bytes(), name
    other = tmp_path / "other"
    datasets.generate(other, seed=1)
    assert (other / "test" / "test_00.csv").read_bytes() != (generated / "test" / "test_00.csv").read_bytes()


def test_the_bank_is_held_out_from_training_and_covers_every_kind():
    for seed in range(4):
        bank = set(datasets.drive_seeds("bank", seed))
        for other in range(4):
            for split in ("train", "test", "validation"):
                assert not bank & set(datasets.drive_seeds(split, other)), (seed, split, other)
    assert len(datasets.SPLITS["bank"]) >= 40
    kinds = set()
    for spec, seed in zip(datasets.SPLITS["bank"], datasets.drive_seeds("bank")):
        kinds |= set(scenarios.drive(seed, spec.duration_s, spec.kinds, ranges=spec.ranges)[1])
    assert kinds == set(scenarios.KINDS)
    # partly outside the training ranges, never narrower
    outside = 0
    for field in dataclasses.fields(scenarios.Ranges):
        if field.name == "kind_weights":
            continue
        (tlo, thi), (blo, bhi) = getattr(scenarios.TRAINING, field.name), getattr(scenarios.BANK, field.name)
        assert blo <= tlo and bhi >= thi, field.name
        outside += (blo, bhi) != (tlo, thi)
    assert outside >= 8
    for field in dataclasses.fields(vehicle.VehicleRanges):
        if field.name == "active_body_share":
            assert vehicle.BANK_VEHICLES.active_body_share >= vehicle.TRAINING_VEHICLES.active_body_share > 0
            continue
        (tlo, thi), (blo, bhi) = getattr(vehicle.TRAINING_VEHICLES, field.name), getattr(vehicle.BANK_VEHICLES, field.name)
        assert blo <= tlo and bhi >= thi, field.name


def test_cars_are_randomised_per_drive_within_their_ranges_and_reproducibly():
    cars = datasets.split_vehicles("train", seed=0)
    assert cars == datasets.split_vehicles("train", seed=0) and cars != datasets.split_vehicles("train", seed=1)
    assert datasets.split_vehicles("validation") == [None] * 15 and datasets.split_vehicles("test") == [None]
    masses = [car.mass_kg for car in cars]
    assert len(set(masses)) == len(cars) and min(masses) < 1300 < 2000 < max(masses)  # small cars to SUVs
    r = vehicle.TRAINING_VEHICLES
    for car in cars:
        assert r.mass_kg[0] <= car.mass_kg <= r.mass_kg[1] and r.friction_mu[0] <= car.friction_mu <= r.friction_mu[1]
        roll_per_g = np.degrees(car.mass_kg * 9.81 * car.roll_arm_m / car.roll_stiffness_nm_rad)
        assert r.roll_deg_per_g[0] - 1e-9 <= roll_per_g <= r.roll_deg_per_g[1] + 1e-9
        assert r.wheelbase_m[0] <= car.wheelbase_m <= r.wheelbase_m[1]
        for gain in (car.active_roll_gain, car.active_pitch_gain):
            assert gain == 0.0 or r.active_gain[0] <= gain <= r.active_gain[1]
    for name in ("active_roll_gain", "active_pitch_gain"):  # passive and active bodies both, roll and pitch drawn apart
        assert 0 < sum(getattr(car, name) > 0 for car in cars) < len(cars)
    assert any((car.active_roll_gain > 0) != (car.active_pitch_gain > 0) for car in cars)
    # the default car comes out of the same formulas at its own values
    base = vehicle.VehicleParams()
    assert np.isclose(base.roll_damping_nms_rad, 2 * vehicle.DAMPING_RATIO * np.sqrt(base.roll_stiffness_nm_rad * base.roll_inertia_kg_m2), rtol=0.01)


def test_training_ranges_reach_past_the_standard_ones():
    draws = {kind: [] for kind in scenarios.KINDS}
    for seed in range(200):
        for kind, _ in scenarios.TRAINING.kind_weights:
            rng = np.random.default_rng(seed)
            draws[kind].append(scenarios.KINDS[kind](rng, 10.0, scenarios.TRAINING))
    slalom_speeds = [seg.speed_m_s[-1] for seg in draws["slalom"]]
    assert min(slalom_speeds) < 8.0 and max(slalom_speeds) > 18.0
    braking_speeds = [seg.speed_m_s[0] for seg in draws["harsh_braking"]]
    assert min(braking_speeds) < 15.0 and max(braking_speeds) > 35.0
    lane_peaks = [np.abs(seg.curvature_1_m).max() * seg.speed_m_s[-1] ** 2 for seg in draws["lane_change"]]
    assert max(lane_peaks) / min(lane_peaks) > 5  # lane changes of several sizes
    assert all(seg.throttle_override.max() == 1.0 and seg.speed_m_s[0] >= scenarios.TRAINING.kickdown_speed_m_s[0] for seg in draws["kickdown"])
    with pytest.raises(ValueError, match="drifting"):
        scenarios.drive(0, 10.0, ("drifting",))


def test_mixed_drive_targets_join_without_jumps():
    targets, kinds = scenarios.drive(7, 600.0)
    assert set(kinds) == set(scenarios.STANDARD.weights())
    targets, kinds = scenarios.drive(7, 600.0, ranges=scenarios.TRAINING)
    assert set(kinds) == set(scenarios.KINDS)
    free = (targets["throttle_override"][1:] < 0) & (targets["brake_override"][1:] < 0)
    free &= (targets["throttle_override"][:-1] < 0) & (targets["brake_override"][:-1] < 0)
    speed_steps = np.abs(np.diff(targets["speed_m_s"]))[free]
    assert speed_steps.max() <= scenarios.RAMP_ACC_M_S2 * scenarios.DT_S + 1e-9
    assert np.abs(np.diff(targets["curvature_1_m"])).max() < 0.01


def write_text(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


GOOD_ROWS = ["0.00,0,0,9.81,0,0,0", "0.01,0.1,0,9.81,0,0,0.01", "0.02,0.2,0,9.81,0,0,0.02"]


@pytest.mark.parametrize(
    "lines, expected",
    [
        ([], ":1: empty file"),
        (["time_s,f_x,f_y,f_z,omega_x,omega_y"] + [r[: r.rfind(",")] for r in GOOD_ROWS], ":1: missing column(s) omega_z"),
        ([HEADER, GOOD_ROWS[0], "0.01,0.1,zero,9.81,0,0,0", GOOD_ROWS[2]], ":3: column f_y: not a number: 'zero'"),
        ([HEADER, GOOD_ROWS[0], "0.01,nan,0,9.81,0,0,0", GOOD_ROWS[2]], ":3: column f_x: nan is not a finite number"),
        ([HEADER, GOOD_ROWS[0], "0.01,0,0,inf,0,0,0", GOOD_ROWS[2]], ":3: column f_z: inf is not a finite number"),
        ([HEADER, GOOD_ROWS[0], GOOD_ROWS[2], GOOD_ROWS[1]], ":4: time_s 0.01 does not increase"),
        ([HEADER, GOOD_ROWS[0], GOOD_ROWS[1], "2.0,0,0,9.81,0,0,0"], ":4: gap of 1.99 s"),
        ([HEADER, GOOD_ROWS[0], "0.01,80,0,9.81,0,0,0", GOOD_ROWS[2]], ":3: column f_x: 80 m/s^2 is implausible"),
        ([HEADER, GOOD_ROWS[0], GOOD_ROWS[1], "0.02,0,0,9.81,0,0,31.4"], ":4: column omega_z: 31.4 rad/s is implausible"),
        ([HEADER, GOOD_ROWS[0], "0.01,0,0,9.81,0,0", GOOD_ROWS[2]], ":3: 6 values, the header has 7 columns"),
        ([HEADER, GOOD_ROWS[0]], "1 data row(s)"),
    ],
)
def test_reader_rejects_bad_files_clearly_and_writes_nothing(tmp_path, lines, expected):
    path = write_text(tmp_path, "\n".join(lines) + ("\n" if lines else ""))
    with pytest.raises(LogError) as err:
        read_csv(path)
    assert str(err.value).startswith(str(path))
    assert expected in str(err.value)
    out = tmp_path / "out.csv"
    assert cli.main(["resample", str(path), "--out", str(out)]) == 2
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["log.csv"]


def test_reader_rejects_a_missing_file(tmp_path):
    with pytest.raises(LogError, match="cannot read"):
        read_csv(tmp_path / "nope.csv")


def test_extra_columns_and_column_order_are_accepted(tmp_path):
    path = write_text(tmp_path, "speed,omega_z,time_s,f_x,f_y,f_z,omega_x,omega_y\n1,0.5,0,1,2,3,4,5\n1,0.6,0.1,1,2,3,4,5\n")
    log = read_csv(path)
    np.testing.assert_allclose(log.f_m_s2[0], [1, 2, 3])
    np.testing.assert_allclose(log.omega_rad_s[1], [4, 5, 0.6])
    assert list(log.extras) == ["speed"]


def test_write_read_round_trip(tmp_path, rng):
    t = np.arange(100) * 0.012
    log = CueLog(t, rng.normal(size=(100, 3)), rng.normal(size=(100, 3)) * 0.1, {"speed_m_s": np.linspace(0, 10, 100)}, "x.csv")
    write_csv(tmp_path / "x.csv", log)
    back = read_csv(tmp_path / "x.csv")
    np.testing.assert_allclose(back.cues, log.cues, atol=1e-6)
    np.testing.assert_allclose(back.extras["speed_m_s"], log.extras["speed_m_s"], atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]  # no temporary left behind


@pytest.mark.parametrize("tone_hz", [0.5, 3.0, 8.0, 9.5])
def test_resampling_keeps_tones_below_10_hz(tone_hz, rng):
    t = np.cumsum(np.r_[0.0, rng.uniform(0.0093, 0.0099, 6000)])  # about 104 Hz, not uniform, like comma2k19
    signal = np.sin(2 * np.pi * tone_hz * t)
    log = CueLog(t, np.column_stack([signal, 0 * t, 9.81 + 0 * t]), np.zeros((len(t), 3)))
    out = resample(log)
    assert np.allclose(np.diff(out.time_s), 0.012)
    core = slice(200, -200)
    amplitude = np.sqrt(2) * np.std(out.f_m_s2[core, 0])
    assert amplitude == pytest.approx(1.0, rel=0.02)
    expected = np.sin(2 * np.pi * tone_hz * (out.time_s + t[0]))
    assert np.abs(out.f_m_s2[core, 0] - expected[core]).max() < 0.03


def test_resampling_removes_what_would_alias():
    t = np.arange(0, 20, 1 / 500)
    log = CueLog(t, np.column_stack([np.sin(2 * np.pi * 70 * t), 0 * t, 0 * t]), np.zeros((len(t), 3)))
    out = resample(log)  # 70 Hz would fold to 13.3 Hz at 83.3 Hz
    assert np.sqrt(2) * np.std(out.f_m_s2[100:-100, 0]) < 0.05


def test_real_recording_loads_and_resamples():
    log = read_csv(REAL)
    assert len(log) == 6256 and "speed" in log.extras
    out = resample(log)
    assert len(out) == pytest.approx(60.0 / 0.012, abs=2)
    np.testing.assert_allclose(out.f_m_s2.mean(axis=0), [-0.57, 0.13, 9.66], atol=0.02)


def test_preprocessing_scales_and_limits():
    log = CueLog(np.arange(3) * 0.012, np.array([[-20.0, 3.0, 9.81], [0.0, 0.0, 30.0], [2.0, -2.0, 9.81]]), np.array([[0.1, 2.0, -3.0]] * 3))
    out = ReferencePreprocessing(f_scale=0.5, omega_scale=0.5).apply(log)
    np.testing.assert_allclose(out.f_m_s2, [[-10.0, 1.5, 9.81], [0.0, 0.0, 9.81 + 5.0], [1.0, -1.0, 9.81]])
    np.testing.assert_allclose(out.omega_rad_s[0], [0.05, 1.0, -1.0])


def test_cli_check_plot_and_resample(tmp_path, capsys):
    assert cli.main(["check", REAL]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["rate_hz"] == pytest.approx(104.3, abs=0.2) and summary["duration_s"] == pytest.approx(60.0, abs=0.1)
    assert cli.main(["plot", REAL, "--out", str(tmp_path / "cues.png")]) == 0
    assert (tmp_path / "cues.png").stat().st_size > 10_000
    assert cli.main(["resample", REAL, "--out", str(tmp_path / "r.csv")]) == 0
    assert np.allclose(np.diff(read_csv(tmp_path / "r.csv").time_s), 0.012, atol=1e-6)
    shutil.rmtree(tmp_path)
