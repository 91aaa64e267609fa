"""``SvdpVectorEnv``: N SvDP envs as one ``gymnasium.vector.VectorEnv``, stepped in one numba call.

Every env is ``svdp_gym.env.SvdpEnv`` with the same kwargs: the constructor builds one
``SvdpEnv`` to check them and take its configuration (so a kwarg means what it means there),
the step runs :mod:`svdp_gym.vector.kernel` over all envs, and a reset (Python, per env, once
an episode) draws from that env's own generator exactly as the single env does
(:mod:`svdp_gym.vector.batch`). N batched envs and ``SyncVectorEnv`` over N single envs with
the same seeds and actions give the same episodes (tests/test_vector.py).

Gymnasium 1.x semantics: ``autoreset_mode`` next-step (default), same-step or disabled, in
``metadata["autoreset_mode"]``; infos are arrays with ``_key`` masks, as ``SyncVectorEnv``
builds them from the single env's infos (``termination_reason`` and ``episode_metrics`` only
where an episode ended). Rendering is not batched: ``render_mode`` must be None (use the
single env, whose renderer keeps a per-episode history).
"""
from __future__ import annotations

from typing import Any, Sequence

import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from svdp_gym.env import REWARD_TERM_KEYS, SvdpEnv
from svdp_gym.plant.simulation import DEFAULT_SUBSTEPS
from svdp_gym.task.arguments import unexpected_keywords
from svdp_gym.vector import kernel as kn
from svdp_gym.vector.batch import Batch

_REASONS = {kn.REASON_END_STOP: "end_stop", kn.REASON_NON_FINITE: "non_finite_state"}
_NEUTRAL_KEYS = ("cost", "cost_max", *REWARD_TERM_KEYS, "throttled_power_w", "action_clipped", "clipped_actions_total")
"""The per-step keys a reset info holds at 0 (``SvdpEnv``'s neutral step info)."""
PER_ENV_ATTRIBUTES = ("params", "trajectory", "servo_speed_limit_rad_s", "np_random", "np_random_seed")
"""Attributes of ``SvdpEnv`` that differ between the envs of a batch (``get_attr`` gives one per env)."""
KWARGS = ("num_envs", "direction", "trajectory", "start", "sensor_noise", "randomize", "action_repeat", "params",
          "reward", "substeps", "render_mode", "conditions", "num_threads", "autoreset_mode")
"""The keyword arguments of :class:`SvdpVectorEnv`: ``SvdpEnv``'s, ``num_envs``, ``num_threads``, ``autoreset_mode``."""
SHARED_ATTRIBUTES = ("direction", "action_repeat", "base_params", "reward_config", "sensor_config", "randomization",
                     "random_reference", "action_space", "observation_space")
"""Attributes of ``SvdpEnv`` that every env of a batch shares."""


