"""The envelope NMPC as the expert the policy is cloned from (behaviour cloning, then DAgger).

The NMPC (``baselines.nmpc``, ``hold`` mode: it knows the present reference only, as the policy does)
commands joint accelerations; the policy commands a jerk and an angular acceleration in the cockpit frame.
The expert's label for a platform state is the DRL action whose suggested pose is the pose the NMPC's
joint accelerations reach in one step (``platform.action_for_pose``), clipped to [-1, 1]: through
``platform.step_jerk`` it moves the platform as the NMPC would, up to the IK's residual.

``rollout``: over one window of reference cues, an actor drives the NumPy platform model (the NMPC's own
label, or a student policy, with Gaussian noise on the action: DART), and at every step the NMPC, running
beside it from the same state and re-planning every stage from its previous plan, labels the state the
actor reached (DAgger's relabelling). ``demonstrations`` runs windows in worker processes; the NMPC is
single-threaded and costs a few ms per step, the network and platform well under one.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os

import numpy as np

from jaxmca import cueing, envelope, platform, vestibular
from jaxmca.baselines import nmpc
from jaxmca.cueing import RewardWeights
from jaxmca.envelope import CockpitEnvelope


@dataclasses.dataclass(frozen=True)
class ExpertJob:
    """One window to roll out: cues (T, 6) (f in m/s^2, then omega in rad/s, cockpit frame C)."""

    cues: np.ndarray
    robot: object
    config: platform.PlatformConfig
    settings: nmpc.NMPCConfig
    weights: RewardWeights
    cockpit: CockpitEnvelope | None
    student: object | None = None
    """A ``deploy.policy_file.Policy`` that drives (None: the NMPC's own label drives)."""
    noise_std: float = 0.0
    seed: int = 0
    replan_every_step: bool = False
    """The NMPC re-plans at every step it labels (``NMPCMCA.advise``), not once per stage."""


def label(robot, config: platform.PlatformConfig, state: platform.PlatformState, qdd_rad_s2) -> np.ndarray:
    """The DRL action (6,), not clipped, that asks ``step_jerk`` for the pose the joint accelerations (6,)
    rad/s^2 reach from ``state`` in one step (through the same limiter)."""
    reached, _ = platform.step_joint_acc(robot, config, state, qdd_rad_s2)
    return platform.action_for_rates(config, state, reached.head_acc_m_s2, reached.head_omega_rad_s)


_WORKER: dict = {}


def rollout(job: ExpertJob) -> dict:
    """The window under the job's actor: per step (T, ...) the observation (42), the NMPC's label (6), the
    env's reward, the felt cues (6), whether the cockpit was outside its envelope after the step, and how
    far the raw label lay outside [-1, 1] (its largest entry's excess, 0 inside)."""
    built = (job.robot, job.config, job.settings)
    if _WORKER.get("built") != built:
        _WORKER.update(built=built, mca=nmpc.NMPCMCA(job.robot, job.config, job.settings))
    expert = _WORKER["mca"]
    expert.reset()
    robot, config = job.robot, job.config
    rng = np.random.default_rng(job.seed)
    state = platform.initial_state(robot, config)
    felt = cueing.rest_output(robot, state)
    origin, rot0 = state.head_pos_m, state.head_rot
    n = len(job.cues)
    out = {"observations": np.zeros((n, cueing.OBSERVATION_SIZE)), "actions": np.zeros((n, 6)), "rewards": np.zeros(n),
           "felt": np.zeros((n, 6)), "outside": np.zeros(n, bool), "label_excess": np.zeros(n)}
    previous_ref = job.cues[0]
    vestibular_state = vestibular.filter_start(np.concatenate([felt.specific_force_m_s2, felt.omega_rad_s]) - job.cues[0])
    for t, ref in enumerate(job.cues):
        obs = cueing.observation(robot, origin, state, felt, ref[:3], ref[3:])
        raw = label(robot, config, state, expert.advise(state, ref[:3], ref[3:], job.replan_every_step))
        expert_action = np.clip(raw, -1.0, 1.0)
        action = expert_action if job.student is None else job.student.action(obs)
        if job.noise_std:
            action = np.clip(action + job.noise_std * rng.standard_normal(6), -1.0, 1.0)
        following, felt_now = platform.step_jerk(robot, config, state, action)
        outside = False if job.cockpit is None else bool(
            envelope.margin(job.cockpit, origin, rot0, following.head_pos_m, following.head_rot, felt_now.specific_force_m_s2) < 0.0)
        cues = np.concatenate([felt_now.specific_force_m_s2, felt_now.omega_rad_s])
        perceived, vestibular_state = vestibular.perceived_step(vestibular_state, cues - ref)
        terms = cueing.reward_terms(job.weights, origin, following, felt_now, ref[:3], ref[3:], np, outside, previous=(felt, previous_ref),
                                    perceived_error=perceived)
        out["observations"][t], out["actions"][t], out["rewards"][t], out["felt"][t] = obs, expert_action, sum(terms.values()), cues
        out["outside"][t], out["label_excess"][t] = outside, max(float(np.max(np.abs(raw))) - 1.0, 0.0)
        state, felt, previous_ref = following, felt_now, ref
    out["failed_solves"] = int(np.sum(~np.asarray(expert.solves.ok)))
    return out


def run_jobs(jobs: list[ExpertJob], workers: int, progress=None) -> list[dict]:
    """``rollout`` of every job, in ``workers`` processes (1: in this one); ``progress`` is called once per
    finished job."""
    if workers <= 1:
        results = []
        for job in jobs:
            results.append(rollout(job))
            progress and progress()
        return results
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        results = []
        for result in pool.imap(rollout, jobs):
            results.append(result)
            progress and progress()
    return results


def save_demonstrations(path, demos: list) -> None:
    """Labelled windows (``warm_start.Demonstrations``, each (N, T, ...)) to one ``.npz``, stacked over the sets in
    order: observations (42), actions (the NMPC's labels, 6), rewards, felt cues (6), and ``set`` (the index of
    the set each window came from: round 0, its mirror image if any, then each DAgger round and its image)."""
    from jaxmca.files import atomic_path

    arrays = {name: np.concatenate([getattr(d, name) for d in demos]) for name in ("observations", "actions", "rewards", "felt")}
    arrays["set"] = np.concatenate([np.full(len(d.observations), i) for i, d in enumerate(demos)])
    with atomic_path(path, ".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def windows(references: np.ndarray, steps: int, seed: int) -> np.ndarray:
    """One window of ``steps`` steps (at a random start, seeded) from each drive of references (N, T, 6)."""
    n, length, _ = references.shape
    steps = min(steps, length)
    starts = np.random.default_rng(seed).integers(0, length - steps + 1, n)
    return np.stack([references[i, s: s + steps] for i, s in enumerate(starts)])


def warm_start_params(env, config, seed: int = 0, progress: bool = False, settings=None, workers: int | None = None, demonstrations_path=None):
    """The warm start of ``PPOConfig.warm_start = "nmpc"`` (``config``) for ``env``'s training drives (``settings``:
    the expert's ``NMPCConfig``, None: the perception-tuned one, ``baselines/nmpc_felt.json``): the NMPC's labelled rollouts over one
    window of ``warm_start_expert_steps`` from each training drive (DART noise ``warm_start_noise``), their
    mirror images if ``warm_start_mirrored``, the clone; then per DAgger round the clone drives a fresh
    window of each drive, the NMPC labels, the fit goes on over everything so far. ``workers``: processes
    for the NMPC (None: every CPU). (params, figures) as ``warm_start.warm_start_params``."""
    from tqdm import tqdm

    from jaxmca import export, metrics, ppo
    from jaxmca.baselines import tune_nmpc
    from jaxmca.warm_start import Demonstrations, clone

    settings = tune_nmpc.load_tuned() if settings is None else settings
    workers = (os.cpu_count() or 1) if workers is None else workers
    references = np.asarray(env.references, np.float64)
    mirror = ppo.mirror_signs(env.robot, "warm_start_mirrored") if config.warm_start_mirrored else None

    def collect(student, round_seed):
        cues = windows(references, config.warm_start_expert_steps, round_seed)
        jobs = [ExpertJob(w, env.robot, env.platform_config, settings, env.reward_weights, env.cockpit, student,
                          config.warm_start_noise, round_seed * 1000 + i, config.warm_start_expert_replan) for i, w in enumerate(cues)]
        with tqdm(total=len(jobs), desc="NMPC expert", unit="window", disable=not progress) as bar:
            runs = run_jobs(jobs, workers, bar.update)
        stacked = {k: np.stack([r[k] for r in runs]) for k in ("observations", "actions", "rewards", "felt", "outside", "label_excess")}
        demos = [Demonstrations(stacked["observations"], stacked["actions"], stacked["rewards"], stacked["felt"])]
        if mirror is not None:
            obs_signs, action_signs = mirror
            demos.append(Demonstrations(stacked["observations"] * obs_signs, stacked["actions"] * action_signs, stacked["rewards"],
                                        stacked["felt"] * obs_signs[:6]))
        outside = stacked["outside"].any(axis=1)
        record = {"drives_leaving_envelope": int(outside.sum()), "labels_clipped_fraction": float(np.mean(stacked["label_excess"] > 0)),
                  "failed_solves": int(sum(r["failed_solves"] for r in runs)),
                  "perceived_error": float(np.mean([metrics.perceived_error(w, f) for w, f in zip(cues, stacked["felt"])]))}
        return demos, record

    demos, first = collect(None, seed)
    params, figures = clone(env, config, demos, seed, progress)
    rounds = []
    for round_index in range(1, config.warm_start_dagger_rounds + 1):
        more, record = collect(export.network_policy(params, config, env.robot, env.platform_config), seed + 1000 * round_index)
        rounds.append({"round": round_index} | {f"clone_{k}": v for k, v in record.items()})
        demos += more
        params, figures = clone(env, config, demos, seed + round_index, progress, start=params)
    if demonstrations_path is not None:
        save_demonstrations(demonstrations_path, demos)
    return params, figures | {"teacher_settings": settings.to_dict(), "teacher_rollouts": first, "noise_std": config.warm_start_noise,
                              "dagger": rounds, "residual": False}
