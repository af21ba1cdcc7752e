"""A car model in pure JAX: single track with nonlinear tyres, drive and brake, roll and pitch.

The vehicle frame is ISO 8855 (x forward, y left, z up), yaw-aligned with the road; the body
(sprung mass) rolls and pitches in it. Cues are those at the driver's head, in the body frame:
specific force f (at rest (0, 0, +9.81) m/s^2) and angular velocity omega (rad/s).

Model (one 2 ms substep, semi-implicit Euler; six substeps per 12 ms output):

- Tyres: simplified Pacejka ``Fy = mu Fz sin(C atan(B alpha))`` per axle on static loads, inside the
  friction ellipse with the longitudinal force (so the car is friction-limited to mu g, about 9.3 m/s^2).
- Longitudinal: drive force ``throttle * min(F_max, P / v)`` (front-wheel drive; the top speed is where
  P meets drag and rolling resistance), brake force up to the friction limit split 60/40 front/rear,
  aerodynamic drag and rolling resistance. Forces fade to zero at standstill, so a stopped car stays put.
- Body: roll and pitch are spring-damper modes driven by the load transfer ``m a h``: the body rolls
  outward in a turn (positive roll = right side down in a left turn) and pitches nose-down under braking.
  An active body (``active_roll_gain``, ``active_pitch_gain``) adds a moment against the load transfer's:
  at gains above 1 it leans into the turn and pitches nose-up under braking, so its roll and pitch rates
  relate to the specific force with the other sign.
- Head: the cues are taken at ``head_from_cg_m`` (body frame), including the rotational terms.

Parameters default to a small passenger car; the values are typical textbook figures (Rajamani,
*Vehicle Dynamics and Control*, 2nd ed., ch. 2-4 and 13; Pacejka, *Tyre and Vehicle Dynamics*, 3rd ed.,
ch. 4 for the tyre shape factors) rather than one specific car.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxmca.constants import GRAVITY_M_S2


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """A small passenger car (about 1.3 t, 85 kW, front-wheel drive)."""

    mass_kg: float = 1300.0
    yaw_inertia_kg_m2: float = 2000.0
    cg_to_front_axle_m: float = 1.1
    cg_to_rear_axle_m: float = 1.5
    friction_mu: float = 0.95  # dry asphalt
    pacejka_b: float = 10.0  # stiffness factor (1/rad)
    pacejka_c: float = 1.9  # shape factor (lateral)
    max_drive_force_n: float = 6000.0  # traction-limited launch, about 4.6 m/s^2
    engine_power_w: float = 85e3
    brake_front_share: float = 0.6
    drag_area_m2: float = 0.70  # Cd * A
    air_density_kg_m3: float = 1.2
    rolling_resistance: float = 0.012
    roll_inertia_kg_m2: float = 450.0
    roll_stiffness_nm_rad: float = 80000.0  # about 4 deg of roll per g
    roll_damping_nms_rad: float = 6000.0
    roll_arm_m: float = 0.45  # CG above the roll axis
    pitch_inertia_kg_m2: float = 2000.0
    pitch_stiffness_nm_rad: float = 150000.0  # about 2.7 deg of pitch per g
    pitch_damping_nms_rad: float = 17000.0
    pitch_arm_m: float = 0.55  # CG above the pitch axis
    active_roll_gain: float = 0.0
    """Active body control's roll moment against the load transfer's ``m a_y h``, in units of it: 0 a passive
    body, 1 a flat one, 2 leans into the turn as far as the passive one leans out (active curve tilting)."""
    active_pitch_gain: float = 0.0
    """The same against the pitch moment ``m a_x h``: above 1 the body pitches nose-up under braking."""
    head_from_cg_m: tuple = (-0.3, 0.37, 0.65)  # driver's head: behind, left of and above the CG
    max_steer_rad: float = 0.6
    substep_s: float = dataclasses.field(default=0.002, metadata={"static": True})
    substeps: int = dataclasses.field(default=6, metadata={"static": True})

    @property
    def wheelbase_m(self):
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m

    def replace(self, **changes) -> "VehicleParams":
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class VehicleRanges:
    """Ranges ``(low, high)`` of a randomised car, drawn uniformly by ``random_vehicle``: from a small car
    through a sports car (light, powerful, low CG, stiff) to a heavy SUV (high CG, soft)."""

    mass_kg: tuple = (1000.0, 2500.0)
    yaw_radius_of_gyration_m: tuple = (1.1, 1.4)  # yaw inertia = mass * this^2 (the default car: 1.24 m)
    wheelbase_m: tuple = (2.4, 3.0)
    front_axle_share: tuple = (0.38, 0.5)  # CG-to-front-axle distance over the wheelbase (default 0.42)
    friction_mu: tuple = (0.85, 1.05)  # worn tyres to sports tyres, dry road
    pacejka_b: tuple = (8.0, 12.0)  # tyre stiffness factor (1/rad)
    engine_power_w: tuple = (60e3, 300e3)
    launch_acc_m_s2: tuple = (3.5, 7.0)  # traction-limited launch: max drive force = mass * this
    roll_arm_m: tuple = (0.35, 0.7)  # CG above the roll axis (the pitch arm is 0.1 m longer): CG height
    roll_deg_per_g: tuple = (2.5, 6.5)  # body roll per g of lateral acceleration
    pitch_deg_per_g: tuple = (1.5, 3.5)
    head_above_cg_m: tuple = (0.5, 0.8)
    drag_area_m2: tuple = (0.6, 1.1)
    active_gain: tuple = (1.5, 2.5)  # of an active body's roll or pitch (VehicleParams.active_roll_gain)
    active_body_share: float = 0.0
    """Chance that a car's roll, and independently its pitch, is actively controlled with a gain drawn from
    ``active_gain`` (0: every body passive). Vehicle models disagree on how body rotation and specific force
    relate (an active body; another model's sign for the sprung mass's angles): an MCA trained on passive
    bodies alone learns to render lateral force through the roll it sees, which then works against it."""

    def replace(self, **changes) -> "VehicleRanges":
        return dataclasses.replace(self, **changes)


TRAINING_VEHICLES = VehicleRanges(active_body_share=0.4)
"""The cars of the training split."""
BANK_VEHICLES = VehicleRanges(
    mass_kg=(850.0, 2800.0), friction_mu=(0.75, 1.15), pacejka_b=(7.0, 13.0), engine_power_w=(45e3, 400e3), launch_acc_m_s2=(3.0, 8.0),
    roll_arm_m=(0.3, 0.8), roll_deg_per_g=(2.0, 7.5), head_above_cg_m=(0.45, 0.9), active_gain=(1.2, 2.8), active_body_share=0.5,
)
"""The robustness bank's cars: the training ranges stretched past them."""
VEHICLE_RANGES = {"training": TRAINING_VEHICLES, "bank": BANK_VEHICLES}
"""What ``datasets.DriveSpec.vehicles`` names."""
DAMPING_RATIO = 0.5
"""Of the body's roll and pitch modes in a randomised car (the default car's, about)."""


