"""Residual RL on top of a thesis baseline, and the policy that replays a trained agent.

Residual action
---------------
The agent does not command the plant directly: its action ``r`` in [-1, 1]^2 is scaled per
dimension by ``residual_scale`` and added to the action ``b`` of a baseline controller
(``baselines.make(name, direction)``) that reads the same observation::

    action = clip(b(obs) + residual_scale * r, -1, 1)

With a zero residual the agent *is* the baseline, so a freshly initialised agent (actor
output ~0) starts at the baseline's performance and only has to learn a correction.

Decision period
---------------
The baseline controllers are discretised at 1 ms (Tustin), so they must run every control
period. :class:`ResidualWrapper` therefore wraps an env built with ``action_repeat=1`` and
repeats itself: one agent step holds the residual for ``action_repeat`` periods while the
baseline is updated every 1 ms from the latest observation. The agent's reward is the mean of
the 1 ms rewards over the periods run (what the env's own ``action_repeat`` gives for a held
action) and, on termination, ``-ceil(remaining periods / action_repeat)`` as the env's own.

:class:`AgentPolicy` replays exactly this at evaluation time on a plain ``action_repeat=1``
env (the agent is queried every ``action_repeat``-th call and its action held), so a trained
agent, residual or not, is evaluated by the same :func:`svdp_gym.protocol.rollout.evaluate` as the
baselines, on the same env configuration and with 1 ms traces.

Observed entries
----------------
:class:`ObservationSubset` (outside the residual wrapper) shows the agent only some entries
of the observation, by name (``svdp_gym.task.observation.NAMES``); the baseline underneath still
reads all of them. With the reference entries only (position, velocity, acceleration and
the velocity previews) the agent is a learned feed-forward: it cannot react to the sensor
noise, while the baseline's feedback handles the plant. :class:`AgentPolicy` selects the
same entries before it queries the model.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import gymnasium as gym
import numpy as np


def residual_scale_vector(scale: float | Sequence[float], size: int = 2) -> np.ndarray:
    """``scale`` broadcast to one float32 entry per action dimension; ValueError unless finite and >= 0."""
    arr = np.broadcast_to(np.asarray(scale, dtype=np.float64), (size,)).astype(np.float32)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"residual_scale must be finite and >= 0, got {scale!r}")
    return arr


def compose(baseline_action: np.ndarray, residual: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``clip(baseline_action + scale * clip(residual, -1, 1), -1, 1)`` as float32."""
    r = np.clip(np.asarray(residual, dtype=np.float32), -1.0, 1.0)
    return np.clip(np.asarray(baseline_action, dtype=np.float32) + scale * r, -1.0, 1.0).astype(np.float32)


def reward_terms(info: dict[str, Any]) -> float:
    """Sum of the env's ``reward_*`` info terms: the period's reward without the termination penalty."""
    return float(sum(float(v) for k, v in info.items() if k.startswith("reward_")))


def _direction(env: gym.Env) -> str:
    direction = getattr(env.unwrapped, "direction", None)
    if direction is None:
        raise ValueError("the residual wrapper needs an SvDP env (env.unwrapped.direction)")
    return direction


def make_baseline(name: str, direction: str):
    """``baselines.make(name, direction)``; the blended controller exists for "full" only."""
    import baselines

    return baselines.make(name, direction)


class ResidualWrapper(gym.Wrapper):
    """Agent action = scaled residual added to a baseline's action (see module docstring).

    ``env`` must run at ``action_repeat=1``; ``action_repeat`` here is the agent's decision
    period in 1 ms control periods. ``info`` gains ``baseline_action`` and ``residual_action``
    (of the last period) and ``cost`` is the largest over the repeated periods.
    """

    def __init__(self, env: gym.Env, baseline: str, residual_scale: float | Sequence[float] = 0.1,
                 action_repeat: int = 1) -> None:
        super().__init__(env)
        if getattr(env.unwrapped, "action_repeat", 1) != 1:
            raise ValueError("ResidualWrapper needs an env with action_repeat=1 (it repeats itself, "
                             "so that the baseline runs every 1 ms)")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) or action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.baseline_name = baseline
        self.baseline = make_baseline(baseline, _direction(env))
        self.residual_scale = residual_scale_vector(residual_scale, env.action_space.shape[0])
        self.action_repeat = int(action_repeat)
        self._obs: np.ndarray | None = None
        self._start = True

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.baseline.reset()
        self.baseline.set_servo_limit(self.env.unwrapped.servo_speed_limit_rad_s)  # params may set another
        self._obs = obs
        self._start = True
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("step() called before reset()")
        residual = np.asarray(action, dtype=np.float32).reshape(self.action_space.shape)
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"action must be finite, got {residual!r}")
        dense = 0.0
        cost = 0.0
        periods = 0
        penalty = 0.0
        obs, terminated, truncated, info = self._obs, False, False, {}
        base = np.zeros(2, np.float32)
        for _ in range(self.action_repeat):
            base, _ = self.baseline.predict(obs, episode_start=np.array([self._start]))
            self._start = False
            obs, reward, terminated, truncated, info = self.env.step(compose(base, residual, self.residual_scale))
            periods += 1
            step_dense = float(reward) if not terminated else reward_terms(info)
            dense += step_dense
            cost = max(cost, float(info.get("cost", 0.0)))
            if terminated:
                remaining = -(float(reward) - step_dense)  # the env's -remaining periods
                penalty = -float(math.ceil(round(remaining) / self.action_repeat))
            if terminated or truncated:
                break
        self._obs = obs
        info = dict(info)
        info["cost"] = cost
        info["baseline_action"] = np.asarray(base, dtype=np.float32)
        info["residual_action"] = self.residual_scale * np.clip(residual, -1.0, 1.0)
        return obs, dense / periods + penalty, terminated, truncated, info


