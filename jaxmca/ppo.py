"""PPO settings as data, with presets, and the call into ``brax.training.agents.ppo.train``.

Brax's ``batch_size`` counts unroll segments: transitions per update = batch_size * unroll_length *
num_minibatches; a minibatch holds batch_size * unroll_length transitions.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math

from jaxmca import mlp

PRESETS: dict[str, dict] = {}
WARM_START_TEACHERS = ("feedback_washout", "feedback_washout_felt", "nmpc")
SHAPED_WASHOUTS = ("washout_felt",)
"""The classical washouts a ``shaped_washout`` policy can shape: 'washout_felt' (``baselines/washout_felt.json``)."""
"""What ``PPOConfig.warm_start`` may name: the feedback washout tuned on J (``baselines/feedback_washout_tuned.json``)
or on the perception score (``baselines/feedback_washout_felt.json``), ``warm_start.TEACHER_FILES``; or the
perception-tuned envelope NMPC in ``hold`` mode (``baselines/nmpc_felt.json``, ``jaxmca.imitation.nmpc_expert``)."""
SELECTIONS = ("J", "perceived")
"""What ``PPOConfig.selection`` may rank checkpoints by."""
ALGORITHMS = ("ppo", "apg")
"""What ``PPOConfig.algo`` may name: Brax PPO or analytic policy gradients (``jaxmca.apg``)."""


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax PPO hyperparameters plus the network and the environment window; with ``algo="apg"`` the analytic
    policy gradient's (``jaxmca.apg``), on the same networks."""

    num_timesteps: int = 20_000_000
    num_envs: int = 256
    unroll_length: int = 16
    batch_size: int = 64
    num_minibatches: int = 8
    num_updates_per_batch: int = 4
    learning_rate: float = 3e-4
    adaptive_kl: float | None = 0.01
    """Target KL per update for Brax's adaptive learning rate (None: fixed rate). With the small
    exploration noise a fixed rate moves the policy far (KL near 1) in one update."""
    discounting: float = 0.995
    gae_lambda: float = 0.95
    clipping_epsilon: float = 0.2
    entropy_cost: float = 0.0
    vf_loss_coefficient: float = 1.0  # brax halves the value loss again: this is SB3's vf_coef 0.5
    max_grad_norm: float | None = 0.5
    reward_scaling: float = 0.1
    policy_hidden: tuple = (64, 64)
    value_hidden: tuple = (256, 256)
    activation: str = "tanh"
    distribution: str = "normal"
    """'normal': Gaussian with a learnt state-independent log-std (as SB3), the platform clips actions
    to [-1, 1]; 'tanh_normal': Brax's tanh-squashed Gaussian."""
    init_noise_std: float = 0.1
    """Initial action noise of the 'normal' policy (jerk and angular acceleration are integrated, so
    large exploration noise drives the platform into its limits at once)."""
    obs_std_eps: float = 0.01
    """Added to the running observation variance (the observations are pre-scaled to order 1): keeps
    entries that barely vary early on (the platform at rest) from being blown up when they do."""
    num_evals: int = 20
    window_steps: int = 300
    """Steps of the longest reference window (an episode), 3.6 s at the default."""
    min_window_steps: int | None = None
    """Steps of the shortest window (None: ``window_steps``); each episode draws its length in between."""
    perturbed_start_fraction: float = 0.0
    """Share of episodes that start at rest at a perturbed pose instead of at neutral (to learn to recover)."""
    mirror_symmetric: bool = False
    """The policy and value networks are exactly left-right symmetric (``symmetric_ppo_networks``): the
    policy answers the mirrored observation with the mirrored action, the value is the same for both, as
    for the platform and the objective (``kinematics.mirror_joint_signs``). Nothing one side learns is
    missing on the other, and no braking or acceleration can leak into roll or yaw."""
    warm_start: str | None = None
    """'feedback_washout' (tuned on J) or 'feedback_washout_felt' (tuned on the perception score): before PPO,
    clone that feedback washout into the policy and value networks (``jaxmca.warm_start``); None: PPO from
    Brax's initialisation."""
    warm_start_noise: float = 0.0
    """Std of the Gaussian noise added to the teacher's actions in its demonstrations (DART)."""
    warm_start_updates: int = 3000
    """Adam updates of the behaviour cloning."""
    warm_start_batch: int = 4096
    """Transitions per behaviour-cloning update."""
    warm_start_learning_rate: float = 1e-3
    warm_start_final_learning_rate: float | None = None
    """The cloning's Adam rate after its last update, reached by cosine decay from
    ``warm_start_learning_rate`` over each fit's ``warm_start_updates`` (None: constant)."""
    warm_start_standardise_actions: bool = False
    """The cloning's action loss per entry in units of that entry's std over the demonstrations (False:
    the plain mean squared error, dominated by the largest actions)."""
    warm_start_env_steps: int = 0
    """Besides the whole training drives, demonstrations from the training env's own episodes (its
    windows, perturbed starts and envelope exits), ``warm_start_env_steps`` steps in each of
    ``num_envs`` envs (0: none)."""
    warm_start_stress_scale: float = 1.0
    """Besides the whole training drives, demonstrations on copies of them with ``f - g`` and omega
    scaled by this (``warm_start.stressed``): states harsher than the training drives reach, from which
    the teacher recovers (1: none)."""
    warm_start_relabelled_copies: int = 0
    """Besides the demonstrations, this many copies of their observations with the reference part
    (f_ref, omega_ref) taken from other random steps and the platform part kept, labelled by the teacher
    (it acts on the observation alone, so any observation has its exact label): references and platform
    states in combinations the training drives do not hold. The value fit leaves them out (0: none)."""
    warm_start_relabelled_jitter: float = 0.0
    """Std of the Gaussian noise added to every entry of the relabelled copies' observations, per unit
    of that entry's std over the demonstrations: the teacher ignores the joints and the felt f, and the
    clone learns to, instead of leaning on their correlations along the training drives (0: none)."""
    warm_start_mirrored: bool = False
    """Add the mirror image of every demonstration (left for right, ``warm_start.mirrored``; the
    teacher labels it): the clone learns a left-right symmetric washout, as its teacher is."""
    warm_start_expert_steps: int = 3000
    """With the NMPC as the teacher (``warm_start="nmpc"``): steps of the window each training drive gives
    per round (a random start per round; the NMPC costs a few ms per step)."""
    warm_start_expert_replan: bool = False
    """With the NMPC as the teacher: it re-plans at every step it labels, so a label answers the state it labels
    (off: once per 48 ms stage, as the NMPC runs, its label on 3 steps of 4 the stage's input planned from the
    stage's first state). Measured once: smoother labels, the same failing clone (BENCHMARKS.md)."""
    warm_start_dagger_rounds: int = 0
    """DAgger rounds after the first clone (``warm_start.warm_start_params``): the clone drives, the
    teacher labels the states it reaches, the clone goes on fitting on everything so far (0: none)."""
    float64_platform: bool = False
    """Run the platform model in float64 (``jax_enable_x64``; the networks stay float32), as the deployed
    NumPy MCA runs: in float32 zero actions drift the cockpit 0.5 m in 6 s (``benchmarks/float32_drift.py``).
    Needs a fixed learning rate (``adaptive_kl`` null): Brax's adaptive-KL optimiser fails under x64."""
    bank_every: int = 1
    """Model selection scores every ``bank_every``-th drive of the robustness bank (``datasets.SPLITS["bank"]``)
    besides the test drive (0: the test drive alone)."""
    selection: str = "J"
    """What model selection ranks checkpoints by after the envelope exits (``training.selection_key``), as
    the mean over the test drive and the bank: ``J`` (the paper's objective) or ``perceived`` (the
    perception score, ``metrics.perception``). The sweep optimises the same figure."""
    imitation_coef: float = 0.0
    """Weight of the imitation term added to PPO's loss (0: none): the squared distance of the policy's
    mean action from the ``warm_start`` teacher's action at the states PPO visits, per action entry in
    units of the policy's std, halved (as the mean's part of a KL to the teacher at the same std). It
    keeps PPO near the washout it starts from while the return improves it; needs ``warm_start``."""
    residual: bool = False
    """A residual policy, a separate variant of the MCA (not the pure policy): the platform takes the
    ``warm_start`` teacher's action plus the policy's (``MotionCueingEnv.with_base``), and the exported
    policy file carries the teacher's gains. The warm start then clones the residual that reproduces the
    teacher (zero), and the imitation term pulls towards it; needs ``warm_start``. With ``algo="apg"`` there is
    no clone: APG's start (a zero output layer) is the residual zero, the teacher exactly."""

    algo: str = "ppo"
    """The training method: 'ppo' (Brax PPO) or 'apg' (analytic policy gradients through the platform model,
    ``jaxmca.apg``: the same networks, checkpoints and selection; PPO's batch, unroll, clipping, value and
    discount settings unused; ``num_envs``, ``learning_rate``, ``max_grad_norm`` and the ``apg_*`` fields used)."""
    start_policy: str | None = None
    """A policy file (``.npz``; 'shipped': the shipped policy) whose network training starts from, its
    normaliser and policy (``export.start_params``; the value network fresh), instead of Brax's
    initialisation or a warm start; its network, robot and platform must be the run's. None: none."""
    apg_horizon_steps: int = 128
    """With ``algo="apg"``: steps of each update's unroll (back-propagation through time; 1.5 s at the default)."""
    apg_barrier: float = 1.0
    """With ``algo="apg"``: weight per step of the envelope barrier ``relu(b - margin)^2 / b^2`` (0: none)."""
    apg_barrier_margin: float = 0.25
    """With ``algo="apg"``: ``b``, the relative envelope margin (1 at neutral, 0 on the edge) below which the barrier acts."""
    apg_barrier_tilt_margin: float | None = None
    """With ``algo="apg"``: the barrier's ``b`` for the cockpit's roll and pitch alone (their relative margins,
    ``envelope.MARGIN_NAMES``), so that a sustained tilt (tilt coordination of a long braking or a circle) is not
    paid for until it nears the envelope's tilt; the other bounds keep ``apg_barrier_margin``. None: that one for all."""
    apg_barrier_head_margin: float | None = None
    """With ``algo="apg"``: the barrier's ``b`` for the head box (x, y, z) alone, as ``apg_barrier_tilt_margin`` for
    the tilt. None: ``apg_barrier_margin``."""
    apg_end_on_exit: bool = False
    """With ``algo="apg"``: an envelope exit ends the episode (the next window starts at rest), as in PPO; False:
    the episode goes on outside, paying the barrier (an exit that ends the episode carries no gradient)."""
    apg_tracking: float = 0.0
    """With ``algo="apg"``: weight per step of the mean squared difference between the action and what the
    platform did (``platform.action_for_rates`` of the head's motion): a gradient where the clip to [-1, 1]
    and the joint limiter give none (0: none)."""
    apg_action_weight: float = 0.0
    """With ``algo="apg"``: weight per step of the network's mean squared action (per unit of the action scales):
    for a ``residual`` policy a pull back towards its base, a bound on what it adds (0: none)."""
    apg_action_rate_weight: float = 0.0
    """With ``algo="apg"``: weight per step of the mean squared change of the network's action since the step
    before (per unit of the action scales, zero on a horizon's or an episode's first step): a price on an action
    that chatters from step to step, which shakes the wrist and makes the closed loop sensitive to rounding (0: none)."""
    apg_joint_jerk_weight: float = 0.0
    """With ``algo="apg"``: weight per step of the mean over the joints of the squared change of their acceleration
    over the step ((rad/s^2)^2 per step; the joints' jerk times 12 ms, squared): a price on a motion that shakes the
    arm, whatever makes it (0: none)."""
    apg_final_learning_rate: float | None = None
    """With ``algo="apg"``: Adam's rate after the run's last update, reached by cosine decay from ``learning_rate``
    over the run's updates (a resumed run: over those that remain; None: constant)."""
    apg_decay_start_fraction: float = 0.0
    """With ``apg_final_learning_rate``: the share of the run's updates at ``learning_rate`` before the cosine starts
    (0: it decays from the first update)."""
    apg_weight_average: float = 0.0
    """With ``algo="apg"``: the decay per update of an exponential moving average of the policy's weights, from
    its start (0.95: a memory of about 20 updates); the checkpoints, their selection and the returned policy are
    the average, while Adam goes on from the weights themselves (0: the weights themselves). A resumed run
    restarts the average at its checkpoint."""
    apg_critic_discount: float | None = None
    """With ``algo="apg"``: gamma per step of a critic (the value network trained on TD(lambda) targets of the
    horizons' costs, ``jaxmca.apg``'s note), whose value of the horizon's last observation ends each env's objective
    (0.995: a memory of about 200 steps, 2.4 s). None: no critic, the mean cost of the horizon alone."""
    apg_critic_lambda: float = 0.95
    """With ``apg_critic_discount``: lambda of the critic's TD(lambda) targets."""
    apg_critic_learning_rate: float = 1e-3
    """With ``apg_critic_discount``: Adam's rate for the critic."""
    apg_critic_iterations: int = 8
    """With ``apg_critic_discount``: the critic's Adam steps per update, each on all of the update's horizons."""
    apg_critic_warmup_updates: int = 0
    """With ``apg_critic_discount``: updates at the run's start that train the critic alone, the policy held (their
    env steps count towards ``num_timesteps``)."""
    shaped_washout: str | None = None
    """A shaped-washout policy, a separate variant of the MCA (``jaxmca.shaped_washout``): the network's action
    shapes the input of this classical washout ('washout_felt': the perception-tuned one, ``SHAPED_WASHOUTS``),
    which moves the platform; the exported policy file carries the washout's parameters. Needs ``algo="apg"`` and
    neither a warm start, a residual nor a start policy. None: the network moves the platform (jerk actions)."""
    shaping_f_scale_m_s2: float = 3.0
    """With ``shaped_washout``: the specific force (m/s^2, per axis) the action adds at |a| = 1."""
    shaping_omega_scale_rad_s: float = 0.3
    """With ``shaped_washout``: the angular velocity (rad/s, per axis) the action adds at |a| = 1."""
    shaping_gate_full_margin: float = 0.0
    """With ``shaped_washout``: the relative envelope margin of the pose above which the network has its full
    authority, fading to none at ``shaping_gate_zero_margin`` (``shaped_mca.authority``; 0: no gate)."""
    shaping_gate_zero_margin: float = 0.0
    """With ``shaped_washout`` and a gate: the relative pose margin at which the network has no authority left."""
    shaping_gate_tilt_full_margin: float | None = None
    """With ``shaped_washout`` and a gate: the roll's and pitch's own band, full authority at and above this relative
    margin of theirs (``Shaping.gate_tilt_full_margin``); None: the gate's band for the tilt too."""
    shaping_gate_tilt_zero_margin: float | None = None
    """With ``shaping_gate_tilt_full_margin``: the relative roll or pitch margin at which the network has no authority left."""
    shaping_gate_head_full_margin: float | None = None
    """With ``shaped_washout`` and a gate: the head box's own band (``Shaping.gate_head_full_margin``); None: the gate's."""
    shaping_gate_head_zero_margin: float | None = None
    """With ``shaping_gate_head_full_margin``: the relative head-box margin at which the network has no authority left."""
    shaping_follower_weight_power: float = 0.0
    """With ``shaped_washout``: the pose follower's IK weighting (``Shaping.follower_weight_power``; 0: unweighted)."""
    shaping_follower_rotation_weight_m_per_rad: float = 1.0
    """With ``shaped_washout``: the pose follower's IK weight on the orientation error, metres of head position per
    radian (``Shaping.follower_rotation_weight_m_per_rad``; 1: the pose error unweighted)."""
    shaping_follower_pitch_weight_m_per_rad: float = 0.0
    """With ``shaped_washout``: the follower's weight on the cockpit's pitch error alone
    (``Shaping.follower_pitch_weight_m_per_rad``; 0: ``shaping_follower_rotation_weight_m_per_rad``)."""
    shaping_follower_stop_deceleration_fraction: float = 0.0
    """With ``shaped_washout``: the follower brakes towards the joints' position limits at this fraction of each
    joint's ``qdd_max`` (``Shaping.follower_stop_deceleration_fraction``; 0: the limiter's braking alone)."""
    shaping_gate_lookahead_s: float = 0.0
    """With ``shaped_washout`` and a gate: the gate also takes the margin of the platform's pose this many seconds
    ahead at its present head velocity (``Shaping.gate_lookahead_s``; 0: the present poses alone)."""
    shaping_observe_accelerations: bool = True
    """With ``shaped_washout``: whether the network observes the joints' and the head's accelerations
    (``Shaping.observe_accelerations``; False: those entries are zero)."""
    shaping_action_smoothing: float = 0.0
    """With ``shaped_washout``: the low-pass on the network's action before it shapes the cues (``Shaping.action_smoothing``:
    applied = this * the step before's + (1 - this) * the action; 0: none)."""
    shaping_washout_rate: float = 0.0
    """With ``shaped_washout``: APG learns the washout's parameters with the network, each its start times
    exp(rate * θ), θ from 0 in the policy's parameters (``shaped_washout.learned_washout``): the rate of their
    logarithm's change against the network's weights' (Adam's steps are about ``learning_rate`` for both); the
    exported policy file carries the learnt washout. 0: the washout is fixed."""
    observe_perceived: bool = False
    """With ``shaped_washout``: the policy also observes the vestibular model's state of the perceived error
    (``cueing.perceived_observation``, 12 entries after the 42): the memory the perception score is made of."""

    def __post_init__(self):
        self._check_numbers()
        per_update = self.batch_size * self.num_minibatches
        if self.algo == "ppo" and per_update % self.num_envs:
            raise ValueError(f"PPO config: num_envs ({self.num_envs}) must divide batch_size * num_minibatches ({per_update})")
        if self.distribution not in ("normal", "tanh_normal"):
            raise ValueError(f"PPO config 'distribution': {self.distribution!r} is neither 'normal' nor 'tanh_normal'")
        if self.min_window_steps is not None and (isinstance(self.min_window_steps, bool) or not isinstance(self.min_window_steps, int)
                                                  or not 1 <= self.min_window_steps <= self.window_steps):
            raise ValueError(f"PPO config 'min_window_steps': must be null or an int in 1..window_steps ({self.window_steps}), got {self.min_window_steps!r}")
        if self.algo not in ALGORITHMS:
            raise ValueError(f"PPO config 'algo': {self.algo!r} is neither of {', '.join(ALGORITHMS)}")
        if self.algo == "apg" and self.imitation_coef > 0:
            raise ValueError("PPO config 'algo': 'apg' trains without an imitation term; 'imitation_coef' must be 0")
        if self.start_policy is not None and (not isinstance(self.start_policy, str) or self.warm_start is not None):
            raise ValueError(f"PPO config 'start_policy': must be null or a policy file, and needs 'warm_start' null, got {self.start_policy!r}")
        if self.selection not in SELECTIONS:
            raise ValueError(f"PPO config 'selection': {self.selection!r} is neither of {', '.join(SELECTIONS)}")
        if self.warm_start is not None and self.warm_start not in WARM_START_TEACHERS:
            raise ValueError(f"PPO config 'warm_start': {self.warm_start!r} is neither null nor one of {WARM_START_TEACHERS}")
        for name in ("float64_platform", "residual", "warm_start_standardise_actions", "warm_start_mirrored", "mirror_symmetric", "apg_end_on_exit",
                     "observe_perceived", "shaping_observe_accelerations"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"PPO config {name!r}: must be true or false, got {getattr(self, name)!r}")
        if self.float64_platform and self.adaptive_kl is not None:
            raise ValueError("PPO config 'float64_platform': needs 'adaptive_kl' null (Brax's adaptive-KL optimiser fails under float64)")
        if self.imitation_coef > 0 and self.warm_start is None:
            raise ValueError("PPO config 'imitation_coef': > 0 needs a teacher, but 'warm_start' is null")
        if self.residual and self.warm_start is None:
            raise ValueError("PPO config 'residual': true needs a base policy, but 'warm_start' is null")
        if self.warm_start == "nmpc" and (self.imitation_coef > 0 or self.residual or self.warm_start_stress_scale != 1.0
                                          or self.warm_start_env_steps or self.warm_start_relabelled_copies):
            raise ValueError("PPO config 'warm_start': 'nmpc' labels whole drives only; it takes no 'imitation_coef', 'residual', "
                             "'warm_start_stress_scale', 'warm_start_env_steps' or 'warm_start_relabelled_copies' (they need a washout teacher)")
        if self.warm_start_dagger_rounds > 0 and self.warm_start is None:
            raise ValueError("PPO config 'warm_start_dagger_rounds': > 0 needs a teacher, but 'warm_start' is null")
        if self.shaped_washout is not None and (self.shaped_washout not in SHAPED_WASHOUTS or self.algo != "apg" or self.warm_start is not None
                                                or self.residual or self.start_policy is not None):
            raise ValueError(f"PPO config 'shaped_washout': {self.shaped_washout!r} must be null or one of {', '.join(SHAPED_WASHOUTS)}, "
                             "with 'algo' 'apg' and no 'warm_start', 'residual' or 'start_policy'")
        if self.shaping_washout_rate and self.shaped_washout is None:
            raise ValueError("PPO config 'shaping_washout_rate': a learnt washout needs 'shaped_washout'")
        if self.observe_perceived is True and self.shaped_washout is None:
            raise ValueError("PPO config 'observe_perceived': true needs 'shaped_washout' (its MCA alone tracks the perceived error)")
        if self.shaping_gate_full_margin and self.shaping_gate_zero_margin >= self.shaping_gate_full_margin:
            raise ValueError("PPO config 'shaping_gate_zero_margin': must be below 'shaping_gate_full_margin' "
                             f"({self.shaping_gate_zero_margin!r} >= {self.shaping_gate_full_margin!r})")
        for bound in ("tilt", "head"):
            full, zero = getattr(self, f"shaping_gate_{bound}_full_margin"), getattr(self, f"shaping_gate_{bound}_zero_margin")
            if (full is None) != (zero is None) or (full is not None and (not self.shaping_gate_full_margin or zero >= full)):
                raise ValueError(f"PPO config 'shaping_gate_{bound}_full_margin', 'shaping_gate_{bound}_zero_margin': both null, or both "
                                 f"set with a gate ('shaping_gate_full_margin' > 0) and the zero margin below the full one, got {(full, zero)!r}")
        if self.activation not in mlp.ACTIVATIONS:
            raise ValueError(f"PPO config 'activation': {self.activation!r} is not one of {sorted(mlp.ACTIVATIONS)}")

    def _check_numbers(self):
        for name in _COUNT_FIELDS + _NONNEGATIVE_COUNTS:
            value, least = getattr(self, name), 0 if name in _NONNEGATIVE_COUNTS else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"PPO config {name!r}: must be an int >= {least}, got {value!r}")
        for name in ("policy_hidden", "value_hidden"):
            value = getattr(self, name)
            if not value or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in value):
                raise ValueError(f"PPO config {name!r}: must be a non-empty list of layer sizes >= 1, got {value!r}")
        for name, (rule, ok) in _NUMBER_RULES.items():
            value = getattr(self, name)
            if value is None and rule.endswith("or null"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not ok(value):
                raise ValueError(f"PPO config {name!r}: must be a finite number {rule}, got {value!r}")

    @property
    def transitions_per_update(self) -> int:
        return self.batch_size * self.unroll_length * self.num_minibatches

    def replace(self, **changes) -> "PPOConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "PPOConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"PPO config: unknown field(s) {', '.join(unknown)}")
        values = dict(values)
        for key in ("policy_hidden", "value_hidden"):
            if key in values:
                values[key] = tuple(values[key])
        return cls(**values)


