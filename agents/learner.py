"""The SB3 learner of a run: the training envs (the zoo's wrappers, Monitor), the model, its logger and callbacks."""
from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger, TensorBoardOutputFormat
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from .config import ConfigError, algo_class, build_env_kwargs, eval_policy_kwargs, import_object
from .run_config import RunConfig


@dataclass(frozen=True)
class LinearSchedule:
    """The zoo's ``lin_<value>``: ``value * progress_remaining`` (1 at the start, 0 at the end)."""

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


def wrap(env: gym.Env, wrappers: Sequence[tuple[str, Mapping[str, Any]]]) -> gym.Env:
    """``env`` inside the zoo ``env_wrapper`` entries, innermost first (what the zoo does)."""
    for path, kwargs in wrappers:
        env = import_object(path, "env_wrapper")(env, **kwargs)
    return env


def make_training_env(config: RunConfig, rank: int) -> gym.Env:
    """Env number ``rank`` of the run's vector env: the variant, its wrappers, Monitor, seeded."""
    env = wrap(gym.make(config.env_id, **build_env_kwargs(config.env_kwargs)), config.env_wrapper)
    env = Monitor(env)
    env.reset(seed=config.seed + rank)
    env.action_space.seed(config.seed + rank)
    return env


def training_vec_env(config: RunConfig) -> VecEnv:
    """The run's ``config.n_envs`` training envs, env ``i`` seeded ``config.seed + i``: one batched env
    (:mod:`agents.batched`) under VecMonitor, or N single envs, each in Monitor, in a DummyVecEnv
    (``config.vec_env``); the same episodes either way."""
    if config.vec_env == "batched":
        from .batched import batched_training_env  # the batched env compiles its kernels on first use

        env: VecEnv = VecMonitor(batched_training_env(config.env_id, config.n_envs,
                                                      build_env_kwargs(config.env_kwargs), config.env_wrapper))
    else:
        env = DummyVecEnv([functools.partial(make_training_env, config, i) for i in range(config.n_envs)])
    env.seed(config.seed)
    return env


def checkpoint_callback(config: RunConfig, out: Path) -> CheckpointCallback:
    """A checkpoint every ``config.checkpoint_freq`` agent steps into ``out/checkpoints``."""
    return CheckpointCallback(max(config.checkpoint_freq // config.n_envs, 1), str(out / "checkpoints"),
                              name_prefix="model")


def constructor_kwargs(config: RunConfig, env) -> dict[str, Any]:
    """The SB3 constructor kwargs: zoo strings evaluated, schedules and action noise built."""
    kwargs = dict(config.hyperparams)
    kwargs.pop("policy", None)
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = eval_policy_kwargs(kwargs["policy_kwargs"])
    for key in ("learning_rate", "clip_range"):
        value = kwargs.get(key)
        if isinstance(value, str):
            if value.startswith("lin_"):
                kwargs[key] = LinearSchedule(float(value[4:]))
            else:
                try:
                    kwargs[key] = float(value)  # YAML reads "1e-3" (no dot) as a string
                except ValueError:
                    raise ConfigError(f"{key} must be a number or lin_<number>, got {value!r}") from None
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    noise = config.action_noise
    if noise:
        n = env.action_space.shape[0]
        sigma = noise["std"] * np.ones(n)
        cls = NormalActionNoise if noise["type"] == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = cls(np.zeros(n), sigma)
    return kwargs


def build_model(config: RunConfig, env, tensorboard_log: str | Path | None = None, verbose: int = 1) -> BaseAlgorithm:
    """The SB3 model of ``config.algo`` on ``env`` (CPU); ``verbose`` is SB3's (0: no device line)."""
    kwargs = constructor_kwargs(config, env)
    if tensorboard_log is not None:
        kwargs["tensorboard_log"] = str(tensorboard_log)
    try:
        return algo_class(config.algo)(config.hyperparams.get("policy", "MlpPolicy"), env, seed=config.seed,
                                       device="cpu", verbose=verbose, **kwargs)
    except TypeError as exc:
        raise ConfigError(f"bad hyperparameter for {config.algo}: {exc}") from None


def make_logger(out: Path, tensorboard: str | Path | None = None, run_name: str = "run", *,
                verbose: bool = False) -> Logger:
    """SB3 logger: ``progress.csv`` in ``out``, with ``verbose`` SB3's tables on stdout (``--verbose``:
    off by default, they bury the progress bar) and, with ``tensorboard``, event files in
    ``tensorboard/<run_name>`` (open with ``tensorboard --logdir tensorboard``)."""
    formats: list = [CSVOutputFormat(str(out / "progress.csv"))]
    if verbose:
        formats.append(HumanOutputFormat(sys.stdout))
    if tensorboard is not None:
        tb_dir = Path(tensorboard) / run_name
        tb_dir.mkdir(parents=True, exist_ok=True)
        formats.append(TensorBoardOutputFormat(str(tb_dir)))
    return Logger(str(out), formats)


def record_rollout(model: BaseAlgorithm) -> None:
    """Record SB3's ``time/*`` and, once an episode has ended, ``rollout/ep_rew_mean`` / ``ep_len_mean``
    for the next dump: SB3 itself records them only every ``log_interval`` episodes (SAC, TD3) or
    rollouts, which a short run may never reach."""
    elapsed = max((time.time_ns() - model.start_time) / 1e9, sys.float_info.epsilon)
    model.logger.record("time/fps", int((model.num_timesteps - model._num_timesteps_at_start) / elapsed))
    model.logger.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
    model.logger.record("time/total_timesteps", model.num_timesteps, exclude="tensorboard")
    episodes = list(model.ep_info_buffer or ())
    if episodes:
        model.logger.record("rollout/ep_rew_mean", float(np.mean([e["r"] for e in episodes])))
        model.logger.record("rollout/ep_len_mean", float(np.mean([e["l"] for e in episodes])))


def extra_callbacks(config: RunConfig) -> list[BaseCallback]:
    """The zoo ``callback`` entries, built with their kwargs."""
    out = []
    for path, kwargs in config.callbacks:
        try:
            out.append(import_object(path, "callback")(**kwargs))
        except TypeError as exc:
            raise ConfigError(f"callback {path}: {exc}") from None
    return out