def observation_indices(keys: Sequence[str] | None) -> np.ndarray | None:
    """Indices of the named observation entries (None: all of them); ValueError on an unknown name."""
    from svdp_gym.task.observation import INDEX

    if keys is None:
        return None
    if isinstance(keys, str) or not keys:
        raise ValueError(f"observation keys must be a non-empty list of names, got {keys!r}")
    unknown = [k for k in keys if k not in INDEX]
    if unknown:
        raise ValueError(f"unknown observation entries {unknown}; accepted: {', '.join(INDEX)}")
    if len(set(keys)) != len(keys):
        raise ValueError(f"observation keys must be distinct, got {list(keys)}")
    return np.array([INDEX[k] for k in keys], dtype=np.intp)


class ObservationSubset(gym.ObservationWrapper):
    """The agent sees only the observation entries named in ``keys``, in that order."""

    def __init__(self, env: gym.Env, keys: Sequence[str]) -> None:
        super().__init__(env)
        self.keys = list(keys)
        self.indices = observation_indices(self.keys)
        space = env.observation_space
        self.observation_space = gym.spaces.Box(space.low[self.indices], space.high[self.indices], dtype=space.dtype)

    def observation(self, observation):
        return np.asarray(observation)[self.indices]


class AgentPolicy:
    """A trained agent (SB3 model, optionally residual) behind the SB3 ``predict`` interface,
    for an env with ``action_repeat=1``.

    Every ``action_repeat``-th call (counted from each ``episode_start``) asks the model for a
    deterministic action (on the ``observation_keys`` entries, as :class:`ObservationSubset`
    showed them; None: all) and holds it; with a residual baseline the baseline runs every call
    and the held residual is added as in :class:`ResidualWrapper`. One observation (what
    :func:`svdp_gym.protocol.rollout.rollout` passes) or the (n, obs) batch of envs that started
    together (:mod:`svdp_gym.protocol.batched`).
    """

    def __init__(self, model: Any, action_repeat: int = 1, residual: str | None = None,
                 residual_scale: float | Sequence[float] = 0.0, direction: str | None = None,
                 name: str = "agent", observation_keys: Sequence[str] | None = None) -> None:
        self.model = model
        self.observation_keys = list(observation_keys) if observation_keys is not None else None
        self._indices = observation_indices(self.observation_keys)
        self.action_repeat = int(action_repeat)
        self.residual = residual
        self.residual_scale = residual_scale_vector(residual_scale)
        self.baseline = make_baseline(residual, direction) if residual else None
        self.name = name
        self._count = 0
        self._held: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, action_repeat={self.action_repeat}, residual={self.residual!r})"

    def reset(self) -> None:
        self._count = 0
        self._held = None
        if self.baseline is not None:
            self.baseline.reset()

    def set_servo_limit(self, servo_limit_rad_s: float) -> None:
        """The env's servo speed limit, for the residual baseline's commands (called by
        :func:`svdp_gym.protocol.rollout.rollout` after each reset); a plain agent needs none."""
        if self.baseline is not None:
            self.baseline.set_servo_limit(servo_limit_rad_s)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        if obs.ndim == 2 and obs.shape[0] > 1:
            return self._predict_batch(obs, episode_start, deterministic)
        if obs.ndim != 1:
            if obs.shape[0] != 1:
                raise ValueError("AgentPolicy.predict takes one observation or an (n, obs) batch")
            obs = obs[0]
        start = bool(np.any(episode_start)) if episode_start is not None else self._held is None
        if start:
            self._count = 0
        if self._count % self.action_repeat == 0 or self._held is None:
            seen = obs if self._indices is None else obs[self._indices]
            action, _ = self.model.predict(seen, deterministic=deterministic)
            self._held = np.asarray(action, dtype=np.float32).reshape(2)
        self._count += 1
        if self.baseline is None:
            return np.clip(self._held, -1.0, 1.0), None
        base, _ = self.baseline.predict(obs, episode_start=np.array([start]))
        return compose(base, self._held, self.residual_scale), None

    def _predict_batch(self, obs: np.ndarray, episode_start, deterministic: bool):
        """A batch of envs that started their episodes together (the batched suite): one count for all rows,
        each row asked of the model one at a time, so that every row gets the single-env action."""
        n = obs.shape[0]
        start = bool(np.all(episode_start)) if episode_start is not None else self._held is None
        if start:
            self._count = 0
        if self._count % self.action_repeat == 0 or self._held is None or np.shape(self._held) != (n, 2):
            seen = obs if self._indices is None else obs[:, self._indices]
            self._held = np.stack([np.asarray(self.model.predict(row, deterministic=deterministic)[0],
                                              dtype=np.float32).reshape(2) for row in seen])
        self._count += 1
        if self.baseline is None:
            return np.clip(self._held, -1.0, 1.0), None
        base, _ = self.baseline.predict(obs, episode_start=np.full(n, start))
        return np.stack([compose(base[i], self._held[i], self.residual_scale) for i in range(n)]), None
