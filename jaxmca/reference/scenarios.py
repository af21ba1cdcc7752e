"""Driving scenarios as driver targets (NumPy, seeded): what the driver model of ``jaxmca.reference.vehicle`` follows.

Each scenario kind is a function ``(rng, start_speed, dt) -> Segment`` with its parameters drawn from
documented ranges; ``drive`` strings segments together. The targets are continuous: the speed target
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


def normal(rng, start_speed, dt=DT_S):
    """Normal driving at all speeds: targets 5-40 m/s held 6-15 s, gentle curves (|a_y| <= 2.5 m/s^2)."""
    parts = []
    for _ in range(rng.integers(2, 4)):
        speed = rng.uniform(5.0, 40.0)
        n = _steps(rng.uniform(6.0, 15.0), dt)
        t = np.arange(n) * dt
        bends = sum(rng.uniform(-1, 1) * np.sin(2 * np.pi * t / rng.uniform(6.0, 20.0) + rng.uniform(0, 6.3)) for _ in range(3))
        curvature = np.clip(bends / 3.0, -1, 1) * min(0.01, 2.5 / speed**2)
        parts.append(Segment("normal", np.full(n, speed), curvature, np.full(n, -1.0), np.full(n, -1.0)))
    return Segment.concat("normal", parts)


def harsh_braking(rng, start_speed, dt=DT_S):
    """Cruise at 15-35 m/s for 3-5 s, full brake (pedal 0.85-1) to a stop, hold 1-3 s."""
    v0 = rng.uniform(15.0, 35.0)
    brake_s = v0 / 8.0 + 1.0
    return Segment.concat(
        "harsh_braking",
        [
            Segment.steady("harsh_braking", _steps(rng.uniform(3.0, 5.0) + abs(v0 - start_speed) / RAMP_ACC_M_S2, dt), v0),
            Segment.steady("harsh_braking", _steps(brake_s, dt), 0.0, brake=rng.uniform(0.85, 1.0)),
            Segment.steady("harsh_braking", _steps(rng.uniform(1.0, 3.0), dt), 0.0, brake=HOLD_BRAKE),
        ],
    )


def full_acceleration(rng, start_speed, dt=DT_S):
    """From a stop (or a crawl), full throttle for 6-12 s.

    The speed target during the throttle override is a rough estimate of the speed reached (traction-
    then power-limited), so that the next segment's ramp starts near the real speed.
    """
    stop_s = start_speed / 6.0 + 1.0
    full_s = rng.uniform(6.0, 12.0)
    reached = min(4.5 * full_s, np.sqrt(2.0 * 85e3 * full_s / 1300.0))
    return Segment.concat(
        "full_acceleration",
        [
            Segment.steady("full_acceleration", _steps(stop_s, dt), rng.uniform(0.0, 3.0)),
            Segment.steady("full_acceleration", _steps(full_s, dt), reached, throttle=1.0),
        ],
    )


def circle(rng, start_speed, dt=DT_S):
    """Steady circle, either direction: 8-20 m/s with lateral acceleration 3-8 m/s^2, for 10-20 s."""
    v = rng.uniform(8.0, 20.0)
    radius = v**2 / rng.uniform(3.0, 8.0)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    return Segment.concat(
        "circle",
        [Segment.steady("circle", lead, v), Segment.steady("circle", _steps(rng.uniform(10.0, 20.0), dt), v, rng.choice([-1, 1]) / radius)],
    )


def slalom(rng, start_speed, dt=DT_S):
    """Slalom: cones 15-30 m apart at 8-18 m/s, peak lateral acceleration 3-7 m/s^2, 10-18 s."""
    v, spacing = rng.uniform(8.0, 18.0), rng.uniform(15.0, 30.0)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    n = _steps(rng.uniform(10.0, 18.0), dt)
    curvature = rng.uniform(3.0, 7.0) / v**2 * np.sin(np.pi * v * np.arange(n) * dt / spacing)
    return Segment.concat(
        "slalom", [Segment.steady("slalom", lead, v), Segment("slalom", np.full(n, v), curvature, np.full(n, -1.0), np.full(n, -1.0))]
    )


def lane_change(rng, start_speed, dt=DT_S):
    """Double lane change: 3.5 m over 30-60 m each way at 15-30 m/s."""
    v, length = rng.uniform(15.0, 30.0), rng.uniform(30.0, 60.0)
    lead = _steps(abs(v - start_speed) / RAMP_ACC_M_S2 + 2.0, dt)
    x = v * np.arange(_steps(length / v, dt)) * dt
    one = 3.5 * 2 * np.pi / length**2 * np.sin(2 * np.pi * x / length)  # y'' of y = w (x/L - sin(2 pi x/L) / 2 pi)
    side = rng.choice([-1, 1])
    gap = _steps(rng.uniform(1.0, 3.0), dt)
    curvature = np.concatenate([side * one, np.zeros(gap), -side * one, np.zeros(gap)])
    n = len(curvature)
    return Segment.concat(
        "lane_change",
        [Segment.steady("lane_change", lead, v), Segment("lane_change", np.full(n, v), curvature, np.full(n, -1.0), np.full(n, -1.0))],
    )


def stop_and_go(rng, start_speed, dt=DT_S):
    """Queue traffic: 2-4 cycles of 4-8 s at 5-12 m/s and 2-4 s stopped."""
    parts = []
    for _ in range(rng.integers(2, 5)):
        v = rng.uniform(5.0, 12.0)
        parts.append(Segment.steady("stop_and_go", _steps(rng.uniform(4.0, 8.0), dt), v))
        parts.append(Segment.steady("stop_and_go", _steps(v / 3.0, dt), 0.0))
        parts.append(Segment.steady("stop_and_go", _steps(rng.uniform(2.0, 4.0), dt), 0.0, brake=HOLD_BRAKE))
    return Segment.concat("stop_and_go", parts)


def standstill(rng, start_speed, dt=DT_S):
    """Stop and stand 5-15 s with the brake held."""
    return Segment.concat(
        "standstill",
        [
            Segment.steady("standstill", _steps(start_speed / 4.0 + 1.0, dt), 0.0),
            Segment.steady("standstill", _steps(rng.uniform(5.0, 15.0), dt), 0.0, brake=HOLD_BRAKE),
        ],
    )


KINDS = {
    "normal": (normal, 0.24),
    "harsh_braking": (harsh_braking, 0.15),
    "full_acceleration": (full_acceleration, 0.12),
    "circle": (circle, 0.13),
    "slalom": (slalom, 0.12),
    "lane_change": (lane_change, 0.10),
    "stop_and_go": (stop_and_go, 0.07),
    "standstill": (standstill, 0.07),
}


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


def drive(seed: int, duration_s: float, kinds=None, dt=DT_S):
    """Driver targets for one drive of ``duration_s`` made of the given kinds (default: all, by weight).

    Returns (targets: dict of (T,) arrays for ``vehicle.DriverTargets``, kind label per step (T,)).
    """
    rng = np.random.default_rng(seed)
    names = list(KINDS) if kinds is None else list(kinds)
    weights = np.array([KINDS[k][1] for k in names])
    n_steps = _steps(duration_s, dt)
    segments, total, speed = [], 0, 0.0
    while total < n_steps:
        kind = names[rng.choice(len(names), p=weights / weights.sum())]
        seg = KINDS[kind][0](rng, speed, dt)
        segments.append(seg)
        total += len(seg)
        speed = seg.speed_m_s[-1]
    return _join(segments, n_steps, dt, rng)
