"""Gymnasium wrappers for the SvDP envs.

:class:`LagrangianReward` turns the 25 bar pressure limit into a constraint handled by a
Lagrange multiplier, for constrained RL with any unconstrained library (SB3, sb3-contrib,
skrl, TorchRL, rl-zoo3, RLlib): safety-gymnasium and OmniSafe cannot be installed beside
Gymnasium >= 1.0, so the Lagrangian method lives here as a reward wrapper.
"""
from __future__ import annotations

import math
from numbers import Real
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

MULTIPLIER_KEY = "lagrange_multiplier"
"""Info key of the multiplier that weighted this step's cost (also in the reset info)."""
EPISODE_COST_KEY = "episode_cost_mean"
"""Info key, at the end of an episode, of its mean cost per step (the value the update used)."""


class LagrangianReward(gym.Wrapper):
    """Reward minus a Lagrange multiplier times the cost, the multiplier adapted by dual ascent.

    Why: the thesis asks for velocity tracking *while* the lowest chamber pressure stays at
    or below 25 bar (chapter 6, section 3.2): the limit is a constraint, not a term to trade
    against tracking at a rate fixed by hand. The env's reward prices each bar above the limit
    at a fixed weight; a weight too low lets the agent buy tracking with pressure, one too
    high makes it give up tracking for margin it does not need. The Lagrangian relaxation
    ``max_pi min_{lambda >= 0} J_reward(pi) - lambda (J_cost(pi) - cost_limit)`` finds the
    weight that just meets the limit: every step pays

        reward' = reward - lambda * info[cost_key]

    and at the end of every episode (terminated or truncated, or cut short by ``reset``)

        lambda <- max(0, lambda + multiplier_lr * (mean cost per step of the episode - cost_limit))

    so lambda rises while the limit is violated on average and falls back to 0 once it holds
    with margin. This is the usual dual (sub)gradient step, and it is slow on the way down: once
    an episode has no cost at all, lambda falls by only ``multiplier_lr * cost_limit`` per
    episode (0.1 x 0.05 bar = 0.005 with the defaults and a 0.05 bar limit), so a multiplier
    that rose to 1 takes 200 cost-free episodes to return to 0. Raise ``multiplier_lr`` (it
    scales the rise as much) or ``cost_limit`` for a faster decay, or start a new run from a
    smaller ``initial_multiplier``. With the SvDP envs ``info["cost"]`` is the excess of the lowest chamber
    pressure over the limit in bar (mean over the periods of one agent step), so
    ``cost_limit`` is the tolerated mean excess in bar: ``cost_limit = 0`` never lets lambda
    fall once it has risen, a small positive limit (e.g. 0.05 bar) lets it decay.

    ``info[MULTIPLIER_KEY]`` ("lagrange_multiplier") is the multiplier that weighted the step
    (also in the reset info); at the end of an episode ``info[EPISODE_COST_KEY]``
    ("episode_cost_mean") is the mean cost the update used, and :attr:`multiplier` the
    updated value. Each wrapper instance keeps its own multiplier: in a vector env every
    sub-env adapts its own, from its own episodes.

    Args:
        env: the env to wrap; its step info must hold ``cost_key``.
        cost_limit: tolerated mean cost per step, finite and >= 0.
        multiplier_lr: dual ascent step per episode, finite and > 0 (multiplier units per
            cost unit: per bar for the SvDP envs).
        initial_multiplier: lambda before the first episode, finite and >= 0.
        cost_key: info key of the per-step cost.
    """

    def __init__(self, env: gym.Env, *, cost_limit: float, multiplier_lr: float = 0.1,
                 initial_multiplier: float = 0.0, cost_key: str = "cost") -> None:
        if not isinstance(env, gym.Env):
            raise TypeError(f"env must be a gymnasium.Env, got {type(env).__name__}")
        if not isinstance(cost_key, str) or not cost_key:
            raise TypeError(f"cost_key must be a non-empty str, got {cost_key!r}")
        super().__init__(env)
        self.cost_limit = _real("cost_limit", cost_limit, positive=False)
        self.multiplier_lr = _real("multiplier_lr", multiplier_lr, positive=True)
        self._multiplier = _real("initial_multiplier", initial_multiplier, positive=False)
        self.cost_key = cost_key
        self._cost_sum = 0.0
        self._steps = 0

    @property
    def multiplier(self) -> float:
        """The current Lagrange multiplier lambda (>= 0)."""
        return self._multiplier

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if self._steps > 0:  # the previous episode was cut short (e.g. by an outer TimeLimit)
            self._update()
        observation, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        info[MULTIPLIER_KEY] = np.float64(self._multiplier)
        return observation, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.cost_key not in info:
            raise KeyError(f"LagrangianReward needs info[{self.cost_key!r}] at every step; "
                           f"the wrapped env's info has {sorted(info)}")
        cost = float(info[self.cost_key])
        if not math.isfinite(cost):
            raise ValueError(f"info[{self.cost_key!r}] must be finite, got {cost!r}")
        multiplier = self._multiplier
        self._cost_sum += cost
        self._steps += 1
        info = dict(info)
        info[MULTIPLIER_KEY] = np.float64(multiplier)
        if terminated or truncated:
            info[EPISODE_COST_KEY] = np.float64(self._update())
        return observation, float(reward) - multiplier * cost, terminated, truncated, info

    def _update(self) -> float:
        """Dual ascent step on the finished episode; returns its mean cost per step."""
        mean_cost = self._cost_sum / self._steps
        self._multiplier = max(0.0, self._multiplier + self.multiplier_lr * (mean_cost - self.cost_limit))
        self._cost_sum = 0.0
        self._steps = 0
        return mean_cost


def _real(name: str, value: Any, *, positive: bool) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (Real, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number) or (number <= 0.0 if positive else number < 0.0):
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, got {value!r}")
    return number
