"""Driving scenarios as driver targets (NumPy, seeded): what the driver model of ``jaxmca.reference.vehicle`` follows.

Each scenario kind is a function ``(rng, start_speed, ranges, dt) -> Segment`` with its parameters drawn
from a ``Ranges`` (data: ``STANDARD``, ``TRAINING``, ``BANK``); ``drive`` strings segments together. The targets are continuous: the speed target
changes at most ``RAMP_ACC_M_S2`` outside pedal overrides and the curvature at most
``CURVATURE_RATE_1_M_S``; the car itself is simulated continuously across segments.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca.constants import DT_S

RAMP_ACC_M_S2 = 2.5
CURVATURE_RATE_1_M_S = 0.3  # fast enough for the tightest slalom
HOLD_BRAKE = 0.3  # brake pedal that holds a stopped car
STEER_NOISE_1_M = 4e-4  # amplitude of the driver's small steering corrections (curvature)
SPEED_NOISE_M_S = 0.3  # amplitude of the driver's speed-keeping wander


@dataclasses.dataclass
class Segment:
    """Targets for consecutive 12 ms steps; overrides are in [0, 1] or -1 (none)."""

    kind: str
    speed_m_s: np.ndarray
    curvature_1_m: np.ndarray
    throttle_override: np.ndarray
    brake_override: np.ndarray

    @classmethod
    def steady(cls, kind, n, speed, curvature=0.0, throttle=-1.0, brake=-1.0):
        return cls(kind, np.full(n, float(speed)), np.full(n, float(curvature)), np.full(n, float(throttle)), np.full(n, float(brake)))

    @classmethod
    def concat(cls, kind, parts):
        return cls(kind, *(np.concatenate([getattr(p, f) for p in parts]) for f in ("speed_m_s", "curvature_1_m", "throttle_override", "brake_override")))

    def __len__(self):
        return len(self.speed_m_s)


def _steps(seconds, dt=DT_S):
    return max(1, int(round(seconds / dt)))


@dataclasses.dataclass(frozen=True)
class Ranges:
    """The scenario parameters' ranges ``(low, high)``, each drawn uniformly per manoeuvre (a range with
    low == high is that value, drawn from nothing), and each kind's share of a mixed drive (0: never).

    ``STANDARD`` reproduces the test and validation drives; ``TRAINING`` (the training split) and
    ``BANK`` (the robustness bank, partly outside the training ranges) are wider.
    """

    kind_weights: tuple = (("normal", 0.24), ("harsh_braking", 0.15), ("full_acceleration", 0.12), ("circle", 0.13),
                           ("slalom", 0.12), ("lane_change", 0.10), ("stop_and_go", 0.07), ("standstill", 0.07))
    normal_speed_m_s: tuple = (5.0, 40.0)
    normal_hold_s: tuple = (6.0, 15.0)
    normal_lateral_max_m_s2: tuple = (2.5, 2.5)  # peak lateral acceleration of the gentle curves
    braking_speed_m_s: tuple = (15.0, 35.0)
    braking_cruise_s: tuple = (3.0, 5.0)
    braking_pedal: tuple = (0.85, 1.0)
    braking_hold_s: tuple = (1.0, 3.0)
    launch_full_s: tuple = (6.0, 12.0)  # full throttle from a stop or a crawl
    launch_crawl_m_s: tuple = (0.0, 3.0)
    kickdown_speed_m_s: tuple = (15.0, 30.0)  # full throttle from a rolling start (kind "kickdown")
    kickdown_s: tuple = (3.0, 8.0)
    circle_speed_m_s: tuple = (8.0, 20.0)
    circle_lateral_m_s2: tuple = (3.0, 8.0)
    circle_s: tuple = (10.0, 20.0)
    slalom_speed_m_s: tuple = (8.0, 18.0)
    slalom_spacing_m: tuple = (15.0, 30.0)
    slalom_s: tuple = (10.0, 18.0)
    slalom_lateral_m_s2: tuple = (3.0, 7.0)
    lane_speed_m_s: tuple = (15.0, 30.0)
    lane_length_m: tuple = (30.0, 60.0)  # per lane change
    lane_gap_s: tuple = (1.0, 3.0)
    lane_width_m: tuple = (3.5, 3.5)
    stop_go_cycles: tuple = (2, 4)
    stop_go_speed_m_s: tuple = (5.0, 12.0)
    stop_go_drive_s: tuple = (4.0, 8.0)
    stop_go_stop_s: tuple = (2.0, 4.0)
    standstill_s: tuple = (5.0, 15.0)

    def replace(self, **changes) -> "Ranges":
        return dataclasses.replace(self, **changes)

    def weights(self) -> dict:
        return dict(self.kind_weights)


def _draw(rng, bounds):
    low, high = bounds
    return float(low) if low == high else rng.uniform(low, high)


def normal(rng, start_speed, r, dt=DT_S):
    """Normal driving at all speeds: targets held for a while, gentle curves."""
    parts = []
    for _ in range(rng.integers(2, 4)):
        speed = _draw(rng, r.normal_speed_m_s)
        n = _steps(_draw(rng, r.normal_hold_s), dt)
        t = np.arange(n) * dt
        bends = sum(rng.uniform(-1, 1) * np.sin(2 * np.pi * t / rng.uniform(6.0, 20.0) + rng.uniform(0, 6.3)) for _ in range(3))
        curvature = np.clip(bends / 3.0, -1, 1) * min(0.01, _draw(rng, r.normal_lateral_max_m_s2) / speed**2)
        parts.append(Segment("normal", np.full(n, speed), curvature, np.full(n, -1.0), np.full(n, -1.0)))
    return Segment.concat("normal", parts)


def harsh_braking(rng, start_speed, r, dt=DT_S):
    """Cruise, then a hard brake (pedal from the range) to a stop, hold."""
    v0 = _draw(rng, r.braking_speed_m_s)
    brake_s = v0 / 8.0 + 1.0
    return Segment.concat(
        "harsh_braking",
        [
            Segment.steady("harsh_braking", _steps(_draw(rng, r.braking_cruise_s) + abs(v0 - start_speed) / RAMP_ACC_M_S2, dt), v0),
            Segment.steady("harsh_braking", _steps(brake_s, dt), 0.0, brake=_draw(rng, r.braking_pedal)),
            Segment.steady("harsh_braking", _steps(_draw(rng, r.braking_hold_s), dt), 0.0, brake=HOLD_BRAKE),
        ],
    )


def full_acceleration(rng, start_speed, r, dt=DT_S):
    """From a stop (or a crawl), full throttle.

    The speed target during the throttle override is a rough estimate of the speed reached (traction-
    then power-limited), so that the next segment's ramp starts near the real speed.
    """
    stop_s = start_speed / 6.0 + 1.0
    full_s = _draw(rng, r.launch_full_s)
    reached = min(4.5 * full_s, np.sqrt(2.0 * 85e3 * full_s / 1300.0))
    return Segment.concat(
        "full_acceleration",
        [
            Segment.steady("full_acceleration", _steps(stop_s, dt), _draw(rng, r.launch_crawl_m_s)),
            Segment.steady("full_acceleration", _steps(full_s, dt), reached, throttle=1.0),
        ],
    )


def kickdown(rng, start_speed, r, dt=DT_S):
    """Full throttle from a rolling start (overtaking): ramp to a speed, then full throttle."""
    v = _draw(rng, r.kickdown_speed_m_s)
    full_s = _draw(rng, r.kickdown_s)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    reached = np.sqrt(v**2 + 2.0 * 85e3 * full_s / 1300.0)  # power-limited, as full_acceleration estimates
    return Segment.concat(
        "kickdown", [Segment.steady("kickdown", lead, v), Segment.steady("kickdown", _steps(full_s, dt), reached, throttle=1.0)]
    )


def circle(rng, start_speed, r, dt=DT_S):
    """Steady circle, either direction."""
    v = _draw(rng, r.circle_speed_m_s)
    radius = v**2 / _draw(rng, r.circle_lateral_m_s2)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    return Segment.concat(
        "circle",
        [Segment.steady("circle", lead, v), Segment.steady("circle", _steps(_draw(rng, r.circle_s), dt), v, rng.choice([-1, 1]) / radius)],
    )


def slalom(rng, start_speed, r, dt=DT_S):
    """Slalom through cones at a speed, with a peak lateral acceleration."""
    v, spacing = _draw(rng, r.slalom_speed_m_s), _draw(rng, r.slalom_spacing_m)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    n = _steps(_draw(rng, r.slalom_s), dt)
    curvature = _draw(rng, r.slalom_lateral_m_s2) / v**2 * np.sin(np.pi * v * np.arange(n) * dt / spacing)
    return Segment.concat(
        "slalom", [Segment.steady("slalom", lead, v), Segment("slalom", np.full(n, v), curvature, np.full(n, -1.0), np.full(n, -1.0))]
    )


def lane_change(rng, start_speed, r, dt=DT_S):
    """Double lane change: a lane's width over a length each way."""
    v, length = _draw(rng, r.lane_speed_m_s), _draw(rng, r.lane_length_m)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    x = v * np.arange(_steps(length / v, dt)) * dt
    side = rng.choice([-1, 1])
    gap = _steps(_draw(rng, r.lane_gap_s), dt)
    width = _draw(rng, r.lane_width_m)
    one = width * 2 * np.pi / length**2 * np.sin(2 * np.pi * x / length)  # y'' of y = w (x/L - sin(2 pi x/L) / 2 pi)
    curvature = np.concatenate([side * one, np.zeros(gap), -side * one, np.zeros(gap)])
    n = len(curvature)
    return Segment.concat(
        "lane_change",
        [Segment.steady("lane_change", lead, v), Segment("lane_change", np.full(n, v), curvature, np.full(n, -1.0), np.full(n, -1.0))],
    )