def _check_int(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


class SvdpVectorEnv(VectorEnv):
    """``num_envs`` copies of ``SvdpEnv`` (same kwargs, see its docstring) in arrays.

    ``num_threads``: numba threads the step spreads the envs over (1: the calling thread
    only; None: all of numba's threads). ``autoreset_mode``: a ``gymnasium.vector.AutoresetMode``
    or its value. Actions are ``(num_envs, 2)`` real numbers; a wrong shape or dtype, NaN or
    infinity raises ``ValueError`` and no env advances.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, direction: str = "positive", trajectory: Any = "quintic",
                 start: str | None = None, sensor_noise: Any = None, randomize: Any = False, action_repeat: int = 1,
                 params: Any = None, reward: Any = None, substeps: int = DEFAULT_SUBSTEPS,
                 render_mode: str | None = None, conditions: str | None = None, num_threads: int | None = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **unknown: Any) -> None:
        if unknown:
            raise TypeError(unexpected_keywords("SvdpVectorEnv", unknown, KWARGS))
        n = _check_int("num_envs", num_envs, 1, 1_000_000)
        max_threads = numba.config.NUMBA_NUM_THREADS
        self.num_threads = max_threads if num_threads is None else _check_int("num_threads", num_threads, 1,
                                                                              max_threads)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        if render_mode is not None:
            raise ValueError(f"render_mode must be None for the batched env (render the single SvdpEnv), "
                             f"got {render_mode!r}")
        template = SvdpEnv(direction=direction, trajectory=trajectory, start=start, sensor_noise=sensor_noise,
                           randomize=randomize, action_repeat=action_repeat, params=params, reward=reward,
                           substeps=substeps, conditions=conditions)
        self._template = template
        self.batch = Batch(n, template.direction, template.trajectory, template.random_reference,
                           template.base_params, template.randomization, template.sensor_config,
                           template.reward_config, template.action_repeat, template.plant.substeps,
                           getattr(template, "conditions", None))
        self.num_envs = n
        self.render_mode = None
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode,
                         "render_fps": template.metadata["render_fps"]}
        self.single_action_space = template.action_space
        self.single_observation_space = template.observation_space
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._ended = np.zeros(n, dtype=np.bool_)  # episode over: reset next (next-step) or by the user
        self._started = False

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        seeds = self._seeds(seed)
        mask = np.ones(n, dtype=np.bool_)
        if options is not None:
            if not isinstance(options, dict) or set(options) - {"reset_mask"}:
                raise ValueError(f"options must be None or a dict with only 'reset_mask' (the env takes no other "
                                 f"reset options), got {options!r}")
            if "reset_mask" in options:
                mask = options["reset_mask"]
                if not isinstance(mask, np.ndarray) or mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                    raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with a True entry, "
                                     f"got {mask!r}")
                if not self._started and not mask.all():
                    raise RuntimeError("the first reset must reset every env (reset_mask all True)")
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        indices = np.flatnonzero(mask)
        for i in indices.tolist():
            self.batch.reset_env(i, seeds[i])
        self.batch.observe(indices)
        self._ended[indices] = False
        self._started = True
        return self.batch.obs.copy(), self._reset_infos({}, mask)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() called before reset(): call reset() first")
        values = self._validate_actions(actions)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(f"step() called on ended episodes (envs {np.flatnonzero(self._ended).tolist()}) with "
                               f"autoreset disabled: reset them with options={{'reset_mask': ...}} first")
        batch = self.batch
        resetting = self._ended.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, np.bool_)
        active = ~resetting
        batch.step(active, values, self.num_threads)
        done = active & (batch.terminated | batch.truncated)
        infos = self._step_infos(active, done)
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done).tolist():
                final_obs[i] = batch.obs[i].copy()
            final_info = self._subset(infos, done)
            for key in ("termination_reason", "episode_metrics"):
                infos.pop(key, None)
                infos.pop(f"_{key}", None)
            rewards, terminated, truncated = batch.rewards.copy(), batch.terminated.copy(), batch.truncated.copy()
            self._reset_done(done, infos)
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info, _final_info=done.copy())
            return batch.obs.copy(), rewards, terminated, truncated, infos
        if resetting.any():
            self._reset_done(resetting, infos)
            batch.rewards[resetting] = 0.0
            batch.terminated[resetting] = False
            batch.truncated[resetting] = False
        self._ended = done
        return batch.obs.copy(), batch.rewards.copy(), batch.terminated.copy(), batch.truncated.copy(), infos

    # ------------------------------------------------------------------ per-env attributes
    def get_attr(self, name: str) -> tuple[Any, ...]:
        """One value per env of an ``SvdpEnv`` attribute (:data:`PER_ENV_ATTRIBUTES`, :data:`SHARED_ATTRIBUTES`)."""
        batch = self.batch
        if name == "params":
            return tuple(batch.params)
        if name == "trajectory":
            return tuple(batch.trajectories)
        if name == "servo_speed_limit_rad_s":
            return tuple(batch.episode_float[:, kn.F_SPEED_LIMIT].tolist())
        if name == "np_random":
            return tuple(batch.generator(i) for i in range(self.num_envs))
        if name == "np_random_seed":
            return tuple(batch.seeds)
        if name in SHARED_ATTRIBUTES:
            return (getattr(self._template, name),) * self.num_envs
        raise AttributeError(f"name must be one of {PER_ENV_ATTRIBUTES + SHARED_ATTRIBUTES}, got {name!r}")

    def episode_metrics(self, index: int) -> dict[str, float]:
        """The running ``episode_metrics`` of env ``index`` (what the info holds when its episode ends)."""
        _check_int("index", index, 0, self.num_envs - 1)
        return self.batch.episode_metrics(int(index))

    # ------------------------------------------------------------------ helpers
    def _seeds(self, seed: Any) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            if seed < 0:
                raise ValueError(f"seed must be None, an integer >= 0 or a list of {n} of them, got {seed!r}")
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (list, tuple)) and len(seed) == n:
            for s in seed:
                if s is not None and (isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0):
                    raise ValueError(f"seed must be None, an integer >= 0 or a list of {n} of them, got {seed!r}")
            return [None if s is None else int(s) for s in seed]
        raise ValueError(f"seed must be None, an integer >= 0 or a list of {n} of them, got {seed!r}")

    def _validate_actions(self, actions: Any) -> np.ndarray:
        shape = (self.num_envs, 2)
        if isinstance(actions, (str, bytes, dict)):
            raise ValueError(f"actions must be an array of shape {shape}, got {type(actions).__name__}")
        array = np.asarray(actions)
        if array.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {array.shape}")
        if array.dtype.kind not in "fiu":
            raise ValueError(f"actions must hold real numbers in [-1, 1] (dtype float or int), got dtype {array.dtype}")
        values = np.ascontiguousarray(array, dtype=np.float64)
        if not np.all(np.isfinite(values)):
            bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1)).tolist()
            raise ValueError(f"actions must be finite, got NaN or infinity for envs {bad}")
        return values

    def _state_infos(self) -> dict[str, np.ndarray]:
        """Every env's info values as they stand (one block per dtype, a row per key)."""
        batch = self.batch
        floats = np.empty((len(kn.FLOAT_INFO_KEYS), self.num_envs))
        ints = np.empty((len(kn.INT_INFO_KEYS), self.num_envs), dtype=np.int64)
        kn.fill_infos(batch.state, batch.episode, batch.refs, batch.step_out, batch.clipped, batch.reference_summary,
                      floats, ints)
        return {**dict(zip(kn.FLOAT_INFO_KEYS, floats)), **dict(zip(kn.INT_INFO_KEYS, ints))}

    def _reset_infos(self, infos: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
        """The reset info of the envs in ``mask`` (step keys at their neutral 0) into ``infos``."""
        fresh = self._state_infos()
        for key in _NEUTRAL_KEYS:
            fresh[key][mask] = 0
        for key, values in fresh.items():
            if key in infos:
                infos[key][mask] = values[mask]
                infos[f"_{key}"] |= mask
            else:
                infos[key] = np.where(mask, values, np.zeros((), values.dtype))
                infos[f"_{key}"] = mask.copy()
        return infos

    def _step_infos(self, active: np.ndarray, done: np.ndarray) -> dict[str, Any]:
        values = self._state_infos()
        masks = np.empty((len(values), self.num_envs), dtype=np.bool_)
        masks[:] = active
        if not active.all():
            for key, row in values.items():
                row[~active] = 0
        infos: dict[str, Any] = {}
        for key, mask in zip(values, masks):
            infos[key] = values[key]
            infos[f"_{key}"] = mask
        terminated = active & self.batch.terminated
        if terminated.any():
            reasons = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(terminated).tolist():
                reasons[i] = _REASONS[int(self.batch.reasons[i])]
            infos["termination_reason"] = reasons
            infos["_termination_reason"] = terminated
        if done.any():
            metrics: dict[str, Any] = {}
            for i in np.flatnonzero(done).tolist():
                for key, value in self.batch.episode_metrics(i).items():
                    if key not in metrics:
                        metrics[key] = np.zeros(self.num_envs, dtype=type(value))
                        metrics[f"_{key}"] = np.zeros(self.num_envs, dtype=np.bool_)
                    metrics[key][i] = value
                    metrics[f"_{key}"][i] = True
            infos["episode_metrics"] = metrics
            infos["_episode_metrics"] = done.copy()
        return infos

    def _reset_done(self, mask: np.ndarray, infos: dict[str, Any]) -> None:
        indices = np.flatnonzero(mask)
        for i in indices.tolist():
            self.batch.reset_env(i, None)
        self.batch.observe(indices)
        self._ended[indices] = False
        self._reset_infos(infos, mask)

    def _subset(self, infos: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
        """``infos`` restricted to the envs in ``mask`` (same-step mode's ``final_info``)."""
        out: dict[str, Any] = {}
        for key, value in infos.items():
            if key.startswith("_"):
                continue
            if isinstance(value, dict):
                out[key] = self._subset(value, mask & infos[f"_{key}"])
                out[f"_{key}"] = mask & infos[f"_{key}"]
            else:
                sub = mask & infos[f"_{key}"]
                out[key] = np.where(sub, value, None if value.dtype == object else np.zeros((), value.dtype))
                out[f"_{key}"] = sub
        return out