def random_vehicle(rng, ranges: VehicleRanges = TRAINING_VEHICLES) -> VehicleParams:
    """A car drawn from ``ranges`` with ``rng`` (a NumPy Generator); the rest as ``VehicleParams()``.
    Roll and pitch inertia scale with the mass as in the default car; stiffness gives the drawn angle
    per g, damping the ratio ``DAMPING_RATIO``."""
    import numpy as np

    base = VehicleParams()
    draw = {f.name: float(rng.uniform(*getattr(ranges, f.name))) for f in dataclasses.fields(ranges) if f.name != "active_body_share"}
    active_roll, active_pitch = (rng.uniform() < ranges.active_body_share for _ in range(2))
    m, wheelbase = draw["mass_kg"], draw["wheelbase_m"]
    roll_arm, pitch_arm = draw["roll_arm_m"], draw["roll_arm_m"] + 0.1
    roll_inertia, pitch_inertia = base.roll_inertia_kg_m2 / base.mass_kg * m, base.pitch_inertia_kg_m2 / base.mass_kg * m
    roll_stiffness = float(m * GRAVITY_M_S2 * roll_arm / np.radians(draw["roll_deg_per_g"]))
    pitch_stiffness = float(m * GRAVITY_M_S2 * pitch_arm / np.radians(draw["pitch_deg_per_g"]))
    return base.replace(
        mass_kg=m,
        yaw_inertia_kg_m2=m * draw["yaw_radius_of_gyration_m"] ** 2,
        cg_to_front_axle_m=draw["front_axle_share"] * wheelbase,
        cg_to_rear_axle_m=(1.0 - draw["front_axle_share"]) * wheelbase,
        friction_mu=draw["friction_mu"],
        pacejka_b=draw["pacejka_b"],
        max_drive_force_n=m * draw["launch_acc_m_s2"],
        engine_power_w=draw["engine_power_w"],
        drag_area_m2=draw["drag_area_m2"],
        roll_inertia_kg_m2=roll_inertia,
        roll_stiffness_nm_rad=roll_stiffness,
        roll_damping_nms_rad=2.0 * DAMPING_RATIO * float(np.sqrt(roll_stiffness * roll_inertia)),
        roll_arm_m=roll_arm,
        pitch_inertia_kg_m2=pitch_inertia,
        pitch_stiffness_nm_rad=pitch_stiffness,
        pitch_damping_nms_rad=2.0 * DAMPING_RATIO * float(np.sqrt(pitch_stiffness * pitch_inertia)),
        pitch_arm_m=pitch_arm,
        active_roll_gain=draw["active_gain"] if active_roll else 0.0,
        active_pitch_gain=rng.uniform(*ranges.active_gain) if active_pitch else 0.0,
        head_from_cg_m=(base.head_from_cg_m[0], base.head_from_cg_m[1], draw["head_above_cg_m"]),
    )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class VehicleState:
    """Planar motion (vehicle frame), body roll/pitch, and the driver's integrators."""

    vx_m_s: jax.Array
    vy_m_s: jax.Array
    yaw_rate_rad_s: jax.Array
    roll_rad: jax.Array
    roll_rate_rad_s: jax.Array
    pitch_rad: jax.Array
    pitch_rate_rad_s: jax.Array
    speed_error_integral_m: jax.Array
    yaw_error_integral_rad: jax.Array

    def replace(self, **changes) -> "VehicleState":
        return dataclasses.replace(self, **changes)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DriverTargets:
    """What the driver follows at one output step (12 ms): from ``jaxmca.reference.scenarios``."""

    speed_m_s: jax.Array
    curvature_1_m: jax.Array
    throttle_override: jax.Array  # in [0, 1], or negative for none
    brake_override: jax.Array  # in [0, 1], or negative for none


