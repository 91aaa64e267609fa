"""The project's own env factories in fresh-interpreter workers (SubprocVecEnv with spawn): the
plain id works there, because unpickling the factory imports its module and so svdp_gym, which
registers the ids. A user's ``lambda: gym.make(plain id)`` has no such import: docs/libraries.md
(top) gives the module-prefixed id for it."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from agents.run_config import resolve_config

POS = "svdp_gym/SvDP-Positive-v0"


@pytest.mark.slow
def test_training_env_factory_runs_in_spawned_workers_with_the_plain_id():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from agents.learner import make_training_env

    config = resolve_config("sac", POS, {"trajectory": "quintic", "randomize": False, "sensor_noise": False},
                            n_envs=2)
    assert config.env_id == POS  # the plain id, not svdp_gym:svdp_gym/...
    envs = SubprocVecEnv([functools.partial(make_training_env, config, i) for i in range(2)], start_method="spawn")
    try:
        obs = envs.reset()
        obs, rewards, dones, infos = envs.step(np.zeros((2, 2), dtype=np.float32))
    finally:
        envs.close()
    assert obs.shape == (2, 16) and np.all(np.isfinite(rewards)) and not dones.any()
