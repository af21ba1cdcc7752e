"""Platform-model benchmark: JAX throughput, NumPy step time, and a safety fuzz run.

    python benchmarks/platform_speed.py             # everything (about a minute on 2 cores)
    python benchmarks/platform_speed.py --fuzz-steps 1000000 --skip-speed

Prints Markdown rows for BENCHMARKS.md and writes the figures as JSON (--json).

- JAX: ``jit(vmap(scan(step_jerk)))`` over 1, 256 and 4096 envs in float32 (as training runs it);
  steps/s = envs * steps / wall time, after a warm-up call.
- NumPy: one ``platform.step_jerk`` call at a time in float64 (as deployment runs it), median and p99,
  for the default 2 DLS iterations and for 1; and the time of the kinematics primitives one default
  step calls (FK + Jacobian, DLS pseudo-inverse, FK, two log maps, exp map, Euler angles, limiter),
  and the number of NumPy calls one default step makes (counted by an ndarray subclass), and the
  time of one 6-vector add (the machine's per-call cost, to compare figures across machines).
- IK: the worst residual after 1 and 2 DLS iterations for 5 mm / 0.5 deg targets (500 poses).
- Fuzz: float64 JAX (a subprocess with JAX_ENABLE_X64=1), 4096 envs per batch, for each input kind;
  every emitted joint trajectory is checked from finite differences of q alone (tolerance 1e-9).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform as pyplatform
import subprocess
import sys
import time

import numpy as np

from jaxmca.files import write_json

FUZZ_KINDS = ("uniform", "saturated", "alternating", "nan_inf", "huge", "pose", "joint_acc")


def jax_throughput(n_envs: int, n_steps: int = 100, repeats: int = 5) -> float:
    import jax
    import jax.numpy as jnp

    from jaxmca import jax_backend as jb
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500

    robot, config = kr500(), PlatformConfig()
    state = jax.vmap(lambda _: jb.initial_state(robot, config))(jnp.arange(n_envs))
    actions = jax.random.uniform(jax.random.PRNGKey(0), (n_envs, n_steps, 6), minval=-0.2, maxval=0.2)
    run = jax.jit(jax.vmap(lambda s, a: jb.rollout_jerk(robot, config, s, a)[0]))
    jax.block_until_ready(run(state, actions))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(state, actions))
        best = min(best, time.perf_counter() - t0)
    return n_envs * n_steps / best


def numpy_step_times_us(n_steps: int = 20000, ik_iterations: int = 2) -> np.ndarray:
    from jaxmca import platform as P
    from jaxmca.robot import kr500

    robot, config = kr500(), P.PlatformConfig(ik_iterations=ik_iterations)
    rng = np.random.default_rng(0)
    state = P.initial_state(robot, config)
    actions = rng.uniform(-0.2, 0.2, (n_steps, 6))
    times = np.empty(n_steps)
    for i, action in enumerate(actions):
        t0 = time.perf_counter()
        state, _ = P.step_jerk(robot, config, state, action)
        times[i] = time.perf_counter() - t0
        if i % 250 == 249:  # washout by hand: restart near neutral so the run stays in the operating region
            state = P.initial_state(robot, config)
    return times[100:] * 1e6


def numpy_add_us(number: int = 20000) -> float:
    """The time (us, best of 7) of adding two 6-vectors: NumPy's per-call cost on this machine, the
    scale of every step figure here (a step is about a hundred such calls)."""
    import timeit

    x = np.ones(6)
    return min(timeit.repeat(lambda: x + x, number=number, repeat=7)) / number * 1e6


def numpy_primitives_us(number: int = 2000) -> dict:
    """Time (us per call, best of 5) of each NumPy primitive the default step calls, times its count
    per step: what a step costs before any of the arithmetic between them."""
    import timeit

    from jaxmca import kinematics as K
    from jaxmca import platform as P
    from jaxmca import so3
    from jaxmca.robot import kr500

    robot, config = kr500(), P.PlatformConfig()
    q = robot.q_neutral_rad + 0.01
    _, rot, jac = K.head_pose_and_jacobian(robot, q)
    zeros = np.zeros(6)
    calls = {  # name: (calls per step, function)
        "FK + Jacobian (IK iteration 2)": (1, lambda: K.head_pose_and_jacobian(robot, q)),
        "DLS pseudo-inverse": (1, lambda: K.dls_pseudo_inverse(jac, config.ik_damping)),
        "FK (emitted pose)": (1, lambda: K.head_pose(robot, q)),
        "log map (pose error, felt omega)": (2, lambda: so3.log_map(rot, np)),
        "exp map (suggested rotation)": (1, lambda: so3.exp_map(np.full(3, 0.01), np)),
        "Euler angles": (1, lambda: so3.euler_zyx(rot, np)),
        "joint limiter": (1, lambda: P.limit_joint_velocity(robot, config.dt_s, q, zeros, zeros)),
    }
    return {name: count * min(timeit.repeat(f, number=number, repeat=5)) / number * 1e6 for name, (count, f) in calls.items()}


def ik_residuals(n_poses: int = 500, spread_rad: float = 0.3, seed: int = 0) -> dict:
    """Worst IK residual (m, rad) after 1 and 2 DLS iterations from q, for targets 5 mm and 0.5 deg
    from the head pose at q, q uniform within +-spread_rad of the neutral pose (the operating region;
    the sampling of ``tests/test_kinematics.py::test_ik_residual_for_per_step_targets``)."""
    from jaxmca import kinematics as K
    from jaxmca import so3
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import DEG, kr500

    robot, config = kr500(), PlatformConfig()
    lim, rng = robot.limits, np.random.default_rng(seed)
    worst = {1: [0.0, 0.0], 2: [0.0, 0.0]}
    for q in np.clip(robot.q_neutral_rad + rng.uniform(-spread_rad, spread_rad, (n_poses, 6)), lim.q_min_rad + 0.05, lim.q_max_rad - 0.05):
        pos, rot = K.head_pose(robot, q)
        d, w = rng.normal(size=3), rng.normal(size=3)
        target_pos, target_rot = pos + 0.005 * d / np.linalg.norm(d), so3.exp_map(0.5 * DEG * w / np.linalg.norm(w), np) @ rot
        for iterations, w_pos_rot in worst.items():
            q_ik, _ = K.inverse_kinematics(robot, q, target_pos, target_rot, iterations, config.ik_damping)
            err = K.pose_error(target_pos, target_rot, *K.head_pose(robot, q_ik))
            w_pos_rot[0], w_pos_rot[1] = max(w_pos_rot[0], np.linalg.norm(err[:3])), max(w_pos_rot[1], np.linalg.norm(err[3:]))
    return {n: {"m": float(m), "rad": float(r)} for n, (m, r) in worst.items()}


class _CountedArray(np.ndarray):
    """An ndarray that counts every NumPy ufunc call (reductions included), array function and ``dot`` made on it."""

    calls = 0

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        _CountedArray.calls += 1
        return _counted(getattr(ufunc, method)(*_plain(inputs), **_plain(kwargs)))

    def __array_function__(self, func, types, args, kwargs):
        _CountedArray.calls += 1
        return _counted(func(*_plain(args), **_plain(kwargs)))

    def dot(self, other):
        _CountedArray.calls += 1
        return _counted(self.view(np.ndarray).dot(_plain(other)))


def _plain(x):
    if isinstance(x, _CountedArray):
        return x.view(np.ndarray)
    if isinstance(x, (list, tuple)):
        return type(x)(_plain(v) for v in x)
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def _counted(x):
    if isinstance(x, np.ndarray):
        return x.view(_CountedArray)
    return type(x)(_counted(v) for v in x) if isinstance(x, tuple) else x


def numpy_calls_per_step() -> int:
    """NumPy calls (ufuncs, reductions, array functions, dot; not indexing or reshapes) in one default
    ``step_jerk``, counted on a robot and state whose arrays all count."""
    import dataclasses

    from jaxmca import platform as P
    from jaxmca.robot import kr500

    def counted_fields(obj):
        changes = {f.name: counted_fields(v) if dataclasses.is_dataclass(v) else _counted(v) for f in dataclasses.fields(obj) if not isinstance(v := getattr(obj, f.name), str)}
        return dataclasses.replace(obj, **changes)

    robot, config = counted_fields(kr500()), P.PlatformConfig()
    state = counted_fields(P.initial_state(robot, config))
    action = _counted(np.full(6, 0.1))
    P.step_jerk(robot, config, state, action)  # computes the robot's cached constants
    _CountedArray.calls = 0
    P.step_jerk(robot, config, state, action)
    return _CountedArray.calls


def fuzz_inputs(kind: str, rng: np.random.Generator, n_steps: int, n_envs: int):
    """A batch of inputs (n_envs, n_steps, ...) of one kind, float64."""
    shape = (n_envs, n_steps, 6)
    if kind == "uniform":
        return rng.uniform(-1, 1, shape)
    if kind == "saturated":
        signs = np.where(rng.random((n_envs, n_steps // 25 + 1, 6)) < 0.5, -1.0, 1.0)
        return np.repeat(signs, 25, axis=1)[:, :n_steps]
    if kind == "alternating":
        return np.where(np.arange(n_steps)[None, :, None] % 2 == 0, 1.0, -1.0) * np.ones(shape)
    if kind == "nan_inf":
        x = rng.uniform(-1, 1, shape)
        special = rng.choice(np.array([np.nan, np.inf, -np.inf]), size=shape)
        return np.where(rng.random(shape) < 0.05, special, x)
    if kind == "huge":
        return rng.normal(size=shape) * 10.0 ** rng.uniform(0, 300, shape)
    if kind == "joint_acc":
        x = rng.normal(size=shape) * 10.0 ** rng.uniform(-1, 4, (n_envs, 1, 1))
        return np.where(rng.random(shape) < 0.01, np.nan, x)
    raise ValueError(kind)


def fuzz(total_steps_per_kind: int, n_envs: int = 4096, n_steps: int = 250) -> dict:
    """Run every input kind through the float64 JAX platform; count limit violations and NaN."""
    import jax
    import jax.numpy as jnp
    from tqdm import tqdm

    from jaxmca import jax_backend as jb
    from jaxmca import so3
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
    from safety import limit_violations

    assert jax.config.jax_enable_x64, "run the fuzz with JAX_ENABLE_X64=1"
    robot, config = kr500(), PlatformConfig()
    lim = robot.limits

    def start_states(rng):
        q0 = rng.uniform(lim.q_min_rad, lim.q_max_rad, (n_envs, 6))
        q0[: n_envs // 2] = robot.q_neutral_rad
        return jax.vmap(lambda q: jb.initial_state(robot, config, q))(jnp.asarray(q0)), q0

    def scan_with(step):
        def rollout(state, inputs):
            def body(s, x):
                new, _ = step(s, x)
                return new, new.q_rad

            return jax.lax.scan(body, state, inputs)[1]

        return jax.jit(jax.vmap(rollout))

    runners = {
        "jerk": scan_with(lambda s, a: jb.step_jerk(robot, config, s, a)),
        "joint_acc": scan_with(lambda s, a: jb.step_joint_acc(robot, config, s, a)),
        "pose": scan_with(lambda s, x: jb.step_pose(robot, config, s, x[..., :3], so3.exp_map(x[..., 3:], jnp))),
    }
    batches = max(1, int(np.ceil(total_steps_per_kind / (n_envs * n_steps))))
    results = {}
    rng = np.random.default_rng(2026)
    for kind in FUZZ_KINDS:
        steps = violations = 0
        for _ in tqdm(range(batches), desc=f"fuzz {kind}", leave=False):
            state, q0 = start_states(rng)
            if kind == "pose":
                pos = np.asarray(state.head_pos_m)[:, None, :] + rng.normal(size=(n_envs, n_steps, 3)) * 10.0 ** rng.uniform(
                    -3, 1, (n_envs, 1, 1)
                )
                rotvec = rng.normal(size=(n_envs, n_steps, 3)) * rng.uniform(0, 1, (n_envs, 1, 1))
                inputs = np.concatenate([pos, rotvec], axis=-1)
                inputs[rng.random(inputs.shape) < 0.01] = np.nan
                q = runners["pose"](state, jnp.asarray(inputs))
            elif kind == "joint_acc":
                q = runners["joint_acc"](state, jnp.asarray(fuzz_inputs(kind, rng, n_steps, n_envs)))
            else:
                q = runners["jerk"](state, jnp.asarray(fuzz_inputs(kind, rng, n_steps, n_envs)))
            q_traj = np.concatenate([q0[:, None, :], np.asarray(q)], axis=1).transpose(1, 0, 2)
            violations += limit_violations(robot, config.dt_s, q_traj)
            steps += n_envs * n_steps
        results[kind] = {"steps": steps, "violations": violations}
    return results


def machine() -> str:
    return f"{pyplatform.processor() or pyplatform.machine()}, {os.cpu_count()} cores, Python {pyplatform.python_version()}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fuzz-steps", type=int, default=1_024_000, help="fuzz steps per input kind")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-fuzz", action="store_true")
    parser.add_argument("--fuzz-worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--json", default=None, help="write the figures here")
    args = parser.parse_args(argv)

    if args.fuzz_worker:
        print(json.dumps(fuzz(args.fuzz_steps)))
        return 0

    import jax

    report = {"date": datetime.date.today().isoformat(), "machine": machine(), "jax": jax.__version__}
    if not args.skip_speed:
        report["jax_steps_per_s"] = {n: jax_throughput(n) for n in (1, 256, 4096)}
        report["numpy_step_us"] = {}
        for iterations in (2, 1):
            times = numpy_step_times_us(ik_iterations=iterations)
            report["numpy_step_us"][iterations] = {"median": float(np.median(times)), "p99": float(np.percentile(times, 99))}
        report["numpy_primitives_us"] = numpy_primitives_us()
        report["numpy_calls_per_step"] = numpy_calls_per_step()
        report["numpy_add_us"] = numpy_add_us()
        report["ik_residual_worst"] = ik_residuals()
    if not args.skip_fuzz:
        env = dict(os.environ, JAX_ENABLE_X64="1")
        cmd = [sys.executable, __file__, "--fuzz-worker", "--fuzz-steps", str(args.fuzz_steps)]
        out = subprocess.run(cmd, env=env, check=True, stdout=subprocess.PIPE, text=True)
        report["fuzz"] = json.loads(out.stdout.strip().splitlines()[-1])

    print(f"date {report['date']}, {report['machine']}, jax {report['jax']}")
    if "jax_steps_per_s" in report:
        print("| envs | JAX platform steps/s (float32) |\n|---|---|")
        for n, sps in report["jax_steps_per_s"].items():
            print(f"| {n} | {sps:,.0f} |")
        for iterations, t in report["numpy_step_us"].items():
            print(f"\nNumPy single step (float64, ik_iterations={iterations}): median {t['median']:.1f} us, p99 {t['p99']:.1f} us")
        print("\n| NumPy primitive (per default step) | us |\n|---|---|")
        for name, us in report["numpy_primitives_us"].items():
            print(f"| {name} | {us:.1f} |")
        print(f"| sum | {sum(report['numpy_primitives_us'].values()):.1f} |")
        print(f"\nNumPy calls in one default step (ufuncs, reductions, array functions, dot): {report['numpy_calls_per_step']}")
        print(f"NumPy per-call cost on this machine (6-vector add): {report['numpy_add_us']:.2f} us")
        for iterations, r in report["ik_residual_worst"].items():
            print(f"IK residual, 5 mm / 0.5 deg targets, {iterations} DLS iteration(s): worst {r['m']:.2e} m, {r['rad']:.2e} rad")
    if "fuzz" in report:
        print("\n| fuzz input kind | steps | violations (q, qdot, qddot, NaN) |\n|---|---|---|")
        for kind, r in report["fuzz"].items():
            print(f"| {kind} | {r['steps']:,} | {r['violations']} |")
        total = sum(r["steps"] for r in report["fuzz"].values())
        bad = sum(r["violations"] for r in report["fuzz"].values())
        print(f"| total | {total:,} | {bad} |")
    if args.json:
        write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
