"""Training episodes on both sensors: each episode draws a clean or a noisy position sensor.

An SvDP env's sensor is fixed when it is made (``sensor_noise``). A policy that must do well
on both (the residual agents on ``baselines.scheduled``, whose base runs a different thesis
set on each) has to see both during training, so :class:`SensorMix` holds the env it wraps and
a twin made from the same id and kwargs with the other sensor, and steps one of them per
episode, the noisy one with probability ``noisy_fraction``. It is a training wrapper only:
an agent is evaluated on the plain env of each suite case (:class:`agents.residual.AgentPolicy`
does not replay it).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.utils import seeding


class SensorMix(gym.Wrapper):
    """Per episode, the wrapped env or its twin with the other ``sensor_noise`` (module docstring).

    Must be the innermost wrapper (it remakes the env from ``env.spec``). ``reset(seed=s)``
    seeds the draw and both envs (``s`` and ``s + 1``), so that it fixes every episode after it."""

    def __init__(self, env: gym.Env, noisy_fraction: float = 0.5) -> None:
        super().__init__(env)
        if isinstance(noisy_fraction, bool) or not isinstance(noisy_fraction, (int, float)) \
                or not 0.0 <= noisy_fraction <= 1.0:
            raise ValueError(f"noisy_fraction must be a number in [0, 1], got {noisy_fraction!r}")
        if env.spec is None or getattr(env.unwrapped, "sensor_config", None) is None:
            raise ValueError("SensorMix needs an SvDP env made by gymnasium.make (it remakes it from env.spec)")
        noisy = env.unwrapped.sensor_config.position_noise_std_m > 0.0
        twin = gym.make(env.spec.id, **{**env.spec.kwargs, "sensor_noise": not noisy})
        self.noisy_fraction = float(noisy_fraction)
        self._envs = {noisy: env, not noisy: twin}
        self._draw, _ = seeding.np_random(None)

    @property
    def noisy(self) -> bool:
        """Whether the running episode has the noisy sensor."""
        return self.env is self._envs[True]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._draw, _ = seeding.np_random(seed)
        self.env = self._envs[bool(self._draw.random() < self.noisy_fraction)]
        if seed is None:
            return self.env.reset(options=options)
        envs = list(self._envs.values())
        idle = envs[1 - envs.index(self.env)]
        idle.reset(seed=seed + envs.index(idle))  # seeds the idle twin's generator for its later episodes
        return self.env.reset(seed=seed + envs.index(self.env), options=options)

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
