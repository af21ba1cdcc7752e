"""The Gymnasium adapter passes Gymnasium's own checker and steps like the Brax env."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from jaxmca.gym_env import MotionCueingGymEnv  # noqa: E402
from jaxmca.reference.datasets import simulate_split  # noqa: E402


def test_gym_adapter_passes_check_env():
    refs = np.stack([log.cues for log in simulate_split("validation")[:3]])
    env = MotionCueingGymEnv(refs, window_steps=20)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    truncations = 0
    for _ in range(45):
        obs, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        assert obs.dtype == np.float32 and np.isfinite(reward) and not terminated
        truncations += truncated
    assert truncations == 2