_COUNT_FIELDS = ("num_timesteps", "num_envs", "unroll_length", "batch_size", "num_minibatches", "num_updates_per_batch", "num_evals", "window_steps",
                 "warm_start_updates", "warm_start_batch", "apg_horizon_steps", "apg_critic_iterations")
_NONNEGATIVE_COUNTS = ("apg_critic_warmup_updates", "warm_start_env_steps", "warm_start_expert_steps", "bank_every", "warm_start_dagger_rounds", "warm_start_relabelled_copies")
_NUMBER_RULES = {  # field: (the rule in words, the check)
    "learning_rate": ("> 0", lambda v: v > 0),
    "adaptive_kl": ("> 0 or null", lambda v: v > 0),
    "discounting": ("in (0, 1]", lambda v: 0 < v <= 1),
    "gae_lambda": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "clipping_epsilon": ("> 0", lambda v: v > 0),
    "entropy_cost": (">= 0", lambda v: v >= 0),
    "vf_loss_coefficient": (">= 0", lambda v: v >= 0),
    "max_grad_norm": ("> 0 or null", lambda v: v > 0),
    "reward_scaling": ("> 0", lambda v: v > 0),
    "init_noise_std": ("> 0", lambda v: v > 0),
    "obs_std_eps": (">= 0", lambda v: v >= 0),
    "perturbed_start_fraction": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "warm_start_learning_rate": ("> 0", lambda v: v > 0),
    "warm_start_final_learning_rate": ("> 0 or null", lambda v: v > 0),
    "warm_start_noise": (">= 0", lambda v: v >= 0),
    "warm_start_relabelled_jitter": (">= 0", lambda v: v >= 0),
    "warm_start_stress_scale": ("> 0", lambda v: v > 0),
    "imitation_coef": (">= 0", lambda v: v >= 0),
    "apg_barrier": (">= 0", lambda v: v >= 0),
    "apg_barrier_margin": ("in (0, 1]", lambda v: 0 < v <= 1),
    "apg_barrier_tilt_margin": ("in (0, 1] or null", lambda v: 0 < v <= 1),
    "apg_barrier_head_margin": ("in (0, 1] or null", lambda v: 0 < v <= 1),
    "apg_tracking": (">= 0", lambda v: v >= 0),
    "apg_action_weight": (">= 0", lambda v: v >= 0),
    "apg_action_rate_weight": (">= 0", lambda v: v >= 0),
    "apg_joint_jerk_weight": (">= 0", lambda v: v >= 0),
    "apg_final_learning_rate": ("> 0 or null", lambda v: v > 0),
    "apg_decay_start_fraction": ("in [0, 1)", lambda v: 0 <= v < 1),
    "apg_weight_average": ("in [0, 1)", lambda v: 0 <= v < 1),
    "apg_critic_discount": ("in (0, 1) or null", lambda v: 0 < v < 1),
    "apg_critic_lambda": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "apg_critic_learning_rate": ("> 0", lambda v: v > 0),
    "shaping_f_scale_m_s2": ("> 0", lambda v: v > 0),
    "shaping_omega_scale_rad_s": ("> 0", lambda v: v > 0),
    "shaping_gate_full_margin": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "shaping_gate_zero_margin": ("in [0, 1)", lambda v: 0 <= v < 1),
    "shaping_gate_tilt_full_margin": ("in (0, 1] or null", lambda v: 0 < v <= 1),
    "shaping_gate_tilt_zero_margin": ("in [0, 1) or null", lambda v: 0 <= v < 1),
    "shaping_gate_head_full_margin": ("in (0, 1] or null", lambda v: 0 < v <= 1),
    "shaping_gate_head_zero_margin": ("in [0, 1) or null", lambda v: 0 <= v < 1),
    "shaping_follower_weight_power": (">= 0", lambda v: v >= 0),
    "shaping_follower_rotation_weight_m_per_rad": ("> 0", lambda v: v > 0),
    "shaping_follower_pitch_weight_m_per_rad": (">= 0", lambda v: v >= 0),
    "shaping_follower_stop_deceleration_fraction": ("in [0, 1]", lambda v: 0 <= v <= 1),
    "shaping_gate_lookahead_s": (">= 0", lambda v: v >= 0),
    "shaping_action_smoothing": ("in [0, 1)", lambda v: 0 <= v < 1),
    "shaping_washout_rate": (">= 0", lambda v: v >= 0),
}