def stop_and_go(rng, start_speed, r, dt=DT_S):
    """Queue traffic: a few cycles of driving and standing."""
    parts = []
    low, high = r.stop_go_cycles
    for _ in range(rng.integers(low, high + 1)):
        v = _draw(rng, r.stop_go_speed_m_s)
        parts.append(Segment.steady("stop_and_go", _steps(_draw(rng, r.stop_go_drive_s), dt), v))
        parts.append(Segment.steady("stop_and_go", _steps(v / 3.0, dt), 0.0))
        parts.append(Segment.steady("stop_and_go", _steps(_draw(rng, r.stop_go_stop_s), dt), 0.0, brake=HOLD_BRAKE))
    return Segment.concat("stop_and_go", parts)


def standstill(rng, start_speed, r, dt=DT_S):
    """Stop and stand with the brake held."""
    return Segment.concat(
        "standstill",
        [
            Segment.steady("standstill", _steps(start_speed / 4.0 + 1.0, dt), 0.0),
            Segment.steady("standstill", _steps(_draw(rng, r.standstill_s), dt), 0.0, brake=HOLD_BRAKE),
        ],
    )


KINDS = {f.__name__: f for f in (normal, harsh_braking, full_acceleration, kickdown, circle, slalom, lane_change, stop_and_go, standstill)}

