"""agents.sensor_mix.SensorMix: both sensors in training, and the runs that use it."""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym  # noqa: F401 (registers the ids)
from agents.config import ConfigError
from agents.residual import ResidualWrapper
from agents.sensor_mix import SensorMix

POS = "svdp_gym/SvDP-Positive-v0"
MIX = "agents.sensor_mix.SensorMix"


def _episodes(env: gym.Env, seed: int, n: int) -> list[tuple[bool, float]]:
    """(noisy, first observed position) of ``n`` short episodes after ``reset(seed=seed)``."""
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=seed if k == 0 else None)
        out.append((env.noisy, float(obs[0])))
    return out


def test_each_episode_draws_a_sensor_and_a_seed_fixes_the_draws():
    env = SensorMix(gym.make(POS, trajectory="random", sensor_noise=True), noisy_fraction=0.5)
    first = _episodes(env, 4, 40)
    assert _episodes(env, 4, 40) == first  # reset(seed) fixes every later episode
    noisy = [n for n, _ in first]
    assert 10 < sum(noisy) < 30
    assert _episodes(env, 5, 40) != first
    for flag, sensor_env in env._envs.items():
        assert (sensor_env.unwrapped.sensor_config.position_noise_std_m > 0.0) == flag
    env.close()


@pytest.mark.parametrize("fraction,expected", [(0.0, False), (1.0, True)])
def test_the_fraction_0_and_1_keep_one_sensor(fraction, expected):
    env = SensorMix(gym.make(POS, sensor_noise=False), noisy_fraction=fraction)
    assert {n for n, _ in _episodes(env, 0, 10)} == {expected}


def test_the_noisy_episodes_are_noisy():
    """Steps go to the env of the episode's sensor: its measured position jitters, the clean one's does not."""
    env = SensorMix(gym.make(POS, trajectory="quintic", sensor_noise=False), noisy_fraction=0.5)
    seen = {}
    obs, _ = env.reset(seed=0)
    while len(seen) < 2:
        positions = [obs[0]] + [env.step(np.zeros(2, np.float32))[0][0] for _ in range(20)]
        seen[env.noisy] = float(np.std(np.diff(positions, 3)))
        obs, _ = env.reset()
    assert seen[True] > 100 * seen[False]


def test_under_the_residual_wrapper():
    env = ResidualWrapper(SensorMix(gym.make(POS, trajectory="random")), "scheduled", [0.3, 0.0], 10)
    obs, _ = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert env.observation_space.contains(obs) and np.isfinite(reward)


@pytest.mark.parametrize("bad", [-0.1, 1.5, True, "0.5"])
def test_bad_fraction(bad):
    with pytest.raises(ValueError, match="noisy_fraction"):
        SensorMix(gym.make(POS), noisy_fraction=bad)


def test_a_run_with_the_mix_is_judged_on_both_sensors():
    from agents.training import resolve_config, validation_sample

    config = resolve_config("sac", POS, residual="scheduled", residual_scale=[0.3, 0.0],
                            hyperparams={"env_wrapper": [{MIX: {"noisy_fraction": 0.5}}]})
    assert [p for p, _ in config.env_wrapper] == [MIX, "agents.residual.ResidualWrapper"]
    names = [c.name for c in validation_sample(config).cases]
    assert names == ["positive/quintic_0.9x/randomize", "positive/quintic_0.9x/both", "positive/ramp_0.9x/randomize",
                     "positive/ramp_0.9x/both", "positive/fast_1.04x/both"]  # fast_1.04x runs nominal / both only
    explicit = dataclasses.replace(config, validation={**config.validation, "conditions": ["nominal"]})
    assert [c.condition for c in validation_sample(explicit).cases] == ["nominal"] * 3
    with pytest.raises(ConfigError, match="validation.conditions"):
        validation_sample(dataclasses.replace(config, validation={**config.validation, "conditions": ["rainy"]}))
    with pytest.raises(ConfigError, match="innermost"):
        resolve_config("sac", POS, residual="scheduled",
                       hyperparams={"env_wrapper": [{"agents.residual.ObservationSubset": {"keys": ["position"]}},
                                                    {MIX: {}}]})