# The paper (Stable-Baselines3 names in brackets): n_steps 2^17 transitions per update
# = 32 x 32 x 128, minibatch 2^10 = 32 x 32, lr 0.000528, gamma 0.996273, 5 epochs, 2 x 1024 tanh
# policy and value nets, 100 M steps; SB3 defaults for the rest (clip 0.2, ent 0, gae 0.95, vf 0.5,
# max_grad_norm 0.5).
PRESETS["paper"] = dict(
    num_timesteps=100_000_000,
    adaptive_kl=None,
    num_envs=256,
    unroll_length=32,
    batch_size=32,
    num_minibatches=128,
    num_updates_per_batch=5,
    learning_rate=0.000528,
    discounting=0.996273,
    gae_lambda=0.95,
    clipping_epsilon=0.2,
    entropy_cost=0.0,
    vf_loss_coefficient=1.0,
    max_grad_norm=0.5,
    reward_scaling=1.0,
    policy_hidden=(1024, 1024),
    value_hidden=(1024, 1024),
    activation="tanh",
    num_evals=50,
)
# What reached the best test J soonest on the 2-core CPU (comparison in BENCHMARKS.md): small updates
# (8,192 transitions) on 256 envs learn far more per sample than 65,536-transition updates.
PRESETS["default"] = dict()
# The default with long-horizon episodes (3.6 to 51 s, the validation length) and a quarter of them
# starting from a perturbed pose: for the robust-policy work (envelope exits end episodes in every preset).
PRESETS["robust"] = dict(window_steps=4250, min_window_steps=300, perturbed_start_fraction=0.25)
# The shipped recipe: the robust episodes, PPO from a clone of the tuned feedback washout (DART noise,
# demonstrations from whole drives and from the env's own episodes, two relabelled copies of them, each
# action entry fitted in units of its own std: the teacher's yaw and heave actions are a tenth of its roll
# and pitch; the rate decayed to 1e-5; one DAgger round), kept near it by the imitation term,
# a 2 x 256 policy made exactly left-right symmetric (the plain network rendered roll and yaw from
# braking, BENCHMARKS.md), a fixed small learning rate on 32,768 transitions per update, the platform in float64
# as deployed, and exploration noise 0.005, a fifth of the teacher's own action std (0.024): with 0.05 PPO
# made the clone worse on the bank at every checkpoint, with 0.005 it improved it (docs/training.md).
PRESETS["warm_start"] = PRESETS["robust"] | dict(
    num_timesteps=1_000_000,
    warm_start="feedback_washout",
    warm_start_noise=0.01,
    warm_start_env_steps=1500,
    warm_start_standardise_actions=True,
    warm_start_relabelled_copies=2,
    warm_start_final_learning_rate=1e-5,
    warm_start_dagger_rounds=1,
    policy_hidden=(256, 256),
    mirror_symmetric=True,
    init_noise_std=0.005,
    imitation_coef=0.1,
    learning_rate=3e-5,
    adaptive_kl=None,
    batch_size=256,
    float64_platform=True,
    num_evals=5,
    bank_every=3,
)
# A separate variant, reported beside the shipped pure policy: the same recipe as a residual on the
# tuned feedback washout (the platform takes the teacher's action plus the policy's; the clone is zero).
PRESETS["residual"] = PRESETS["warm_start"] | dict(residual=True)
# The envelope NMPC (hold mode, perception-tuned) as the teacher: one window of 36 s from each training drive
# with DART noise, its mirror image, one DAgger round (the clone drives, the NMPC labels); PPO selects on the
# perception score. Needs action scales that cover the NMPC's motion (``PRESET_PLATFORMS``).
PRESETS["nmpc_teacher"] = PRESETS["warm_start"] | dict(
    warm_start="nmpc",
    warm_start_noise=0.01,
    warm_start_env_steps=0,
    warm_start_relabelled_copies=0,
    warm_start_mirrored=True,
    imitation_coef=0.0,
    selection="perceived",
)
# The same, with PPO paid on what the driver perceives (``PRESET_REWARD_WEIGHTS``) instead of the paper's
# physical-cue reward.
PRESETS["nmpc_teacher_felt"] = PRESETS["nmpc_teacher"]
PRESET_PLATFORMS: dict[str, dict] = {name: dict(jerk_scale_m_s3=400.0, ang_acc_scale_rad_s2=20.0) for name in ("nmpc_teacher", "nmpc_teacher_felt")}
"""``PlatformConfig`` fields a preset sets (the train command's ``--platform-set`` overrides them): the NMPC's
jerks and angular accelerations at its 48 ms stage boundaries reach several hundred m/s^3 and over 5 rad/s^2,
beyond the default scales of 20 and 1. A label that clips moves the platform off the NMPC's plan, and over a
36 s window that drifts out of the envelope: at 100 / 5 the NMPC's own label-driven rollouts (no noise) clipped
13 % and 34 % of labels on two of ten training windows and left the envelope on both; at 400 / 20 none clips
and every rollout reproduces the NMPC's own run (perception score within 0.01; BENCHMARKS.md)."""
PRESET_REWARD_WEIGHTS: dict[str, dict] = {"nmpc_teacher_felt": dict(f=0.0, omega=0.0, perceived=0.01), "apg": dict(f=0.0, omega=0.0, r=1.0, perceived=0.01),
                                          "apg_residual": dict(f=0.0, omega=0.0, r=1.0, perceived=0.01),
                                          "apg_shaped": dict(f=0.0, omega=0.0, r=1.0, perceived=0.01),
                                          "felt_from_shipped": dict(f=0.0, omega=0.0, r=1.0, perceived=0.01)}