STANDARD = Ranges()
"""The ranges of the test and validation drives (the files these figures were measured on)."""
TRAINING = Ranges(
    kind_weights=(("normal", 0.20), ("harsh_braking", 0.14), ("full_acceleration", 0.08), ("kickdown", 0.06), ("circle", 0.12),
                  ("slalom", 0.14), ("lane_change", 0.12), ("stop_and_go", 0.08), ("standstill", 0.06)),
    normal_speed_m_s=(3.0, 40.0),
    normal_lateral_max_m_s2=(1.0, 3.5),
    braking_speed_m_s=(5.0, 40.0),  # harsh braking at every speed
    braking_cruise_s=(2.0, 5.0),
    braking_pedal=(0.6, 1.0),
    launch_full_s=(3.0, 12.0),
    circle_speed_m_s=(5.0, 25.0),
    circle_lateral_m_s2=(2.0, 8.5),
    circle_s=(6.0, 25.0),
    slalom_speed_m_s=(6.0, 22.0),
    slalom_spacing_m=(10.0, 40.0),
    slalom_s=(6.0, 20.0),
    slalom_lateral_m_s2=(2.0, 8.0),
    lane_speed_m_s=(10.0, 35.0),
    lane_length_m=(20.0, 80.0),
    lane_gap_s=(0.5, 3.0),
    lane_width_m=(2.5, 5.0),  # lane changes of several sizes
    stop_go_speed_m_s=(3.0, 15.0),
    stop_go_drive_s=(2.0, 8.0),
    stop_go_stop_s=(1.0, 5.0),
)
"""The training split's ranges: what real drivers and other cars do, wider than ``STANDARD``."""
BANK = TRAINING.replace(
    normal_lateral_max_m_s2=(1.0, 4.0),
    braking_speed_m_s=(3.0, 45.0),
    braking_pedal=(0.5, 1.0),
    kickdown_speed_m_s=(10.0, 35.0),
    circle_speed_m_s=(4.0, 28.0),
    circle_lateral_m_s2=(1.5, 9.0),
    slalom_speed_m_s=(5.0, 25.0),
    slalom_spacing_m=(8.0, 45.0),
    slalom_lateral_m_s2=(1.5, 8.5),
    lane_speed_m_s=(8.0, 38.0),
    lane_length_m=(15.0, 90.0),
    lane_width_m=(2.0, 6.0),
    stop_go_speed_m_s=(2.0, 18.0),
)
"""The robustness bank's ranges: the training ranges, stretched past them at both ends."""