def rest_state(vx_m_s=0.0) -> VehicleState:
    z = jnp.zeros(())
    return VehicleState(jnp.asarray(vx_m_s, dtype=z.dtype), z, z, z, z, z, z, z, z)


def _smooth_sign(x, width):
    return jnp.tanh(x / width)


def driver(params: VehicleParams, state: VehicleState, targets: DriverTargets):
    """Steering (rad), throttle and brake in [0, 1]: PI speed control and curvature feed-forward with
    PI yaw-rate feedback; overrides replace the pedal outputs (full throttle, harsh braking)."""
    speed_error = targets.speed_m_s - state.vx_m_s
    pedal = 0.5 * speed_error + 0.1 * state.speed_error_integral_m
    throttle = jnp.clip(pedal, 0.0, 1.0)
    brake = jnp.clip(-0.5 * pedal, 0.0, 1.0)
    use_throttle = targets.throttle_override >= 0.0
    use_brake = targets.brake_override >= 0.0
    throttle = jnp.where(use_throttle, targets.throttle_override, jnp.where(use_brake, 0.0, throttle))
    brake = jnp.where(use_brake, targets.brake_override, jnp.where(use_throttle, 0.0, brake))
    yaw_error = targets.curvature_1_m * state.vx_m_s - state.yaw_rate_rad_s
    steer = jnp.arctan(params.wheelbase_m * targets.curvature_1_m) + 0.08 * yaw_error + 0.3 * state.yaw_error_integral_rad
    return jnp.clip(steer, -params.max_steer_rad, params.max_steer_rad), throttle, brake, speed_error, yaw_error