"""``RewardWeights`` fields a preset sets (a ``--reward-weights`` file replaces them): 0.01 per squared threshold
unit makes holding still cost about 1-5 per step on the training drives, as the paper's f term does."""
# Analytic policy gradients (``jaxmca.apg``) from the shipped policy, paid on what the driver perceives
# (``PRESET_REWARD_WEIGHTS``) and kept inside the envelope by the barrier; 32 envs x 3 s horizons, the
# robust episodes (which APG runs on without ending them at an exit), selection on the perception score.
# Measured (BENCHMARKS.md): about 0.005 better in perception by 250 k steps, then out of the envelope on whole
# drives from 500 k; at 3e-5 out by the first evaluation. Selection keeps the last checkpoint without exits.
PRESETS["apg"] = PRESETS["robust"] | dict(
    algo="apg",
    start_policy="shipped",
    num_timesteps=2_000_000,
    num_envs=32,
    apg_horizon_steps=256,
    apg_barrier=10.0,
    apg_barrier_margin=0.5,
    learning_rate=1e-5,
    max_grad_norm=1.0,
    adaptive_kl=None,
    policy_hidden=(256, 256),
    mirror_symmetric=True,
    init_noise_std=0.005,
    float64_platform=True,
    selection="perceived",
    num_evals=9,
    bank_every=3,
)
# The same on a residual over the perception-tuned feedback washout (``residual``): the network starts at zero,
# so the platform starts as that washout moves it, with its feedback holding the cockpit, and the gradient
# learns what to add. Measured (BENCHMARKS.md): 0.007 better in perception on every set by 1.2 M steps, then on a
# long hard braking the learnt pitch runs A5 into its position limit and the drive leaves the envelope.
PRESETS["apg_residual"] = PRESETS["apg"] | dict(start_policy=None, warm_start="feedback_washout_felt", residual=True, warm_start_dagger_rounds=0)
# A network that shapes the perception-tuned classical washout's input (``shaped_washout``), trained by APG
# through the washout and the platform from a zero output layer (the washout exactly), 3 s horizons (shorter ones
# learn what the washout's return undoes seconds later), selection on the perception score; the network observes
# the perceived error's memory (``observe_perceived``); twice the first authority (6 m/s^2, 0.6 rad/s), faded out
# by the gate between 0.4 and 0.2 of the envelope's margin, a barrier of 30, and the pose follower's IK weighted by
# the joints' acceleration limits squared; the washout's parameters learnt with the network (rate 10) and the
# checkpoints a moving average of the weights (0.95 per update); the gate also on the platform's pose 0.3 s ahead
# (``Shaping.gate_lookahead_s``), which keeps in the bank slalom that two of five seeds left without it. Measured
# (BENCHMARKS.md, the JAX rollout) over five seeds: validation 0.690 -> 0.599, bank 0.651 -> 0.582, foreign
# 0.810 -> 0.623, no drive out of the envelope (without the look-ahead: 0.593, 0.583, 0.630, two bank exits).
PRESETS["apg_shaped"] = PRESETS["apg"] | dict(start_policy=None, shaped_washout="washout_felt", learning_rate=3e-4, num_timesteps=3_000_000,
                                              num_evals=13, observe_perceived=True, shaping_f_scale_m_s2=6.0,
                                              shaping_omega_scale_rad_s=0.6, shaping_gate_full_margin=0.4,
                                              shaping_gate_zero_margin=0.2, apg_barrier=30.0,
                                              shaping_follower_weight_power=2.0, shaping_washout_rate=10.0, apg_weight_average=0.95,
                                              shaping_gate_lookahead_s=0.3)
