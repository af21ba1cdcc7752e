"""The training precision: float32 JAX (run in a subprocess, the test session itself is float64)."""

import json
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import json, numpy as np, jax, jax.numpy as jnp
    from jaxmca import jax_backend as jb
    from jaxmca.platform import PlatformConfig
    from jaxmca.robot import kr500
    robot, config = kr500(), PlatformConfig()
    n_envs, n_steps = 64, 300
    state = jax.vmap(lambda _: jb.initial_state(robot, config))(jnp.arange(n_envs))
    key = jax.random.PRNGKey(0)
    actions = jax.random.uniform(key, (n_steps, n_envs, 6), minval=-1.0, maxval=1.0)
    actions = actions.at[::7, ::5, 2].set(jnp.nan)
    rollout = jax.jit(jax.vmap(lambda s, a: jb.rollout_jerk(robot, config, s, a)[1], in_axes=(0, 1)))
    states, outs = rollout(state, actions)
    q = np.asarray(states.q_rad, dtype=np.float64)
    lim = robot.limits
    print(json.dumps(dict(
        dtype=str(states.q_rad.dtype),
        finite=bool(np.isfinite(q).all() and np.isfinite(np.asarray(outs.specific_force_m_s2)).all()),
        q_over_rad=float(max((q - lim.q_max_rad).max(), (lim.q_min_rad - q).max())),
        qd_over_rad_s=float((np.abs(np.asarray(states.qd_rad_s)) - lim.qd_max_rad_s).max()),
        rejected=int(np.asarray(outs.input_rejected).sum()),
    )))
    """
)


def test_float32_vmapped_rollout_is_safe():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["dtype"] == "float32"
    assert result["finite"]
    assert result["q_over_rad"] <= 1e-6  # float32 rounding of q (|q| <= 3.3 rad)
    assert result["qd_over_rad_s"] <= 1e-3  # float32 rounding of (q_t - q_{t-1}) / dt
    assert result["rejected"] == len(range(0, 300, 7)) * len(range(0, 64, 5))
