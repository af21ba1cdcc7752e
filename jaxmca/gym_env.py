"""A Gymnasium adapter over the training environment, for Stable-Baselines3 users (the paper's toolchain).

    from jaxmca.gym_env import MotionCueingGymEnv
    env = MotionCueingGymEnv(references)            # (drives, T, 6) cues on the 12 ms grid
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

One environment, stepped through the jitted ``MotionCueingEnv`` (same observation, reward and window
logic); a window's end is reported as ``truncated``; the episode never terminates otherwise.
"""

from __future__ import annotations

import gymnasium as gym
import jax
import numpy as np

from jaxmca import cueing
from jaxmca.env import MotionCueingEnv


class MotionCueingGymEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, references, **env_kwargs):
        self._env = MotionCueingEnv(references, **env_kwargs)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (cueing.OBSERVATION_SIZE,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._reset = jax.jit(self._env.reset)
        self._step = jax.jit(self._env.step)
        self._state = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        self._state = self._reset(key)
        return np.asarray(self._state.obs, dtype=np.float32), {}

    def step(self, action):
        previous = self._state.pipeline_state
        self._state = self._step(self._state, np.asarray(action, dtype=np.float32))
        info = {k: float(v) for k, v in self._state.metrics.items()}
        info |= {"drive": int(previous.drive), "t": int(previous.t)}
        truncated = bool(self._state.info["truncation"])  # the window ended
        terminated = bool(self._state.done) and not truncated  # the cockpit left its envelope
        return np.asarray(self._state.obs, dtype=np.float32), float(self._state.reward), terminated, truncated, info