# PPO from the shipped policy (no warm start: its network is the start, the value network fresh), paid on
# what the driver perceives (``PRESET_REWARD_WEIGHTS``), selection on the perception score: issue 29's lever 1.
PRESETS["felt_from_shipped"] = PRESETS["warm_start"] | dict(
    warm_start=None,
    start_policy="shipped",
    warm_start_dagger_rounds=0,
    imitation_coef=0.0,
    selection="perceived",
    num_timesteps=2_000_000,
    num_evals=9,
)
# Seconds, for CI: a few updates of tiny nets.
PRESETS["smoke"] = dict(
    num_timesteps=6144,
    num_envs=32,
    unroll_length=8,
    batch_size=32,
    num_minibatches=4,
    num_updates_per_batch=2,
    policy_hidden=(32, 32),
    value_hidden=(32, 32),
    num_evals=3,
    window_steps=200,
    bank_every=15,
)


def preset(name: str, **overrides) -> PPOConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PPOConfig.from_dict(PRESETS[name] | overrides)


def network_factory(config: PPOConfig, robot=None):
    """Brax's PPO network factory for this config; with ``config.mirror_symmetric`` the symmetric networks
    of ``robot``'s mirror image (``ValueError`` if it has none)."""
    import jax
    import jax.numpy as jnp
    from brax.training.agents.ppo import networks as ppo_networks

    settings = dict(
        policy_hidden_layer_sizes=tuple(config.policy_hidden),
        value_hidden_layer_sizes=tuple(config.value_hidden),
        activation=mlp.activation(config.activation, jnp),
        distribution_type=config.distribution,
        noise_std_type="log",
        init_noise_std=config.init_noise_std,
        # Near-zero initial action means (as SB3's gain-0.01 output layer): an untrained policy then holds
        # the platform still instead of integrating random biases into the joint limits.
        mean_kernel_init_fn=jax.nn.initializers.variance_scaling,
        mean_kernel_init_kwargs=dict(scale=1e-4, mode="fan_in", distribution="uniform"),
    )
    if not config.mirror_symmetric:
        return functools.partial(ppo_networks.make_ppo_networks, **settings)
    obs_signs, action_signs = mirror_signs(robot, perceived=config.observe_perceived)
    return functools.partial(symmetric_ppo_networks, observation_signs=tuple(obs_signs.tolist()), action_signs=tuple(action_signs.tolist()), **settings)


