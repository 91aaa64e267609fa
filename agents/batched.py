"""The training envs of a run on the batched env (:mod:`svdp_gym.vector`), as an SB3 ``VecEnv``.

What the run's wrappers do on N single envs in a ``DummyVecEnv`` (:func:`agents.learner.training_vec_env`
with ``vec_env="dummy"``) is done here on one :class:`svdp_gym.vector.SvdpVectorEnv`, step for step:

- plain RL: the batched env at the run's ``action_repeat`` through the SB3 adapter
  (:class:`svdp_gym.vector.sb3.SvdpSB3VecEnv`), with :class:`VecObservationSubset` for an
  ``ObservationSubset`` entry;
- residual RL: :class:`BatchedResidualVecEnv`, :class:`agents.residual.ResidualWrapper` on N
  envs at 1 ms: one baseline per env, every 1 ms, and an env whose episode ends inside the
  agent step is not stepped again before the step returns (the batch advances only the
  envs still running, :class:`PartialStepVectorEnv`).

The SB3 adapter has no step of some envs only, hence the subclass here.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from svdp_gym.vector.env import SvdpVectorEnv
from svdp_gym.vector.sb3 import SvdpSB3VecEnv, _per_env

from .config import RESIDUAL_WRAPPER, ConfigError, supports_batched
from .residual import compose, make_baseline, observation_indices, residual_scale_vector

OBSERVATION_WRAPPER = "agents.residual.ObservationSubset"


class PartialStepVectorEnv(SvdpVectorEnv):
    """:class:`SvdpVectorEnv` (autoreset disabled) that can advance some of its envs only."""

    def step_envs(self, actions: Any, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                                   dict[str, Any]]:
        """One step of the envs in ``active`` (bool, shape (N,)); the others keep their state and
        get zero rewards and no flags. An env that ends stays ended until ``reset(options=...)``."""
        if not isinstance(active, np.ndarray) or active.dtype != np.bool_ or active.shape != (self.num_envs,):
            raise ValueError(f"active must be a bool array of shape ({self.num_envs},), got {active!r}")
        if (active & self._ended).any():
            raise RuntimeError(f"envs {np.flatnonzero(active & self._ended).tolist()} have ended: reset them first")
        values = self._validate_actions(actions)
        batch = self.batch
        batch.step(active, values, self.num_threads)
        terminated = active & batch.terminated
        truncated = active & batch.truncated
        done = terminated | truncated
        infos = self._step_infos(active, done)
        self._ended |= done
        return batch.obs.copy(), np.where(active, batch.rewards, 0.0), terminated, truncated, infos


class VecObservationSubset(VecEnvWrapper):
    """:class:`agents.residual.ObservationSubset` on a VecEnv: the named entries of every observation."""

    def __init__(self, venv: VecEnv, keys: list[str]) -> None:
        self.indices = observation_indices(keys)
        space = venv.observation_space
        super().__init__(venv, observation_space=gym.spaces.Box(space.low[self.indices], space.high[self.indices],
                                                                dtype=space.dtype))

    def reset(self) -> np.ndarray:
        return self.venv.reset()[:, self.indices]

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = np.asarray(info["terminal_observation"])[self.indices]
        return obs[:, self.indices], rewards, dones, infos


class BatchedResidualVecEnv(SvdpSB3VecEnv):
    """:class:`agents.residual.ResidualWrapper` (and an ``ObservationSubset``) over N batched 1 ms envs.

    Per env exactly what the wrapper does on a single env: the baseline (one per env) acts on
    the latest observation every 1 ms, the agent's scaled residual is added, the reward is the
    mean of the 1 ms rewards plus, on termination, ``-ceil(remaining periods / action_repeat)``;
    ``info["cost"]`` is the largest over the periods. Ended envs are reset when the agent step
    returns (SB3's ``terminal_observation`` / ``TimeLimit.truncated`` as :class:`SvdpSB3VecEnv`).
    """

    def __init__(self, venv: PartialStepVectorEnv, baseline: str, residual_scale: Any = 0.1,
                 action_repeat: int = 1, observation_keys: list[str] | None = None) -> None:
        if not isinstance(venv, PartialStepVectorEnv) or venv.autoreset_mode != AutoresetMode.DISABLED:
            raise TypeError("venv must be a PartialStepVectorEnv with autoreset_mode='Disabled'")
        if venv.get_attr("action_repeat")[0] != 1:
            raise ValueError("the residual batch needs envs with action_repeat=1 (it repeats itself)")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) or action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.venv = venv
        self._actions = None
        self.action_repeat = int(action_repeat)
        self.residual_scale = residual_scale_vector(residual_scale)
        direction = venv.get_attr("direction")[0]
        self.baselines = [make_baseline(baseline, direction) for _ in range(venv.num_envs)]
        self.indices = observation_indices(observation_keys)
        space = venv.single_observation_space
        if self.indices is not None:
            space = gym.spaces.Box(space.low[self.indices], space.high[self.indices], dtype=space.dtype)
        VecEnv.__init__(self, venv.num_envs, space, venv.single_action_space)
        self._obs: np.ndarray | None = None
        self._start = np.ones(venv.num_envs, dtype=np.bool_)

    def _seen(self, obs: np.ndarray) -> np.ndarray:
        return obs if self.indices is None else obs[..., self.indices]

    def _reset_baselines(self, indices: list[int]) -> None:
        limits = self.venv.get_attr("servo_speed_limit_rad_s")
        for i in indices:
            self.baselines[i].reset()
            self.baselines[i].set_servo_limit(limits[i])
            self._start[i] = True

    def reset(self) -> np.ndarray:
        obs = super().reset()
        self._reset_baselines(list(range(self.num_envs)))
        self._obs = obs
        return self._seen(obs)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None or self._obs is None:
            raise RuntimeError("step_wait() called without reset() and step_async()")
        residual = np.asarray(self._actions, dtype=np.float32).reshape(self.num_envs, 2)
        self._actions = None
        if not np.all(np.isfinite(residual)):
            raise ValueError(f"actions must be finite, got NaN or infinity for envs "
                             f"{np.flatnonzero(~np.all(np.isfinite(residual), axis=1)).tolist()}")
        n = self.num_envs
        obs = self._obs
        active = np.ones(n, dtype=np.bool_)
        dense, cost, periods, penalty = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        base = np.zeros((n, 2), np.float32)
        terminated, truncated = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        ended_infos: dict[int, dict[str, Any]] = {}
        infos: dict[str, Any] = {}
        for _ in range(self.action_repeat):
            running = np.flatnonzero(active).tolist()
            for i in running:
                base[i], _ = self.baselines[i].predict(obs[i], episode_start=np.array([self._start[i]]))
            self._start[active] = False
            actions = compose(base, residual, self.residual_scale)
            obs, rewards, term, trunc, infos = self.venv.step_envs(actions, active)
            step_dense = rewards.copy()
            if term.any():
                per_env = _per_env(infos, n)
                for i in np.flatnonzero(term).tolist():
                    step_dense[i] = sum(float(v) for k, v in per_env[i].items() if k.startswith("reward_"))
                    remaining = -(float(rewards[i]) - step_dense[i])
                    penalty[i] = -float(math.ceil(round(remaining) / self.action_repeat))
            dense[active] += step_dense[active]
            periods[active] += 1
            cost[active] = np.maximum(cost[active], infos["cost"][active])
            terminated |= term
            truncated |= trunc
            done = term | trunc
            if done.any():
                per_env = _per_env(infos, n)
                for i in np.flatnonzero(done).tolist():
                    ended_infos[i] = per_env[i]
                active &= ~done
            if not active.any():
                break
        per_env = _per_env(infos, n)
        for i, info in ended_infos.items():
            per_env[i] = info
        dones = terminated | truncated
        for i, info in enumerate(per_env):
            info["cost"] = float(cost[i])
            info["baseline_action"] = base[i].copy()
            info["residual_action"] = self.residual_scale * np.clip(residual[i], -1.0, 1.0)
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            ended = np.flatnonzero(dones).tolist()
            for i in ended:
                per_env[i]["terminal_observation"] = self._seen(obs[i]).copy()
            obs, reset_infos = self.venv.reset(options={"reset_mask": dones})
            fresh = _per_env(reset_infos, n)
            for i in ended:
                self.reset_infos[i] = fresh[i]
            self._reset_baselines(ended)
        self._obs = obs
        rewards = (dense / periods + penalty).astype(np.float32)
        return self._seen(obs).copy(), rewards, dones, per_env


def batched_training_env(env_id: str, n_envs: int, env_kwargs: dict[str, Any],
                         wrappers: tuple[tuple[str, dict], ...]) -> VecEnv:
    """The run's ``n_envs`` training envs on one batched env (``env_kwargs`` built by
    :func:`agents.config.build_env_kwargs`); ConfigError if a wrapper has no batched form.

    The batched env steps its envs on numba's threads (``numba.get_num_threads()``: all cores,
    or what ``NUMBA_NUM_THREADS`` or a Ray trial's CPUs allow): PPO alternates rollouts and
    updates, so the rollout may take every core (200k agent steps of plain PPO, 16 envs, in
    37 s against 73 s on one thread, docs/training_speed.md). The episodes do not depend on it."""
    threads = numba.get_num_threads()
    reason = supports_batched(env_id, wrappers)
    if reason:
        raise ConfigError(f"--vec-env batched: {reason} (use --vec-env dummy)")
    residual = next((k for p, k in wrappers if p == RESIDUAL_WRAPPER), None)
    keys = next((list(k["keys"]) for p, k in wrappers if p == OBSERVATION_WRAPPER), None)
    if residual is None:
        venv: VecEnv = SvdpSB3VecEnv(gym.make_vec(env_id, num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                                  num_threads=threads, **env_kwargs))
        return venv if keys is None else VecObservationSubset(venv, keys)
    batch = PartialStepVectorEnv(n_envs, **{**(gym.spec(env_id).kwargs or {}), **env_kwargs},
                                 autoreset_mode=AutoresetMode.DISABLED, num_threads=threads)
    return BatchedResidualVecEnv(batch, residual["baseline"], residual.get("residual_scale", 0.1),
                                 residual.get("action_repeat", 1), keys)
