"""Nonlinear model predictive control after Katliar et al. 2018 (CasADi), the paper's second opponent.

    mca = NMPCMCA(robot, config)                 # real-time iteration, 60 stages of 48 ms (2.88 s)
    mca.preview(f_ref, omega_ref)                # the whole drive is known in advance (a prerecorded one)
    report = run_loop(mca, f_ref, omega_ref)

Model: each joint a double integrator, state x = (q, qdot) (rad, rad/s), input u = qddot (rad/s^2), held
for a stage of ``stage_steps`` platform steps and integrated exactly as the platform model integrates
(semi-implicit Euler per 12 ms step). Outputs: the specific force and angular velocity at the head in the
cockpit frame C from the forward kinematics and its first two time derivatives (CasADi expressions
built from the same DH constants as ``jaxmca.kinematics``; a test holds them equal). Cost per stage:
squared tracking error of f (m/s^2) and omega (rad/s) against the reference, plus small costs on the
joints' deviation from neutral (the washout), their velocity and the input; optionally (as Katliar et al.
and the MPI NMPC do) the cost on what the driver perceives: the vestibular model of ``jaxmca.vestibular``
on the felt-minus-reference cues as 12 more states, its output above the perception thresholds, and the
roll and pitch rate above the canals' thresholds (``perceived_weight``, ``tilt_rate_weight``); hard bounds on q, qdot, qddot
and a braking-distance (stoppability) constraint ``q + qdot |qdot| / (2 qddot_max)`` inside the range.
Multiple shooting: every stage's state is a decision variable, tied to the next by the dynamics.

Solvers: ``"rti"``, a real-time iteration (Diehl): per stage one Gauss-Newton SQP step from the previous
plan shifted by one stage, a sparse convex QP (OSQP through ``casadi.conic``; the braking constraint
linearised), or ``sqp_iterations`` of them; ``"ipopt"``, the exact NLP to convergence (the reference
that shows what RTI loses). The applied qddot goes through ``platform.step_joint_acc`` (the same limiter
as every MCA). Every solve's time and status is recorded; a failed one falls back to the previous plan
shifted (``fallback_plan``), and with no plan left, to braking (``fallback_brake``).

The NMPC knows the future reference over its horizon (``preview``): an advantage a real-time MCA in a
live simulation, and the DRL policy, do not have. Without ``preview`` it holds the current reference
over the horizon.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time

import numpy as np

from jaxmca import envelope, kinematics, platform, vestibular
from jaxmca.constants import GRAVITY_M_S2
from jaxmca.deploy.mca import Command
from jaxmca.envelope import CockpitEnvelope
from jaxmca.records import NumberRecord

SOLVERS = ("rti", "ipopt")
PREVIEWS = ("full", "hold")
SLACK_QUADRATIC = 1e-2
"""A small quadratic cost per slack squared, beside the L1 penalty: keeps the QP's Hessian positive definite."""
UNBOUNDED = 100.0
"""Stands for no bound in the QP, in bound-room units: far beyond any reachable value (HPIPM wants finite
bounds, and converges in fewer iterations when they are not vast)."""
VESTIBULAR_BOUND = 1e4
"""The box on the vestibular states in the QP (their units: those of the cues, ``vestibular.state_space``):
far beyond any error a drive can have (a state there makes the solve fail, and the fallback brakes)."""
HPIPM_MODE = "robust"
"""HPIPM's algorithm variant. Measured on a 12 s circle (2026-12-20): with the vestibular states 'speed'
stopped at its 100 iterations on 6 of 250 solves, 'robust' on none at a lower mean time (43 against 46 ms);
without them, 1 and 0 failures at the same time."""
DEAD_ZONE_SMOOTHING = 0.1
"""Width (threshold units) over which the perceived cost's dead zone of one threshold is rounded off, so
that Gauss-Newton sees a gradient at its edge."""