def observation_size(config: PPOConfig) -> int:
    """The policy's observation size: the MCA's 42, and 12 more with ``observe_perceived``."""
    from jaxmca import cueing

    return cueing.observation_size(config.observe_perceived)


def networks(config: PPOConfig, robot):
    """Brax PPO's networks exactly as Brax PPO builds them for this config and ``robot``: the policy's observation
    (``observation_size``), normalised, to its action (6)."""
    from brax.training.acme import running_statistics

    return network_factory(config, robot)(observation_size(config), 6, preprocess_observations_fn=running_statistics.normalize)


def fresh_params(config: PPOConfig, robot, key):
    """(normaliser, policy, value) as Brax PPO initialises them for the policy's observation (``observation_size``)
    and action (6)."""
    import jax
    import jax.numpy as jnp
    from brax.training.acme import running_statistics, specs

    built = networks(config, robot)
    k_policy, k_value = jax.random.split(key)
    normalizer = running_statistics.init_state(specs.Array((observation_size(config),), jnp.float32), std_eps=config.obs_std_eps)
    return normalizer, built.policy_network.init(k_policy), built.value_network.init(k_value)


def mirror_signs(robot, field: str = "mirror_symmetric", perceived: bool = False):
    """(observation signs (42,), action signs (6,)) of ``robot``'s left-right mirror image (``cueing.
    mirror_signs``; ``perceived``: with ``observe_perceived``'s entries, 54); ``ValueError`` naming the PPO
    config ``field`` that needs it if the robot has none (or is None)."""
    from jaxmca import cueing, kinematics

    joint_signs = None if robot is None else kinematics.mirror_joint_signs(robot)
    if joint_signs is None:
        raise ValueError(f"PPO config {field!r}: the robot is not its own mirror image about its neutral pose")
    return cueing.mirror_signs(joint_signs, perceived)