def _axle_forces(params, fx_wanted, slip, load):
    """Tyre forces of one axle inside the friction ellipse: (Fx, Fy) in N."""
    limit = params.friction_mu * load
    fx = jnp.clip(fx_wanted, -limit, limit)
    fy = limit * jnp.sin(params.pacejka_c * jnp.arctan(params.pacejka_b * slip))
    fy_room = jnp.sqrt(jnp.maximum(limit * limit - fx * fx, 0.0))
    return fx, jnp.clip(fy, -fy_room, fy_room)


def substep(params: VehicleParams, state: VehicleState, steer, throttle, brake):
    """Advance the car by ``params.substep_s``; returns the new state and the body-frame accelerations
    (ax, ay of the CG in the vehicle frame, yaw, roll and pitch accelerations)."""
    p, h = params, params.substep_s
    m, g = p.mass_kg, GRAVITY_M_S2
    a, b, wheelbase = p.cg_to_front_axle_m, p.cg_to_rear_axle_m, p.wheelbase_m
    vx, vy, r = state.vx_m_s, state.vy_m_s, state.yaw_rate_rad_s
    moving = _smooth_sign(jnp.maximum(vx, 0.0), 0.3)  # 0 at standstill, 1 when rolling
    v_slip = jnp.maximum(vx, 2.0)  # regularises the slip angles at low speed
    slip_front = steer - jnp.arctan2(vy + a * r, v_slip)
    slip_rear = -jnp.arctan2(vy - b * r, v_slip)
    load_front, load_rear = m * g * b / wheelbase, m * g * a / wheelbase
    drive = throttle * jnp.minimum(p.max_drive_force_n, p.engine_power_w / jnp.maximum(vx, 1.0))
    brake_force = brake * p.friction_mu * m * g * _smooth_sign(vx, 0.05)
    fx_front, fy_front = _axle_forces(p, drive - p.brake_front_share * brake_force, slip_front, load_front)
    fx_rear, fy_rear = _axle_forces(p, -(1.0 - p.brake_front_share) * brake_force, slip_rear, load_rear)
    fy_front, fy_rear = fy_front * moving, fy_rear * moving
    resist = (0.5 * p.air_density_kg_m3 * p.drag_area_m2 * vx * vx + p.rolling_resistance * m * g) * _smooth_sign(vx, 0.05)
    cos_s, sin_s = jnp.cos(steer), jnp.sin(steer)
    ax = (fx_front * cos_s - fy_front * sin_s + fx_rear - resist) / m
    ay = (fx_front * sin_s + fy_front * cos_s + fy_rear) / m
    yaw_acc = (a * (fx_front * sin_s + fy_front * cos_s) - b * fy_rear) / p.yaw_inertia_kg_m2
    roll_acc = (
        m * ay * p.roll_arm_m * (1.0 - p.active_roll_gain)
        + m * g * p.roll_arm_m * jnp.sin(state.roll_rad)
        - p.roll_stiffness_nm_rad * state.roll_rad
        - p.roll_damping_nms_rad * state.roll_rate_rad_s
    ) / p.roll_inertia_kg_m2
    pitch_acc = (
        -m * ax * p.pitch_arm_m * (1.0 - p.active_pitch_gain)
        + m * g * p.pitch_arm_m * jnp.sin(state.pitch_rad)
        - p.pitch_stiffness_nm_rad * state.pitch_rad
        - p.pitch_damping_nms_rad * state.pitch_rate_rad_s
    ) / p.pitch_inertia_kg_m2
    r_new = (r + h * yaw_acc) * moving
    vx_new = jnp.maximum(vx + h * (ax + vy * r), 0.0)  # the scenarios never reverse
    vy_new = (vy + h * (ay - vx * r)) * moving
    roll_rate = state.roll_rate_rad_s + h * roll_acc
    pitch_rate = state.pitch_rate_rad_s + h * pitch_acc
    new = state.replace(
        vx_m_s=vx_new,
        vy_m_s=vy_new,
        yaw_rate_rad_s=r_new,
        roll_rad=state.roll_rad + h * roll_rate,
        roll_rate_rad_s=roll_rate,
        pitch_rad=state.pitch_rad + h * pitch_rate,
        pitch_rate_rad_s=pitch_rate,
    )
    return new, jnp.stack([ax, ay, yaw_acc, roll_acc, pitch_acc])