@dataclasses.dataclass(frozen=True)
class NMPCConfig(NumberRecord):
    """The horizon and the cost weights; the weights multiply squared errors in the units named."""

    record_name = "nmpc"

    horizon_stages: int = 60
    stage_steps: int = 4
    """Platform steps (12 ms each) per stage: 48 ms; the NMPC re-plans once per stage."""
    f_weight: float = 1.0
    """Per (m/s^2)^2 of specific-force error, each axis."""
    omega_weight: float = 32.8
    """Per (rad/s)^2 of angular-velocity error: J weighs omega 0.1 per deg/s, (0.1 * 180 / pi)^2."""
    q_weight: float = 1.0
    """Per rad^2 of joint deviation from the neutral pose (pulls the platform back: the washout)."""
    qd_weight: float = 0.1
    """Per (rad/s)^2 of joint velocity."""
    qdd_weight: float = 1e-3
    """Per (rad/s^2)^2 of joint acceleration (the input)."""
    sqp_iterations: int = 1
    """Gauss-Newton SQP iterations per stage for ``"rti"`` (1: the real-time iteration)."""
    preview: str = "full"
    """What the horizon knows of the reference: ``"full"`` the recorded future (an offline bound: needs
    ``NMPCMCA.preview``), ``"hold"`` the current reference held over the horizon (what a live simulator
    knows; a preview is ignored)."""
    envelope: bool = False
    """Keep the cockpit inside ``jaxmca.envelope.CockpitEnvelope`` (roll, pitch, yaw from neutral, the head
    box, felt f_z) at every stage but the last, as soft constraints (``envelope_margin``, ``slack_weight``)."""
    envelope_stride: int = 1
    """The envelope is constrained at every ``envelope_stride``-th stage (from stage 0): fewer QP rows."""
    envelope_margin: float = 0.1
    """Share of each envelope bound's room at neutral (``envelope.scales``) kept free for the error of
    the constraints' linearisation and of the stage model."""
    slack_weight: float = 1e4
    """Exact L1 penalty per unit of envelope violation (in units of each bound's room): large enough that
    the slacks are zero whenever the constraints can be met, so the QP is feasible from any start."""
    terminal_qd_weight: float = 0.0
    """Per (rad/s)^2 of joint velocity at the horizon's end, beside ``qd_weight``: ends the plan slow, so
    the platform can still stop inside the envelope after it."""
    perceived_weight: float = 0.0
    """Per squared threshold unit of perceived error above its threshold, each of the six channels: the
    vestibular model (``jaxmca.vestibular``) on felt minus reference cues, counted as the perception score
    counts it (a dead zone of one threshold, ``DEAD_ZONE_SMOOTHING``). Above 0 the model's 12 states join
    the NMPC's state, tracked from the cues felt at every 12 ms step."""
    tilt_rate_weight: float = 0.0
    """Per squared threshold unit of roll and pitch rate error above the canals' thresholds (2.04 and 2.07
    deg/s, the same dead zone): tilt coordination that the driver would feel as rotation."""

    def __post_init__(self):
        if self.preview not in PREVIEWS:
            raise ValueError(f"nmpc 'preview': {self.preview!r} is none of {', '.join(PREVIEWS)}")
        if not 0.0 <= self.envelope_margin < 1.0 or self.slack_weight <= 0.0:
            raise ValueError(f"nmpc: need 0 <= envelope_margin < 1 and slack_weight > 0, got {self.envelope_margin}, {self.slack_weight}")
        for name in ("f_weight", "omega_weight", "q_weight", "qd_weight", "qdd_weight", "terminal_qd_weight", "perceived_weight", "tilt_rate_weight"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"nmpc {name!r}: need a weight >= 0, got {getattr(self, name)}")

    @property
    def vestibular_states(self) -> int:
        """How many states the vestibular model adds to the NMPC's 12 (12 with a perceived cost, else 0)."""
        return 12 if self.perceived_weight > 0.0 else 0


def head_cue_function(robot):
    """CasADi ``Function`` (q, qd, qdd) -> (f (3), omega (3)): the specific force T^T (a - g) (m/s^2)
    and angular velocity (rad/s) at the head in the cockpit frame C, from the forward kinematics of
    ``jaxmca.kinematics`` (its DH constants) and its time derivatives. Also returns the head pose
    function q -> (position (3), rotation (3, 3)) for tests."""
    import casadi as ca

    (sin_cos_part, const_part), (angle_map, offsets) = kinematics.kinematic_constants(robot, np)
    q, qd, qdd = (ca.SX.sym(name, 6) for name in ("q", "qd", "qdd"))
    sines = ca.sin(ca.mtimes(ca.DM(angle_map.T), q) + ca.DM(offsets))  # (sin theta_i, cos theta_i) pairs
    head = ca.SX.eye(4)
    for i in range(6):
        flat = sines[2 * i] * ca.DM(sin_cos_part[i, 0]) + sines[2 * i + 1] * ca.DM(sin_cos_part[i, 1]) + ca.DM(const_part[i])
        head = ca.mtimes(head, ca.reshape(flat, 4, 4).T)  # the row-major 16 entries of the link transform
    pos, rot = head[:3, 3], head[:3, :3]
    vel = ca.jtimes(pos, q, qd)
    acc = ca.jtimes(vel, q, qd) + ca.jtimes(pos, q, qdd)
    rot_dot = ca.reshape(ca.jtimes(ca.reshape(rot, 9, 1), q, qd), 3, 3)
    omega_skew = ca.mtimes(rot.T, rot_dot)
    omega = ca.vertcat(omega_skew[2, 1], omega_skew[0, 2], omega_skew[1, 0])
    force = ca.mtimes(rot.T, acc - ca.DM([0.0, 0.0, -GRAVITY_M_S2]))
    cues = ca.Function("head_cues", [q, qd, qdd], [force, omega])
    pose = ca.Function("head_pose", [q], [pos, rot])
    return cues, pose