def symmetric_ppo_networks(observation_size, action_size, preprocess_observations_fn=None, *, observation_signs, action_signs, **settings):
    """Brax's PPO networks made exactly left-right symmetric: the policy's action mean is the mean of the
    network's at the observation o and, mirrored back, at its image M o, ``(f(o) + S f(M o)) / 2`` (the
    learned std is the same for both sides); the value is ``(v(o) + v(M o)) / 2``."""
    import jax.numpy as jnp
    from brax.training import types
    from brax.training.agents.ppo import networks as ppo_networks

    networks = ppo_networks.make_ppo_networks(observation_size, action_size,
                                              preprocess_observations_fn=preprocess_observations_fn or types.identity_observation_preprocessor,
                                              **settings)
    obs_signs, out_signs = jnp.asarray(observation_signs), jnp.asarray(action_signs)
    policy, value = networks.policy_network, networks.value_network

    def policy_apply(processor_params, params, obs):
        direct, image = policy.apply(processor_params, params, obs), policy.apply(processor_params, params, obs * obs_signs)
        if isinstance(direct, tuple):  # 'normal': (mean, std)
            return (0.5 * (direct[0] + out_signs * image[0]),) + tuple(direct[1:])
        n = out_signs.shape[0]  # 'tanh_normal': (loc, scale) concatenated; the scale is even
        return jnp.concatenate([0.5 * (direct[..., :n] + out_signs * image[..., :n]), 0.5 * (direct[..., n:] + image[..., n:])], axis=-1)

    def value_apply(processor_params, params, obs):
        return 0.5 * (value.apply(processor_params, params, obs) + value.apply(processor_params, params, obs * obs_signs))

    return networks.replace(policy_network=dataclasses.replace(policy, apply=policy_apply),
                            value_network=dataclasses.replace(value, apply=value_apply))