def head_cues(params: VehicleParams, state: VehicleState, accelerations):
    """Specific force (3) and angular velocity (3) at the head, in the body frame.

    Acceleration of the head point: ``a_cg + alpha x p + omega x (omega x p)`` with the body rates and
    accelerations (small-angle roll/pitch), then rotated into the body frame with gravity.
    """
    ax, ay, yaw_acc, roll_acc, pitch_acc = accelerations
    phi, theta = state.roll_rad, state.pitch_rad
    r = state.yaw_rate_rad_s
    omega_euler = jnp.stack([state.roll_rate_rad_s, state.pitch_rate_rad_s, r])
    alpha = jnp.stack([roll_acc, pitch_acc, yaw_acc])
    p = jnp.asarray(params.head_from_cg_m)
    a_head = jnp.stack([ax, ay, 0.0 * ax]) + jnp.cross(alpha, p) + jnp.cross(omega_euler, jnp.cross(omega_euler, p))
    # Body orientation in the yaw-aligned frame: R = Ry(theta) Rx(phi).
    cp, sp, ct, st = jnp.cos(phi), jnp.sin(phi), jnp.cos(theta), jnp.sin(theta)
    rot = jnp.array([[ct, st * sp, st * cp], [0.0 * ct, cp, -sp], [-st, ct * sp, ct * cp]])
    f_body = rot.T @ (a_head + jnp.array([0.0, 0.0, GRAVITY_M_S2]))
    # ZYX Euler rates (yaw rate r, pitch rate, roll rate) to body angular velocity.
    omega_body = jnp.stack(
        [
            state.roll_rate_rad_s - r * st,
            state.pitch_rate_rad_s * cp + r * ct * sp,
            r * ct * cp - state.pitch_rate_rad_s * sp,
        ]
    )
    return f_body, omega_body


def simulate(params: VehicleParams, targets: DriverTargets, initial: VehicleState | None = None):
    """Drive one car through targets (T,) per 12 ms output step (``lax.scan``; vmap it over drives).

    Returns a dict of (T, ...) arrays: ``f`` and ``omega`` at the head (body frame), and for checks and
    plots ``speed``, ``ax``, ``ay`` (CG, vehicle frame), ``yaw_rate``, ``roll``, ``pitch``, ``steer``,
    ``throttle``, ``brake``.
    """
    state0 = rest_state(targets.speed_m_s[0] * 0.0) if initial is None else initial
    h = params.substep_s * params.substeps

    def output_step(state, target):
        steer, throttle, brake, speed_error, yaw_error = driver(params, state, target)
        stop_integrating = target.brake_override >= 0.0
        state = state.replace(
            speed_error_integral_m=jnp.where(
                stop_integrating, 0.0, jnp.clip(state.speed_error_integral_m + h * speed_error, -5.0, 5.0)
            ),
            yaw_error_integral_rad=jnp.clip(0.995 * state.yaw_error_integral_rad + h * yaw_error, -0.5, 0.5),
        )

        def inner(s, _):
            return substep(params, s, steer, throttle, brake)

        state, accs = jax.lax.scan(inner, state, None, length=params.substeps)
        f, omega = head_cues(params, state, accs[-1])
        out = dict(
            f=f,
            omega=omega,
            speed=state.vx_m_s,
            ax=accs[-1, 0],
            ay=accs[-1, 1],
            yaw_rate=state.yaw_rate_rad_s,
            roll=state.roll_rad,
            pitch=state.pitch_rad,
            steer=steer,
            throttle=throttle,
            brake=brake,
        )
        return state, out

    return jax.lax.scan(output_step, state0, targets)[1]
