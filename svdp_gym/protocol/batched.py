"""All seeds of one suite case as one batch: the batched env, one ``predict`` per period.

``gymnasium.make_vec(case.env_id, num_envs=len(case.seeds))`` gives the batched env of the id
(docs/vector.md), whose env i, reset with seed ``case.seeds[i]``, runs the episode the single
env runs from that seed, bit for bit; so a batched suite gives the pool runner's report.
The policy gets the (n, obs) batch and must return (n, 2) actions (the baselines and the
saved agents do; a callable ``obs -> action`` is asked row by row, see :func:`as_policy`).
"""
from __future__ import annotations

import math
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from svdp_gym.protocol.suites import METRICS, Case


class CallablePolicy:
    """A function ``obs -> action`` behind the SB3 ``predict`` signature (row by row for a batch)."""

    def __init__(self, fn: Callable[[np.ndarray], Any]) -> None:
        self.fn = fn

    def __repr__(self) -> str:
        return f"CallablePolicy({getattr(self.fn, '__name__', type(self.fn).__name__)})"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return np.asarray(self.fn(obs), dtype=np.float32).reshape(2), None
        return np.stack([np.asarray(self.fn(row), dtype=np.float32).reshape(2) for row in obs]), None


def as_policy(policy: Any) -> Any:
    """``policy`` if it has ``predict``, a :class:`CallablePolicy` if it is callable; else TypeError."""
    if hasattr(policy, "predict"):
        return policy
    if callable(policy):
        return CallablePolicy(policy)
    raise TypeError(f"policy must be a callable obs -> action or have an SB3-style predict method, "
                    f"got {type(policy).__name__}")


def run_case(policy: Any, case: Case) -> list[dict[str, float]]:
    """The metrics of ``policy``'s episodes on every seed of ``case`` (in ``case.seeds`` order)."""
    n = len(case.seeds)
    envs = gym.make_vec(case.env_id, num_envs=n, **case.env_kwargs)
    try:
        obs, _ = envs.reset(seed=[int(s) for s in case.seeds])
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset()
        set_servo_limit = getattr(policy, "set_servo_limit", None)
        if callable(set_servo_limit):
            set_servo_limit(np.array(envs.get_attr("servo_speed_limit_rad_s"), dtype=np.float64))
        running = np.ones(n, dtype=bool)
        metrics: list[dict[str, float] | None] = [None] * n
        start = np.ones(n, dtype=bool)
        state = None
        while running.any():
            action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            start = np.zeros(n, dtype=bool)
            action = np.asarray(action, dtype=np.float32).reshape(n, 2)
            # an ended env (next-step autoreset) runs on from a reset; its rows are no longer read
            obs, _, terminated, truncated, _ = envs.step(action)
            for i in np.flatnonzero(running & (terminated | truncated)):
                result = envs.unwrapped.episode_metrics(int(i))
                row = {k: float(result.get(k, math.nan)) for k in METRICS if k != "terminated"}
                row["terminated"] = float(bool(terminated[i]))
                metrics[i] = row
                running[i] = False
    finally:
        envs.close()
    return [m for m in metrics if m is not None]
