"""stable-baselines3's ``VecEnv`` over the batched env (SB3 does not take a Gymnasium VectorEnv).

Imports stable-baselines3 (an optional extra, with torch): import this module only where SB3
is used; :mod:`svdp_gym.vector` itself never imports it. The batched env runs in same-step
autoreset mode, which is SB3's convention: a finished env is reset in the step that ends it,
its last observation is ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``
says the episode was cut by its reference's end, and the reset info goes to
``reset_infos``, as ``DummyVecEnv`` over the single env does. ``VecNormalize`` and
``VecMonitor`` wrap it like any SB3 VecEnv.
"""
from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from svdp_gym.vector.env import SvdpVectorEnv

PER_ENV_METHODS = ("episode_metrics",)
"""Methods of :class:`SvdpVectorEnv` that ``env_method`` calls once per selected env, with its index first."""


def make_sb3_vec_env(env_id: str, num_envs: int = 1, **kwargs: Any) -> "SvdpSB3VecEnv":
    """``gymnasium.make_vec(env_id, num_envs, **kwargs)`` in same-step mode, as an SB3 ``VecEnv``."""
    venv = gym.make_vec(env_id, num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    return SvdpSB3VecEnv(venv)


class SvdpSB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a :class:`SvdpVectorEnv` made with ``autoreset_mode="SameStep"``."""

    def __init__(self, venv: SvdpVectorEnv) -> None:
        base = getattr(venv, "unwrapped", venv)
        if not isinstance(base, SvdpVectorEnv):
            raise TypeError(f"venv must be an SvdpVectorEnv, got {type(venv).__name__}")
        if base.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"venv must use autoreset_mode=SameStep (SB3's convention), got {base.autoreset_mode}")
        self.venv = base
        self._actions: np.ndarray | None = None
        super().__init__(base.num_envs, base.single_observation_space, base.single_action_space)

    def reset(self) -> np.ndarray:
        if any(self._options):
            raise ValueError(f"options must be empty (the env takes no reset options), got {self._options}")
        obs, infos = self.venv.reset(seed=list(self._seeds))
        self.reset_infos = _per_env(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        dones = terminated | truncated
        final_info = infos.pop("final_info", None)
        final_obs = infos.pop("final_obs", None)
        per_env = _per_env(infos, self.num_envs)
        if final_info is not None:
            finals = _per_env(final_info, self.num_envs)
            for i in np.flatnonzero(dones).tolist():
                self.reset_infos[i] = per_env[i]
                per_env[i] = finals[i]
                per_env[i]["terminal_observation"] = final_obs[i]
        truncated_only = (truncated & ~terminated).tolist()
        for i, info in enumerate(per_env):
            info["TimeLimit.truncated"] = truncated_only[i]
        return obs, rewards.astype(np.float32), dones, per_env

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-env values of the single env's attributes (``SvdpVectorEnv.get_attr``), else the batch's own."""
        try:
            values: Sequence[Any] = self.venv.get_attr(attr_name)
        except AttributeError:
            if not hasattr(self.venv, attr_name):
                raise
            values = [getattr(self.venv, attr_name)] * self.num_envs
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"attr_name {attr_name!r} cannot be set: the batched env's configuration lives in its "
                             "arrays and is fixed at construction (make a new env)")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """:data:`PER_ENV_METHODS` once per env (its index first); any other method of the batch once, for all envs."""
        selected = list(self._get_indices(indices))
        method = getattr(self.venv, method_name)
        if method_name in PER_ENV_METHODS:
            return [method(i, *method_args, **method_kwargs) for i in selected]
        if len(selected) != self.num_envs:
            raise ValueError(f"indices must select every env for the batch-wide method {method_name!r}, "
                             f"got {selected}")
        return [method(*method_args, **method_kwargs)] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def _per_env(infos: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's batched infos (arrays with ``_key`` masks) as one dict per env."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, values in infos.items():
        if key.startswith("_"):
            continue
        mask = infos[f"_{key}"]
        if isinstance(values, dict):
            nested = _per_env(values, num_envs)
            for i in np.flatnonzero(mask).tolist():
                out[i][key] = nested[i]
            continue
        listed = values.tolist() if isinstance(values, np.ndarray) and values.dtype != object else list(values)
        for i in np.flatnonzero(mask).tolist():
            out[i][key] = listed[i]
    return out