def envelope_function(robot, cockpit: CockpitEnvelope = CockpitEnvelope()):
    """CasADi ``Function`` (x (12), qdd (6)) -> (7,): the envelope quantities of ``jaxmca.envelope`` divided
    by their room at neutral (``envelope.scales``): roll, pitch, yaw of the cockpit against its neutral
    orientation, the head's offset from its neutral position (W), and the felt f_z less its floor; with
    the bounds (lo (7,), hi (7,)) they must stay inside (-1..1 and f_z >= 0, before any margin)."""
    import casadi as ca

    cues, pose = head_cue_function(robot)
    x, qdd = ca.SX.sym("x", 12), ca.SX.sym("qdd", 6)
    pos0, rot0 = kinematics.head_pose(robot, robot.q_neutral_rad)
    pos, rot = pose(x[:6])
    m = ca.mtimes(ca.DM(rot0.T), rot)
    euler = ca.vertcat(ca.atan2(m[2, 1], m[2, 2]), ca.atan2(-m[2, 0], ca.sqrt(m[2, 1] ** 2 + m[2, 2] ** 2)), ca.atan2(m[1, 0], m[0, 0]))
    force, _ = cues(x[:6], x[6:], qdd)
    scales = envelope.scales(cockpit)
    values = ca.vertcat(euler, pos - ca.DM(pos0), force[2] - cockpit.f_z_min_m_s2) / ca.DM(scales)
    lo, hi = np.r_[-np.ones(6), 0.0], np.r_[np.ones(6), np.inf]
    return ca.Function("envelope", [x, qdd], [values]), lo, hi


def dead_zone(z, width: float = DEAD_ZONE_SMOOTHING):
    """What lies beyond +-1 of z (``sign(z) max(|z| - 1, 0)``), rounded off over ``width``: a CasADi expression (a ``DM`` for numbers)."""
    import casadi as ca

    return 0.5 * ((z - 1.0) + ca.sqrt((z - 1.0) ** 2 + width**2)) - 0.5 * ((-z - 1.0) + ca.sqrt((z + 1.0) ** 2 + width**2))


def stage_matrices(config: NMPCConfig, dt_s: float):
    """(A (12, 12), B (12, 6)) of one stage: ``stage_steps`` semi-implicit Euler steps of dt_s at a
    constant qddot, exactly as the platform integrates."""
    n, eye = config.stage_steps, np.eye(6)
    a = np.block([[eye, n * dt_s * eye], [np.zeros((6, 6)), eye]])
    b = np.vstack([n * (n + 1) / 2 * dt_s**2 * eye, n * dt_s * eye])
    return a, b