def train(env, config: PPOConfig, num_timesteps: int, seed: int, progress_fn, policy_params_fn, restore_checkpoint_path=None,
          restore_params=None, teacher=None):
    """Run ``brax.training.agents.ppo.train`` on ``env`` with this config; returns (make_policy, params, metrics).
    ``restore_params``: (normaliser, policy, value) to start from (the warm start). ``teacher``: the
    warm-start teacher's action as a function of the observation, for ``config.imitation_coef``."""
    from brax.training.agents.ppo import train as brax_ppo

    from jaxmca.env import wrap_for_training

    if config.imitation_coef > 0 and teacher is None:
        raise ValueError("PPO config 'imitation_coef' > 0: train() needs the teacher")
    with _imitation_in_loss(teacher, config.imitation_coef, config.distribution):
        return brax_ppo.train(
            environment=env,
            num_timesteps=num_timesteps,
            wrap_env_fn=wrap_for_training,
            episode_length=config.window_steps,
            num_envs=config.num_envs,
            unroll_length=config.unroll_length,
            batch_size=config.batch_size,
            num_minibatches=config.num_minibatches,
            num_updates_per_batch=config.num_updates_per_batch,
            learning_rate=config.learning_rate,
            learning_rate_schedule=None if config.adaptive_kl is None else "ADAPTIVE_KL",
            desired_kl=0.01 if config.adaptive_kl is None else config.adaptive_kl,
            discounting=config.discounting,
            gae_lambda=config.gae_lambda,
            clipping_epsilon=config.clipping_epsilon,
            entropy_cost=config.entropy_cost,
            vf_loss_coefficient=config.vf_loss_coefficient,
            max_grad_norm=config.max_grad_norm,
            reward_scaling=config.reward_scaling,
            normalize_observations=True,
            normalize_observations_std_eps=config.obs_std_eps,
            network_factory=network_factory(config, env.robot),
            num_evals=config.num_evals,
            run_evals=False,
            log_training_metrics=True,
            seed=seed,
            progress_fn=progress_fn,
            policy_params_fn=policy_params_fn,
            restore_checkpoint_path=restore_checkpoint_path,
            restore_params=restore_params,
        )


def imitation_loss(ppo_network, params, normalizer_params, observations, teacher, distribution: str):
    """The imitation term before its weight: half the mean over states of the squared distance of the
    policy's mean action from ``teacher(observations)``, per entry in units of the policy's std (the
    std is held fixed here, so the term moves only the mean)."""
    import jax
    import jax.numpy as jnp

    logits = ppo_network.policy_network.apply(normalizer_params, params.policy, observations)
    dist = ppo_network.parametric_action_distribution.create_dist(logits)
    mean = dist.loc if distribution == "normal" else jnp.tanh(dist.loc)
    error = (mean - jax.lax.stop_gradient(teacher(observations))) / jax.lax.stop_gradient(dist.scale)
    return 0.5 * jnp.mean(jnp.sum(error**2, axis=-1))


@contextlib.contextmanager
def _imitation_in_loss(teacher, coef: float, distribution: str):
    """While open, Brax PPO's loss (``brax.training.agents.ppo.losses.compute_ppo_loss``, which its
    ``train`` looks up when called) also carries ``coef * imitation_loss``, logged as
    ``imitation_loss``. Brax has no hook for an extra loss term; with ``coef`` 0 nothing is changed."""
    if coef == 0:
        yield
        return
    from brax.training.agents.ppo import losses

    brax_loss = losses.compute_ppo_loss

    def loss_with_imitation(params, normalizer_params, data, rng, ppo_network, **settings):
        total, metrics = brax_loss(params, normalizer_params, data, rng, ppo_network, **settings)
        term = coef * imitation_loss(ppo_network, params, normalizer_params, data.observation, teacher, distribution)
        return total + term, metrics | {"imitation_loss": term}

    losses.compute_ppo_loss = loss_with_imitation
    try:
        yield
    finally:
        losses.compute_ppo_loss = brax_loss