def _rate_limited(values, max_step, free):
    """``values`` with every step where ``free`` changed by at most ``max_step`` (others pass through)."""
    out, last = [], float(values[0])
    for value, is_free in zip(values.tolist(), free.tolist()):
        last = last + min(max(value - last, -max_step), max_step) if is_free else value
        out.append(last)
    return np.asarray(out)


def _wander(rng, n, dt, amplitude, periods_s=(1.5, 3.0, 7.0)):
    """A smooth random signal (n,): a sum of sines with random phases, peak about ``amplitude``."""
    t = np.arange(n) * dt
    waves = [np.sin(2 * np.pi * t / (p * rng.uniform(0.8, 1.25)) + rng.uniform(0, 2 * np.pi)) for p in periods_s]
    return amplitude * np.sum(waves, axis=0) / len(periods_s)


def _join(segments, n_steps, dt, rng):
    """Concatenate segments and cut to n_steps; speed targets change at most ``RAMP_ACC_M_S2`` outside
    the pedal overrides, curvature at most ``CURVATURE_RATE_1_M_S``, so every join is continuous. The
    driver is human: small steering corrections and speed wander (``STEER_NOISE_1_M``,
    ``SPEED_NOISE_M_S``) ride on the targets, so no cue channel of a drive is exactly flat."""
    fields = {
        f: np.concatenate([getattr(seg, f) for seg in segments])[:n_steps]
        for f in ("speed_m_s", "curvature_1_m", "throttle_override", "brake_override")
    }
    free = (fields["throttle_override"] < 0) & (fields["brake_override"] < 0)
    moving = fields["speed_m_s"] > 0.5
    fields["speed_m_s"] = fields["speed_m_s"] + np.where(free & moving, _wander(rng, n_steps, dt, SPEED_NOISE_M_S), 0.0)
    fields["curvature_1_m"] = fields["curvature_1_m"] + _wander(rng, n_steps, dt, STEER_NOISE_1_M)
    fields["speed_m_s"] = _rate_limited(np.r_[0.0, fields["speed_m_s"]], RAMP_ACC_M_S2 * dt, np.r_[True, free])[1:]
    fields["curvature_1_m"] = _rate_limited(
        np.r_[0.0, fields["curvature_1_m"]], CURVATURE_RATE_1_M_S * dt, np.ones(n_steps + 1, dtype=bool)
    )[1:]
    kinds = np.concatenate([np.full(len(s), s.kind, dtype=object) for s in segments])[:n_steps]
    return fields, kinds


def drive(seed: int, duration_s: float, kinds=None, dt=DT_S, ranges: Ranges = STANDARD):
    """Driver targets for one drive of ``duration_s`` made of the given kinds (default: every kind
    ``ranges`` weighs above 0, by weight), their parameters drawn from ``ranges``.

    Returns (targets: dict of (T,) arrays for ``vehicle.DriverTargets``, kind label per step (T,)).
    """
    rng = np.random.default_rng(seed)
    weight_of = ranges.weights()
    names = [k for k, w in weight_of.items() if w > 0] if kinds is None else list(kinds)
    unknown = sorted(set(names) - set(KINDS))
    if unknown:
        raise ValueError(f"scenario kind(s) {', '.join(unknown)}: choose from {', '.join(KINDS)}")
    weights = np.array([weight_of.get(k, 1.0) for k in names])
    n_steps = _steps(duration_s, dt)
    segments, total, speed = [], 0, 0.0
    while total < n_steps:
        kind = names[rng.choice(len(names), p=weights / weights.sum())]
        seg = KINDS[kind](rng, speed, ranges, dt)
        segments.append(seg)
        total += len(seg)
        speed = seg.speed_m_s[-1]
    return _join(segments, n_steps, dt, rng)
