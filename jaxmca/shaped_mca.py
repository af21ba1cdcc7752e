"""The shaped washout MCA (NumPy, no JAX): a policy network corrects the cues a classical washout is fed.

Outside ``jaxmca.deploy``, which the classical washout builds on (``deploy.online``, ``deploy.mca.Command``): this
MCA builds on both. ``load_mca`` loads any policy file.

Every 12 ms the network's action ``a`` (6,) for the DRL observation (``cueing.observation``, and with
``Shaping.observe_perceived`` the perceived error's memory, ``cueing.perceived_observation``), clipped to [-1, 1],
with ``Shaping.action_smoothing`` low-passed (``smoothed_action``) and, with ``Shaping.gate_full_margin``, faded
out near the envelope's edge (``authority``), shapes the references
(``shaped_cues``) and the classical washout (``baselines.washout.online_step``: its filters,
``platform.step_pose``, the supervisor) moves the platform on them. Trained by ``jaxmca.shaped_washout``;
the policy file names the washout's parameters and the shaping (``policy_file``: ``washout/``, ``shaping/``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxmca import cueing, envelope, platform, vestibular
from jaxmca.arrays import matmul
from jaxmca.baselines import washout
from jaxmca.deploy import policy_file
from jaxmca.deploy.loop import run_loop
from jaxmca.deploy.mca import Command, NumpyMCA, _reference, fall_back
from jaxmca.records import NumberRecord
from jaxmca.so3 import exp_map


@dataclasses.dataclass(frozen=True)
class Shaping(NumberRecord):
    """The network's authority over the washout's input: its action (in [-1, 1]) times these."""

    record_name = "shaping"

    f_scale_m_s2: float = 3.0
    """Added to each axis of the reference specific force (C frame), m/s^2, at |a| = 1."""
    omega_scale_rad_s: float = 0.3
    """Added to each axis of the reference angular velocity (C frame), rad/s, at |a| = 1."""
    observe_perceived: int = 0
    """1: the network also observes the perceived error's vestibular state (``cueing.perceived_observation``,
    after the 42 entries of ``cueing.observation``); 0: it does not."""
    gate_full_margin: float = 0.0
    """The authority gate (``authority``): at a pose whose relative envelope margin (``envelope.pose_margin`` of the
    default ``CockpitEnvelope``: 1 at neutral, 0 on the edge) is at least this the network has its full
    authority; below, it fades linearly to none at ``gate_zero_margin``, where the washout alone moves the
    platform. 0: no gate."""
    gate_zero_margin: float = 0.0
    """The relative pose margin at and below which the network has no authority (with ``gate_full_margin`` > 0)."""
    gate_tilt_full_margin: float = 0.0
    """With a gate: the cockpit's roll and pitch have a band of their own, full authority at and above this relative
    margin of theirs, fading to none at ``gate_tilt_zero_margin`` (the other bounds keep ``gate_full_margin``,
    ``gate_zero_margin``; the gate is the least of the bounds' shares); 0: the gate's band for the tilt too."""
    gate_tilt_zero_margin: float = 0.0
    """The relative roll or pitch margin at and below which the network has no authority (with
    ``gate_tilt_full_margin`` > 0)."""
    gate_head_full_margin: float = 0.0
    """With a gate: the head box (x, y, z) has a band of its own, as ``gate_tilt_full_margin`` for the tilt; 0: the
    gate's band for the head too."""
    gate_head_zero_margin: float = 0.0
    """The relative head-box margin at and below which the network has no authority (with ``gate_head_full_margin`` > 0)."""
    follower_weight_power: float = 0.0
    """The pose follower's IK weighting (``platform.follower_joint_weights``: joint j weighted by its acceleration
    limit over the largest, to this power), so that the joint slowest to change speed moves least; 0: unweighted,
    as the classical washout MCA's follower."""
    follower_rotation_weight_m_per_rad: float = 1.0
    """The pose follower's IK weight on the orientation error against the head position's
    (``platform.follower_task_weights``): where the joints cannot reach the washout's pose (A5's stop against a
    braking's nose-down pitch), 1 rad of tilt error costs as much as this many metres of head position; 1: the pose
    error unweighted, as the classical washout MCA's follower."""
    follower_pitch_weight_m_per_rad: float = 0.0
    """The follower's weight on the cockpit's pitch error alone (about its own y axis), in place of
    ``follower_rotation_weight_m_per_rad`` there (``platform.follower_task_weights``), so that a braking's pitch can be
    kept without giving up the head's lateral offset for the roll; 0: the rotation weight."""
    follower_stop_deceleration_fraction: float = 0.0
    """The pose follower brakes towards the joints' position limits at this fraction of each joint's ``qdd_max``
    (``platform.soft_stop_velocity``), so that a joint the washout's pose runs into its stop slows over a longer way
    instead of jolting the driver; 0 (or 1): the limiter's braking at ``qdd_max`` alone, as the classical washout
    MCA's follower."""
    gate_lookahead_s: float = 0.0
    """With a gate: it also takes the margin of the pose the platform would reach in this many seconds at its
    head's present velocity and angular velocity (W), so that the network fades out before a fast swing reaches
    the edge, while the follower can still brake; 0: the present poses alone."""
    observe_accelerations: int = 1
    """1: the network observes the joints' accelerations and the head's (``cueing.observation``'s ``qdd`` and
    ``head_acc``); 0: those entries are zero (``observation_mask``), so that the network's feedback goes through
    the platform's smoother states only (positions, velocities, the felt cues)."""
    action_smoothing: float = 0.0
    """The network's action (clipped to [-1, 1]) passes a first-order low-pass before it shapes the cues
    (``smoothed_action``): applied = this * the applied action of the step before + (1 - this) * the action, from
    zero at a drive's start. A time constant of 12 ms * this / (1 - this) (0.7: 28 ms), and a step-to-step
    alternation (the fastest a 12 ms loop can chatter) cut to (1 - this) / (1 + this) of itself; 0: none."""

    def __post_init__(self):
        if self.observe_perceived not in (0, 1):
            raise ValueError(f"shaping 'observe_perceived': expected 0 or 1, got {self.observe_perceived!r}")
        if self.observe_accelerations not in (0, 1):
            raise ValueError(f"shaping 'observe_accelerations': expected 0 or 1, got {self.observe_accelerations!r}")
        if not self.follower_rotation_weight_m_per_rad > 0.0:
            raise ValueError(f"shaping 'follower_rotation_weight_m_per_rad': expected a number > 0, got {self.follower_rotation_weight_m_per_rad!r}")
        if not self.follower_pitch_weight_m_per_rad >= 0.0:
            raise ValueError(f"shaping 'follower_pitch_weight_m_per_rad': expected a number >= 0, got {self.follower_pitch_weight_m_per_rad!r}")
        if not 0.0 <= self.follower_stop_deceleration_fraction <= 1.0:
            raise ValueError(f"shaping 'follower_stop_deceleration_fraction': expected a number in [0, 1], got {self.follower_stop_deceleration_fraction!r}")
        if not self.follower_weight_power >= 0.0:
            raise ValueError(f"shaping 'follower_weight_power': expected a number >= 0, got {self.follower_weight_power!r}")
        if not 0.0 <= self.action_smoothing < 1.0:
            raise ValueError(f"shaping 'action_smoothing': expected a number in [0, 1), got {self.action_smoothing!r}")
        if not self.gate_lookahead_s >= 0.0:
            raise ValueError(f"shaping 'gate_lookahead_s': expected a number >= 0, got {self.gate_lookahead_s!r}")
        if self.gate_full_margin != 0.0 and not 0.0 <= self.gate_zero_margin < self.gate_full_margin <= 1.0:
            raise ValueError("shaping 'gate_full_margin', 'gate_zero_margin': expected 0 <= gate_zero_margin < gate_full_margin <= 1 "
                             f"(or gate_full_margin 0: no gate), got {self.gate_full_margin!r}, {self.gate_zero_margin!r}")
        for bound in ("tilt", "head"):
            full, zero = getattr(self, f"gate_{bound}_full_margin"), getattr(self, f"gate_{bound}_zero_margin")
            if full != 0.0 and not (self.gate_full_margin != 0.0 and 0.0 <= zero < full <= 1.0):
                raise ValueError(f"shaping 'gate_{bound}_full_margin', 'gate_{bound}_zero_margin': expected a gate (gate_full_margin > 0) "
                                 f"and 0 <= gate_{bound}_zero_margin < gate_{bound}_full_margin <= 1 (or gate_{bound}_full_margin 0: "
                                 f"the gate's band), got {full!r}, {zero!r}")

    @property
    def observation_size(self) -> int:
        """The network's observation size: 42, or 54 with ``observe_perceived``."""
        return cueing.observation_size(bool(self.observe_perceived))


def observation_mask(shaping: Shaping) -> np.ndarray:
    """(``Shaping.observation_size``,) ones, with zeros on the entries the network does not observe
    (``Shaping.observe_accelerations``)."""
    mask = np.ones(shaping.observation_size)
    if not shaping.observe_accelerations:
        start = 0
        for name, size in cueing.OBSERVATION_FIELDS:
            if name in ("qdd", "head_acc"):
                mask[start:start + size] = 0.0
            start += size
    return mask


def gate_bands(shaping: Shaping) -> tuple[np.ndarray, np.ndarray]:
    """The gate's (full, zero) relative margins for each pose bound (6,) of ``envelope.MARGIN_NAMES``:
    ``Shaping.gate_full_margin`` and ``gate_zero_margin``, for roll and pitch ``gate_tilt_full_margin`` and
    ``gate_tilt_zero_margin`` where set, and for the head box ``gate_head_full_margin`` and ``gate_head_zero_margin``."""
    full, zero = np.full(6, shaping.gate_full_margin), np.full(6, shaping.gate_zero_margin)
    for bounds, bound in ((slice(0, 2), "tilt"), (slice(3, 6), "head")):
        if getattr(shaping, f"gate_{bound}_full_margin"):
            full[bounds], zero[bounds] = getattr(shaping, f"gate_{bound}_full_margin"), getattr(shaping, f"gate_{bound}_zero_margin")
    return full, zero


def authority(shaping: Shaping, head_origin_m, head_rot0, state: platform.PlatformState, filters: washout.WashoutState, xp=np):
    """The share (..., 1), in [0, 1], of the network's action that reaches the washout before a step: the least of
    ``bound_shares``; 1 without a gate. Near the envelope's edge the washout alone moves the cockpit."""
    if not shaping.gate_full_margin:
        return xp.ones(xp.shape(state.head_pos_m)[:-1] + (1,))
    return xp.min(bound_shares(shaping, head_origin_m, head_rot0, state, filters, xp), axis=-1, keepdims=True)


def bound_shares(shaping: Shaping, head_origin_m, head_rot0, state: platform.PlatformState, filters: washout.WashoutState, xp=np):
    """Each pose bound's share (..., 6) of the gate (``Shaping.gate_full_margin``, ``gate_bands``), in the order of
    ``envelope.MARGIN_NAMES``: on the bound's smallest relative margin of the platform ``state`` (its head in W), of
    the pose the washout's ``filters`` last suggested, which the platform follows with a lag and can overshoot, and,
    with ``Shaping.gate_lookahead_s``, of the platform's pose that far ahead at its present head velocity."""
    cockpit = envelope.CockpitEnvelope()
    offset, attitude = washout.suggested_pose(filters, xp)
    m = xp.minimum(envelope.relative_pose_margins(cockpit, head_origin_m, head_rot0, state.head_pos_m, state.head_rot, xp),
                   envelope.relative_pose_margins(cockpit, head_origin_m, head_rot0, head_origin_m + offset, matmul(attitude, head_rot0, xp), xp))
    if shaping.gate_lookahead_s:
        tau = shaping.gate_lookahead_s
        ahead_rot = matmul(exp_map(tau * state.head_omega_rad_s, xp), state.head_rot, xp)
        m = xp.minimum(m, envelope.relative_pose_margins(cockpit, head_origin_m, head_rot0, state.head_pos_m + tau * state.head_vel_m_s,
                                                         ahead_rot, xp))
    full, zero = gate_bands(shaping)
    return xp.clip((m - zero) / (full - zero), 0.0, 1.0)


def smoothed_action(shaping: Shaping, applied_before, action, xp=np):
    """The action (..., 6) that shapes the cues this step (``Shaping.action_smoothing``): the network's ``action``
    clipped to [-1, 1] (NaN: 0), low-passed with ``applied_before``, the one of the step before (zero at a
    drive's start); in [-1, 1]."""
    clipped = xp.clip(xp.where(xp.isnan(action), 0.0, action), -1.0, 1.0)
    return shaping.action_smoothing * applied_before + (1.0 - shaping.action_smoothing) * clipped


def shaped_cues(shaping: Shaping, f_ref, omega_ref, action, share=1.0, xp=np):
    """(f, omega) fed to the washout for the applied ``action`` (..., 6) (``smoothed_action``), clipped to [-1, 1]
    (NaN: 0), times ``share`` (``authority``)."""
    a = share * xp.clip(xp.where(xp.isnan(action), 0.0, action), -1.0, 1.0)
    return f_ref + shaping.f_scale_m_s2 * a[..., :3], omega_ref + shaping.omega_scale_rad_s * a[..., 3:]


class ShapedWashoutMCA:
    """A shaped-washout policy file's MCA, one NumPy step per 12 ms (``NumpyMCA``'s ``step``, ``reset``,
    ``supervisor``, ``step_to_neutral``, ``run_drive``, so the UDP server runs it; no compiled step, no closed loop:
    ``measured_q`` is ignored, as the washout's)."""

    backend = "numpy"
    closed_loop = False
    """It runs open loop on its own model: the server passes it no measured joints (as the washout MCA)."""

    def __init__(self, policy):
        if policy.washout is None:
            raise ValueError("ShapedWashoutMCA: the policy has no washout (not a shaped policy)")
        self.policy, self.robot, self.config, self.metadata = policy, policy.robot, policy.platform, policy.metadata
        self.preprocessing = policy.preprocessing
        self.params, self.shaping = washout.WashoutParams.from_dict(policy.washout), Shaping.from_dict(policy.shaping)
        """The classical washout and the shaping (``WashoutParams``, ``Shaping``) of the policy file's entries."""
        self.coeffs = washout.coefficients(self.params, self.config.dt_s)
        self.joint_weights = platform.follower_joint_weights(self.robot, self.shaping.follower_weight_power)
        self.task_weights = platform.follower_task_weights(self.shaping.follower_rotation_weight_m_per_rad, self.shaping.follower_pitch_weight_m_per_rad)
        self.stop_deceleration = platform.follower_stop_deceleration(self.robot, self.shaping.follower_stop_deceleration_fraction)
        self.mask = observation_mask(self.shaping)
        self.supervisor = None
        self.reset()

    def reset(self) -> None:
        """Start at rest at the neutral pose, the washout's filters at zero."""
        self.state = platform.initial_state(self.robot, self.config)
        self.head_origin_m, self.head_rot0 = self.state.head_pos_m, self.state.head_rot
        self.felt = cueing.rest_output(self.robot, self.state)
        self.filters = washout.initial_state()
        self.applied_action = np.zeros(6)
        """The action that shaped the cues at the last step (``smoothed_action``)."""
        self.perceived_state = None
        """The vestibular state (6, 2) of the perceived error (``Shaping.observe_perceived``); None: from the next
        reference on, as a driver who has sat still in it."""
        self.command_q_rad = self.state.q_rad
        if self.supervisor is not None:
            self.supervisor.reset()

    def step(self, f_ref, omega_ref, measured_q=None) -> Command:
        """One step: references in the vehicle frame (m/s^2, rad/s) -> ``Command`` (the washout's: NaN or inf
        references make the platform brake and hold)."""
        f_ref, omega_ref = _reference("f_ref", f_ref), _reference("omega_ref", omega_ref)
        obs = self.observation(f_ref, omega_ref)
        share = authority(self.shaping, self.head_origin_m, self.head_rot0, self.state, self.filters)
        self.applied_action = smoothed_action(self.shaping, self.applied_action, self.policy.action(obs))
        f, omega = shaped_cues(self.shaping, f_ref, omega_ref, self.applied_action, share)
        supervisor = self.supervisor
        active = supervisor is not None and supervisor.active
        self.filters, self.state, self.felt, supervised = washout.online_step(
            self.params, self.coeffs, self.robot, self.config, supervisor, self.head_origin_m, self.head_rot0, self.filters, self.state,
            active, f, omega, joint_weights=self.joint_weights, task_weights=self.task_weights, stop_deceleration_rad_s2=self.stop_deceleration)
        supervised = bool(supervised)
        if supervisor is not None:
            supervisor.active = supervised
            supervisor.steps_acted += supervised
        if self.shaping.observe_perceived:
            error = self._error(f_ref, omega_ref)
            if np.all(np.isfinite(error)):  # a reference that is not finite leaves the memory as it was
                self.perceived_state = vestibular.perceived_step(self.perceived_state, error)[1]
        return self._command(supervised)

    def observation(self, f_ref, omega_ref):
        """The network's observation before this step (``Shaping.observation_size``,): ``cueing.observation`` of the
        platform after the last step and the references now, the perceived error's memory after it
        (``Shaping.observe_perceived``), times ``observation_mask``."""
        obs = cueing.observation(self.robot, self.head_origin_m, self.state, self.felt, f_ref, omega_ref)
        if self.shaping.observe_perceived:
            obs = np.concatenate([obs, cueing.perceived_observation(self._perceived_state(f_ref, omega_ref))])
        return obs * self.mask

    def _error(self, f_ref, omega_ref):
        """Felt minus reference cues (6,) after the last step."""
        return np.concatenate([self.felt.specific_force_m_s2 - f_ref, self.felt.omega_rad_s - omega_ref])

    def _perceived_state(self, f_ref, omega_ref):
        """The perceived error's vestibular state before this step, as the training env's (``EnvState.vestibular``):
        at a drive's first reference (or the first after the watchdog) the steady state of the error now."""
        if self.perceived_state is None:
            error = self._error(f_ref, omega_ref)
            self.perceived_state = vestibular.filter_start(np.where(np.isfinite(error), error, 0.0))
        return self.perceived_state

    def step_to_neutral(self) -> Command:
        """One 12 ms step towards the neutral pose at rest instead of the policy (no reference: the server's
        watchdog), as ``NumpyMCA.step_to_neutral``: ``platform.step_pose`` towards neutral, inside every limit;
        the washout's filters restart at zero, so the drive resumes from neutral. ``Command.supervised`` is set."""
        self.state, self.felt = platform.step_pose(self.robot, self.config, self.state, self.head_origin_m, self.head_rot0)
        self.filters, self.perceived_state, self.applied_action = washout.initial_state(), None, np.zeros(6)
        return self._command(True)

    def _command(self, supervised: bool) -> Command:
        """The ``Command`` of the platform model's last step (the command is the model's q: open loop)."""
        s, o = self.state, self.felt
        self.command_q_rad = s.q_rad
        return Command(s.q_rad, o.specific_force_m_s2, o.omega_rad_s, s.head_pos_m, s.head_rot, bool(o.input_rejected), False, supervised)

    def run_drive(self, f_ref, omega_ref):
        """Reset, then step through a whole drive (T, 3) + (T, 3); returns the joint commands (T, 6) and the felt cues (T, 6)."""
        report = run_loop(self, f_ref, omega_ref)
        return report.q_rad, report.felt


def washout_alone(policy):
    """A shaped-washout ``Policy`` with its network's output layer zero: the washout its training started from (for a
    policy that learnt its washout, ``PPOConfig.shaping_washout_rate``, the one its metadata's ``washout_start``
    names) alone, on the policy's own follower (``Shaping.follower_weight_power``), which is where its training
    started; ``ValueError`` if it is not a shaped-washout policy."""
    if policy.variant != "shaped":
        raise ValueError(f"a {policy.variant} policy, not a shaped-washout one")
    *hidden, (weights, bias) = policy.layers
    start = policy.metadata.get("washout_start", policy.washout)
    return dataclasses.replace(policy, layers=[*hidden, (np.zeros_like(weights), np.zeros_like(bias))], compiled_source=None,
                               washout=washout.WashoutParams.from_dict(start).to_dict(), metadata=policy.metadata | {"washout_alone": True})


def load_mca(path, backend: str = "compiled"):
    """The MCA of a policy file: a ``NumpyMCA``, or for a shaped-washout policy (``Policy.variant`` 'shaped') a
    ``ShapedWashoutMCA`` (NumPy only: a ``CompiledStepWarning`` if ``backend`` asks for the compiled step);
    ``PolicyFileError`` naming the file if it cannot be used."""
    policy = policy_file.read(path)
    if policy.washout is None:
        return NumpyMCA(policy, backend)
    if backend == "compiled":
        fall_back("a shaped-washout policy has no compiled step")
    try:
        return ShapedWashoutMCA(policy)
    except ValueError as e:
        raise policy_file.PolicyFileError(f"{path}: {e}") from None