def compiled() -> dict:
    """CasADi options that compile a function to machine code with the system's C compiler (several times
    faster to evaluate than CasADi's virtual machine; a few seconds to build), or none if there is no
    compiler (``cc`` or ``gcc`` on the PATH). The source and the library go to ``<tmp>/jaxmca-casadi/``
    under names unique to the function (never into the working directory); CasADi removes them when
    the function is destroyed."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        return {}
    directory = os.path.join(tempfile.gettempdir(), "jaxmca-casadi")
    os.makedirs(directory, exist_ok=True)
    return {"jit": True, "compiler": "shell", "jit_name": "nmpc_stage", "jit_temp_suffix": True,
            "jit_options": {"compiler": compiler, "flags": ["-O1"], "verbose": False, "directory": directory + os.sep}}


class _Problem:
    """The NMPC's optimisation problem for one horizon; ``solve`` returns (w, ok, status, iterations).

    Decision vector w: per stage k = 0..N-1 the state x_k (q, qd: 12, then with a perceived cost the
    vestibular model's 12) and the input u_k (qdd: 6, then with the envelope its slack), then x_N. The
    envelope rows of stage k (on x_k and qdd_k) are soft: ``lo - s_k <= e(x_k, qdd_k) <= hi + s_k`` with
    one ``s_k >= 0`` for all seven, paid ``slack_weight`` per unit. The vestibular states v move as
    ``v_k+1 = A_d v_k + B_d (cues(x_k, qdd_k) - ref_k)`` (``vestibular.sampled`` at the stage's length, the
    cues at the stage's start held over it), and the perceived error of stage k is the model's output at
    its end."""

    def __init__(self, robot, config: NMPCConfig, dt_s: float, solver: str):
        import casadi as ca

        if solver not in SOLVERS:
            raise ValueError(f"nmpc solver {solver!r}: choose from {', '.join(SOLVERS)}")
        self.solver, self.config = solver, config
        n_stages, lim = config.horizon_stages, robot.limits
        self.n_envelope = len(envelope.MARGIN_NAMES) if config.envelope else 0
        self.n_slack = 1 if config.envelope else 0  # one per stage, for its largest violation (an exact L-infinity penalty)
        self.n_vestibular = config.vestibular_states
        self.nx = nx = 12 + self.n_vestibular
        self.stage_size = ns = nx + 6 + self.n_slack
        self.nw = ns * n_stages + nx
        cues, _ = head_cue_function(robot)
        a_stage, b_stage = stage_matrices(config, dt_s)
        a_vest, b_vest, c_vest, d_vest = (ca.DM(m) for m in vestibular.sampled(config.stage_steps * dt_s))
        q0 = robot.q_neutral_rad

        x, u, ref = ca.SX.sym("x", nx), ca.SX.sym("u", 6 + self.n_slack), ca.SX.sym("ref", 6)
        qdd, slack = u[:6], u[6:]
        f, omega = cues(x[:6], x[6:12], qdd)
        error = ca.vertcat(f, omega) - ref
        root = np.sqrt
        parts = [root(config.f_weight) * (f - ref[:3]), root(config.omega_weight) * (omega - ref[3:]),
                 root(config.q_weight) * (x[:6] - q0), root(config.qd_weight) * x[6:12], root(config.qdd_weight) * qdd,
                 root(SLACK_QUADRATIC) * slack]
        if self.n_vestibular:
            perceived = ca.mtimes(c_vest, ca.mtimes(a_vest, x[12:]) + ca.mtimes(b_vest, error)) + ca.mtimes(d_vest, error)
            parts.append(root(config.perceived_weight) * dead_zone(perceived / ca.DM(vestibular.perceived_thresholds(dt_s))))
        if config.tilt_rate_weight > 0.0:
            parts.append(root(config.tilt_rate_weight) * dead_zone(error[3:5] / ca.DM(vestibular.THRESHOLDS[3:5])))
        residual = ca.vertcat(*parts)
        terminal = ca.vertcat(root(config.q_weight) * (x[:6] - q0), root(config.qd_weight + config.terminal_qd_weight) * x[6:12])
        brake = x[:6] + x[6:12] * ca.fabs(x[6:12]) / (2.0 * lim.qdd_max_rad_s2)
        slack_cost = config.slack_weight * ca.sum1(slack) if self.n_slack else 0.0
        if self.n_slack:
            env, env_lo, env_hi = envelope_function(robot)
            room = 1.0 - config.envelope_margin
            env_lo, env_hi = np.r_[env_lo[:6] * room, config.envelope_margin], np.r_[env_hi[:6] * room, UNBOUNDED]

        def split(w):
            """(states x_0..x_N (nx, N + 1), inputs u_0..u_N-1 (6 + slacks, N)) of the decision vector."""
            stages = ca.reshape(w[: ns * n_stages], ns, n_stages)
            return ca.horzcat(stages[:nx, :], w[ns * n_stages:]), stages[nx:, :]

        def gaps(states, inputs):
            """(12, N): A x_k + B u_k - x_k+1 of the joints, zero where the plan is continuous."""
            return ca.mtimes(ca.DM(a_stage), states[:12, :-1]) + ca.mtimes(ca.DM(b_stage), inputs[:6, :]) - states[:12, 1:]

        w, refs = ca.MX.sym("w", self.nw), ca.MX.sym("refs", 6, n_stages)
        states, inputs = split(w)
        self.lbx, self.ubx = self._bounds(lim, n_stages, self.n_slack, self.n_vestibular)
        q_lo, q_hi = np.tile(lim.q_min_rad, n_stages), np.tile(lim.q_max_rad, n_stages)

        if solver == "ipopt":
            stage_cost = ca.Function("stage_cost", [x, u, ref], [ca.sumsqr(residual) + slack_cost]).map(n_stages)
            terminal_cost = ca.Function("terminal_cost", [x], [ca.sumsqr(terminal)])
            brakes = ca.Function("brake", [x], [brake]).map(n_stages)
            objective = ca.sum2(stage_cost(states[:, :-1], inputs, refs)) + terminal_cost(states[:, -1])
            g = [ca.vec(gaps(states, inputs)), ca.vec(brakes(states[:, 1:]))]
            lbg, ubg = [np.zeros(12 * n_stages), q_lo], [np.zeros(12 * n_stages), q_hi]
            if self.n_vestibular:
                moved = ca.Function("vestibular_next", [x, u, ref], [ca.mtimes(a_vest, x[12:]) + ca.mtimes(b_vest, error)]).map(n_stages)
                g.append(ca.vec(moved(states[:, :-1], inputs, refs) - states[12:, 1:]))
                lbg, ubg = lbg + [np.zeros(12 * n_stages)], ubg + [np.zeros(12 * n_stages)]
            if self.n_slack:
                kept = list(range(0, n_stages, config.envelope_stride))
                values = env.map(len(kept))(states[:12, kept], inputs[:6, kept])
                slacks = ca.repmat(inputs[6:, kept], self.n_envelope, 1)
                g += [ca.vec(values + slacks), ca.vec(values - slacks)]
                lbg += [np.tile(env_lo, len(kept)), np.full(self.n_envelope * len(kept), -UNBOUNDED)]
                ubg += [np.full(self.n_envelope * len(kept), UNBOUNDED), np.tile(env_hi, len(kept))]
            self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
            nlp = {"x": w, "p": ca.vec(refs), "f": objective, "g": ca.vertcat(*g)}
            self.nlp = ca.nlpsol("nmpc", "ipopt", nlp, {"expand": True, "print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 500}})
            return

        # RTI: the Gauss-Newton QP at the linearisation point w, in absolute variables; the slacks' L1
        # penalty is the linear part of their cost.
        z = ca.vertcat(x, u)
        jac, jac_t = ca.jacobian(residual, z), ca.jacobian(terminal, x)
        linear = ca.DM(np.r_[np.zeros(nx + 6), np.full(self.n_slack, config.slack_weight)])
        stage_qp = ca.Function("stage_qp", [z, ref], [ca.mtimes(jac.T, jac), ca.mtimes(jac.T, residual - ca.mtimes(jac, z)) + linear],
                               compiled()).map(n_stages)
        terminal_qp = ca.Function("terminal_qp", [x], [ca.mtimes(jac_t.T, jac_t), ca.mtimes(jac_t.T, terminal - ca.mtimes(jac_t, x))])
        hess, grad = stage_qp(ca.vertcat(states[:, :-1], inputs), refs)
        hess_t, grad_t = terminal_qp(states[:, -1])
        h = ca.diagcat(*[hess[:, ns * k: ns * k + ns] for k in range(n_stages)], hess_t)
        g = ca.vertcat(ca.vec(grad), grad_t)
        # The braking rows linearised at x_1..x_N: q + (|qd| / qdd_max) qd inside the range shifted by
        # qd |qd| / (2 qdd_max) (all at the linearisation point).
        qd_now, qdd_max = states[6:12, 1:], ca.repmat(ca.DM(lim.qdd_max_rad_s2), 1, n_stages)
        slope, shift = ca.fabs(qd_now) / qdd_max, qd_now * ca.fabs(qd_now) / (2.0 * qdd_max)
        v = ca.MX.sym("v", self.nw)
        v_states, v_inputs = split(v)
        gap_rows = gaps(v_states, v_inputs)
        brakes = v_states[:6, 1:] + slope * v_states[6:12, 1:]
        gap_lo = [np.zeros(12)] * n_stages
        joints = ca.SX.sym("joints", 18)  # (q, qd, qdd) of one stage
        if self.n_vestibular:  # the vestibular rows with the cues linearised at (x_k, qdd_k): cues(z) ~ C_k z + c_k
            cue_value = ca.vertcat(*cues(joints[:6], joints[6:12], joints[12:]))
            cue_jac = ca.jacobian(cue_value, joints)
            cue_lin = ca.Function("cue_lin", [joints], [cue_jac, cue_value - ca.mtimes(cue_jac, joints)], compiled()).map(n_stages)
            c_jac, c_const = cue_lin(ca.vertcat(states[:12, :-1], inputs[:6, :]))
            vest_rows, gap_lo = [], []
            for k in range(n_stages):
                z_k = ca.vertcat(v_states[:12, k], v_inputs[:6, k])
                vest_rows.append(ca.mtimes(a_vest, v_states[12:, k]) + ca.mtimes(b_vest, ca.mtimes(c_jac[:, 18 * k: 18 * k + 18], z_k)) - v_states[12:, k + 1])
                gap_lo.append(ca.vertcat(np.zeros(12), -ca.mtimes(b_vest, c_const[:, k] - refs[:, k])))
            gap_rows = ca.vertcat(gap_rows, ca.horzcat(*vest_rows))
        if self.n_slack:  # the envelope linearised at (x_k, qdd_k): e(z) ~ J_k z + c_k
            e = env(joints[:12], joints[12:])
            e_jac = ca.jacobian(e, joints)
            env_lin = ca.Function("env_lin", [joints], [e_jac, e - ca.mtimes(e_jac, joints)], compiled()).map(n_stages)
            env_jac, env_const = env_lin(ca.vertcat(states[:12, :-1], inputs[:6, :]))
        big = np.full(self.n_envelope, UNBOUNDED)

        def envelope_rows(k):
            """Stage k's soft envelope rows (J_k z_k + s_k >= lo - c_k, J_k z_k - s_k <= hi - c_k) and bounds."""
            if not self.n_slack or k % config.envelope_stride:
                return [], [], []
            lin = ca.mtimes(env_jac[:, 18 * k: 18 * k + 18], ca.vertcat(v_states[:12, k], v_inputs[:6, k]))
            c = env_const[:, k]
            slack = ca.repmat(v_inputs[6:, k], self.n_envelope, 1)
            return [lin + slack, lin - slack], [env_lo - c, -big], [big, env_hi - c]

        # HPIPM's order: stage by stage the gap (A_k x_k + B_k u_k - x_k+1), then the stage's own rows (the
        # braking of x_k, none for the fixed x_0; the envelope of x_k and u_k), the last stage's at the end.
        rows, lo, hi = [gap_rows[:, 0]], [gap_lo[0]], [gap_lo[0]]
        env_rows = envelope_rows(0)
        rows, lo, hi = rows + env_rows[0], lo + env_rows[1], hi + env_rows[2]
        q_lo, q_hi = q_lo.reshape(n_stages, 6), q_hi.reshape(n_stages, 6)
        for k in range(1, n_stages + 1):
            env_rows = envelope_rows(k) if k < n_stages else ([], [], [])
            rows += ([gap_rows[:, k]] if k < n_stages else []) + [brakes[:, k - 1]] + env_rows[0]
            lo += ([gap_lo[k]] if k < n_stages else []) + [q_lo[k - 1] + shift[:, k - 1]] + env_rows[1]
            hi += ([gap_lo[k]] if k < n_stages else []) + [q_hi[k - 1] + shift[:, k - 1]] + env_rows[2]
        a = ca.jacobian(ca.vertcat(*rows), v)  # linear in v: depends on w through the slopes and the Jacobians
        self.qp_data = ca.Function("qp_data", [w, refs], [h, g, a, ca.vertcat(*lo), ca.vertcat(*hi)])
        sparsity = {"h": self.qp_data.sparsity_out(0), "a": self.qp_data.sparsity_out(2)}
        n_env = 2 * self.n_envelope
        self.qp = ca.conic("nmpc_qp", "hpipm", sparsity, {
            "N": n_stages, "nx": [nx] * (n_stages + 1), "nu": [6 + self.n_slack] * n_stages + [0],
            "ng": [n_env] + [6 + (0 if k % config.envelope_stride else n_env) for k in range(1, n_stages)] + [6],
            "hpipm": {"mode": HPIPM_MODE, "iter_max": 100, "warm_start": 1},
            "error_on_fail": False})

    @staticmethod
    def _bounds(lim, n_stages, n_slack, n_vestibular):
        vest = np.full(n_vestibular, VESTIBULAR_BOUND)
        stage_lo = np.concatenate([lim.q_min_rad, -lim.qd_max_rad_s, -vest, -lim.qdd_max_rad_s2, np.zeros(n_slack)])
        stage_hi = np.concatenate([lim.q_max_rad, lim.qd_max_rad_s, vest, lim.qdd_max_rad_s2, np.full(n_slack, UNBOUNDED)])
        nx = 12 + n_vestibular
        lo = np.concatenate([np.tile(stage_lo, n_stages), stage_lo[:nx]])
        hi = np.concatenate([np.tile(stage_hi, n_stages), stage_hi[:nx]])
        return lo, hi

    def solve(self, w_guess, refs, x_now):
        """The plan w (nw,) from ``x_now`` (nx,) for ``refs`` (6, N), started at ``w_guess``; returns
        (w, ok, status, iterations)."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        lbx[: self.nx] = ubx[: self.nx] = x_now
        w_guess = np.clip(w_guess, lbx, ubx)
        if self.solver == "ipopt":
            out = self.nlp(x0=w_guess, p=refs.reshape(-1, order="F"), lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
            stats = self.nlp.stats()
            return np.array(out["x"]).ravel(), bool(stats["success"]), stats["return_status"], int(stats["iter_count"])
        w = w_guess
        for it in range(self.config.sqp_iterations):
            h, g, a, lba, uba = self.qp_data(w, refs)
            out = self.qp(h=h, g=g, a=a, lba=lba, uba=uba, lbx=lbx, ubx=ubx, x0=w)
            stats = self.qp.stats()
            if not stats["success"]:
                return w, False, str(stats["return_status"]), it + 1
            w = np.array(out["x"]).ravel()
        return w, bool(np.all(np.isfinite(w))), str(stats["return_status"]), self.config.sqp_iterations


@dataclasses.dataclass
class SolveRecord:
    """Every solve of a run: wall time (ms), whether it succeeded, the solver's status, iterations."""

    ms: list = dataclasses.field(default_factory=list)
    ok: list = dataclasses.field(default_factory=list)
    status: list = dataclasses.field(default_factory=list)
    iterations: list = dataclasses.field(default_factory=list)
    fallback_plan: int = 0
    """Stages that used the previous plan shifted, after a failed solve."""
    fallback_brake: int = 0
    """Steps that braked: a failed solve with no plan left."""
    slack_max: list = dataclasses.field(default_factory=list)
    """Per solve, the largest envelope slack of the plan at its first stage (bound-room units; 0 without
    the envelope): above 0 only where the envelope could not be kept."""

    def summary(self) -> dict:
        ms = np.asarray(self.ms)
        statuses, counts = np.unique(np.asarray(self.status, dtype=str), return_counts=True)
        return {"solves": len(ms), "failed": int(len(ms) - np.sum(self.ok)), "fallback_plan": self.fallback_plan,
                "fallback_brake": self.fallback_brake, "statuses": dict(zip(statuses.tolist(), counts.tolist())),
                "ms_mean": float(ms.mean()) if ms.size else float("nan"), "ms_std": float(ms.std()) if ms.size else float("nan"),
                "ms_p99": float(np.percentile(ms, 99)) if ms.size else float("nan"), "ms_max": float(ms.max()) if ms.size else float("nan"),
                "slack_max": float(np.max(self.slack_max)) if self.slack_max else 0.0,
                "solves_with_slack": int(np.sum(np.asarray(self.slack_max) > 1e-6))}


class NMPCMCA:
    """The NMPC as an MCA with the ``NumpyMCA`` step interface (references in the cockpit frame)."""

    def __init__(self, robot, config: platform.PlatformConfig, nmpc: NMPCConfig = NMPCConfig(), solver: str = "rti"):
        if nmpc.horizon_stages < 2 or nmpc.stage_steps < 1 or nmpc.sqp_iterations < 1 or nmpc.envelope_stride < 1:
            raise ValueError(f"nmpc: need horizon_stages >= 2, stage_steps >= 1, sqp_iterations >= 1, envelope_stride >= 1, got {nmpc}")
        self.robot, self.config, self.nmpc, self.solver = robot, config, nmpc, solver
        self.problem = _Problem(robot, nmpc, config.dt_s, solver)
        self.supervisor = None
        """A ``jaxmca.deploy.supervisor.Supervisor`` (None: none), as for ``NumpyMCA``."""
        self._preview = None
        self.reset()

    def preview(self, f_ref, omega_ref) -> None:
        """The whole drive's references (T, 3) + (T, 3), known in advance: the horizon sees the future.
        Cleared by nothing but another ``preview`` (``reset`` keeps it, as ``run_loop`` resets first)."""
        self._preview = np.concatenate([np.asarray(f_ref, np.float64), np.asarray(omega_ref, np.float64)], axis=1)

    def reset(self) -> None:
        self.state = platform.initial_state(self.robot, self.config)
        self.command_q_rad = self.state.q_rad
        x_rest = np.concatenate([self.state.q_rad, np.zeros(self.problem.nx - 6)])
        n, inputs = self.nmpc.horizon_stages, self.problem.stage_size - self.problem.nx
        self.plan = np.concatenate([np.tile(np.concatenate([x_rest, np.zeros(inputs)]), n), x_rest])
        self._plan_age = 0  # stages since the plan was made
        self._k = 0
        self._vestibular, self._last_reference = None, None  # the vestibular model's state, and the reference it was fed last
        self.solves = SolveRecord()
        if self.supervisor is not None:
            self.supervisor.reset()

    def _stage_references(self, now):
        """(6, N): the mean reference over each stage's platform steps, from the preview (the last value
        beyond its end), or ``now`` held (``preview="hold"``, or no preview given)."""
        n, steps = self.nmpc.horizon_stages, self.nmpc.stage_steps
        if self.nmpc.preview == "hold" or self._preview is None or self._k >= len(self._preview):
            return np.tile(now[:, None], (1, n))
        index = np.minimum(self._k + np.arange(n * steps), len(self._preview) - 1)
        return self._preview[index].reshape(n, steps, 6).mean(axis=1).T

    def _track_vestibular(self, now) -> None:
        """Feed the vestibular states (with a perceived cost) the cues the platform ``self.state`` gives
        less the reference of the step that reached it; at the first step, start them holding the
        first error (as the perception score's filters start)."""
        if not self.problem.n_vestibular:
            return
        s = self.state
        felt = np.concatenate([platform.specific_force(s.head_rot, s.head_acc_m_s2), s.head_rot.T @ s.head_omega_rad_s])
        if self._vestibular is None:
            self._vestibular = vestibular.held_state(felt - now)
        else:
            a, b, _, _ = vestibular.sampled(self.config.dt_s)
            self._vestibular = a @ self._vestibular + b @ (felt - self._last_reference)
        self._last_reference = now

    def _replan(self, now) -> None:
        x_now = np.concatenate([self.state.q_rad, self.state.qd_rad_s, np.zeros(0) if self._vestibular is None else self._vestibular])
        guess = self._shifted(self.plan, self._plan_age + 1)
        t0 = time.perf_counter()
        try:
            plan, ok, status, iterations = self.problem.solve(guess, self._stage_references(now), x_now)
        except RuntimeError as e:  # a CasADi evaluation error: counted as a failed solve
            plan, ok, status, iterations = guess, False, f"error: {e}"[:80], 0
        self.solves.ms.append((time.perf_counter() - t0) * 1e3)
        ok = ok and bool(np.all(np.isfinite(plan)))
        self.solves.ok.append(ok)
        self.solves.status.append(status)
        self.solves.iterations.append(iterations)
        self.solves.slack_max.append(float(np.max(plan[self.problem.nx + 6: self.problem.stage_size], initial=0.0)) if ok else 0.0)
        if ok:
            self.plan, self._plan_age = plan, 0
        else:
            self._plan_age += 1
            self.solves.fallback_plan += self._plan_age < self.nmpc.horizon_stages

    def _shifted(self, plan, stages):
        """The plan moved ``stages`` stages on: the tail repeats the last state at rest with no input."""
        n, size = self.nmpc.horizon_stages, self.problem.stage_size
        body = plan[: size * n].reshape(n, size)
        last = np.concatenate([plan[size * n:], np.zeros(size - self.problem.nx)])
        body = np.concatenate([body[stages:], np.tile(last, (min(stages, n), 1))])
        return np.concatenate([body.ravel(), plan[size * n:]])

    def _joint_acceleration(self, f_ref, omega_ref):
        """This step's joint accelerations (6,) rad/s^2 from the platform ``self.state``: re-plans at a
        stage's first step, then the plan's input for the stage the step is in."""
        now = np.concatenate([np.asarray(f_ref, np.float64), np.asarray(omega_ref, np.float64)])
        self._track_vestibular(now)
        if self._k % self.nmpc.stage_steps == 0:
            self._replan(now)
        return self._planned_input()

    def _planned_input(self):
        """The plan's input (6,) rad/s^2 for the stage the step is in; with no plan left, braking."""
        if self._plan_age < self.nmpc.horizon_stages:
            start = self.problem.stage_size * self._plan_age + self.problem.nx
            return self.plan[start: start + 6]
        self.solves.fallback_brake += 1  # no plan left: brake (the limiter caps the deceleration)
        return -self.state.qd_rad_s / self.config.dt_s

    def advise(self, state: platform.PlatformState, f_ref, omega_ref, replan_every_step: bool = False):
        """The joint accelerations (6,) rad/s^2 this NMPC would command for the next 12 ms from ``state``, a
        platform another controller drives (the expert's label in DAgger): its own platform becomes
        ``state``, it re-plans when a stage begins, as ``step`` does, from its last plan, and its clock
        advances; it moves nothing. ``replan_every_step``: it re-plans from ``state`` at every step (its
        horizon starting now, the last plan as the guess, shifted by a stage once per stage) and answers the
        first stage's input, so the label is the NMPC's answer to this state and not the input it planned for
        the stage from the state at the stage's start."""
        self.state = state
        if replan_every_step:
            now = np.concatenate([np.asarray(f_ref, np.float64), np.asarray(omega_ref, np.float64)])
            self._track_vestibular(now)
            if self._k % self.nmpc.stage_steps:
                self._plan_age -= 1  # the guess: the last plan unshifted (``_replan`` shifts by age + 1)
            self._replan(now)
            self._plan_age = max(self._plan_age, 0)
            qdd = self._planned_input()
        else:
            qdd = self._joint_acceleration(f_ref, omega_ref)
        self._k += 1
        return qdd

    def step(self, f_ref, omega_ref, measured_q=None) -> Command:
        """One 12 ms step (``measured_q`` is ignored: the NMPC runs on its own platform model)."""
        qdd = self._joint_acceleration(f_ref, omega_ref)
        previous = self.state
        self.state, felt = platform.step_joint_acc(self.robot, self.config, previous, qdd)
        supervised = False
        if self.supervisor is not None:
            self.state, felt, supervised = self.supervisor.filter(previous, self.state, felt)
        self.command_q_rad = self.state.q_rad
        self._k += 1
        s = self.state
        return Command(s.q_rad, felt.specific_force_m_s2, felt.omega_rad_s, s.head_pos_m, s.head_rot, bool(felt.input_rejected), False, supervised)
