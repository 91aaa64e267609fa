"""Training runs: resolved configuration, env factory, model builder, periodic evaluation, run folder.

A run folder holds ``config.yaml`` (the resolved :class:`RunConfig`), ``command.txt``,
``seed.txt``, ``progress.csv`` (SB3 logger), ``evaluations.csv`` (:class:`PeriodicEvaluation`),
``checkpoints/``, ``model.zip`` + ``model.json`` (the metadata :func:`agents.load_agent`
needs), ``best_model.zip`` + ``best_model.json`` and ``evaluation.json``; :func:`run_job`
adds the comparison table of :func:`agents.compare.compare`.
"""
from __future__ import annotations

import csv
import functools
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

import baselines
from svdp_gym.evaluation import evaluate

from .compare import COMPARISON_OWN_KWARGS, compare
from .config import (ConfigError, SCRIPT_KEYS, algo_class, build_env_kwargs, check_baseline, check_env,
                     direction_of, env_name, evaluation_kwargs, load_hyperparams)
from .evaluation import summarise
from .residual import AgentPolicy, ResidualWrapper, residual_scale_vector
from .store import load_agent, plain, write_json

EVALUATION_SEED = 10_000
"""First reset seed of the periodic evaluation (apart from the final evaluation's seeds 0, 1, ...)."""


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run uses, resolved from the YAML and the command line (``config.yaml``)."""

    algo: str
    env_id: str
    env_kwargs: dict[str, Any]
    residual: str | None
    residual_scale: float | list[float]
    seed: int
    n_timesteps: int
    n_envs: int
    eval_freq: int
    eval_episodes: int
    checkpoint_freq: int
    action_noise: dict[str, Any] | None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """What goes to the SB3 algorithm's constructor."""

    @property
    def direction(self) -> str:
        return direction_of(self.env_id)

    @property
    def action_repeat(self) -> int:
        return int(self.env_kwargs.get("action_repeat", 1))

    @property
    def label(self) -> str:
        """Policy name of this run's agent in the tables."""
        residual = f" residual {self.residual}" if self.residual else ""
        return f"{self.algo}{residual} (this run, {self.n_timesteps} steps)"


def resolve_config(algo: str, env_id: str, cli_kwargs: dict[str, Any] | None = None, *, seed: int = 0,
                   residual: str | None = None, residual_scale: float | Sequence[float] | None = None,
                   n_timesteps: int | None = None, n_envs: int | None = None, eval_freq: int | None = None,
                   checkpoint_freq: int | None = None) -> RunConfig:
    """The YAML entry of ``algo`` / ``env_id`` overridden by the given values, checked.

    ``residual`` "none" / "off" / "" switches off a residual the YAML sets; a one-element
    ``residual_scale`` is a single scale. Raises :class:`ConfigError` on a bad env id, env
    kwarg, baseline, residual scale or budget.
    """
    direction = direction_of(env_id)
    hp = load_hyperparams(algo, env_id)
    env_kwargs = dict(hp.get("env_kwargs") or {})
    env_kwargs.update(cli_kwargs or {})
    base = hp.get("residual")
    if residual is not None:
        base = None if residual.lower() in ("none", "off", "") else residual
    scale = hp.get("residual_scale", 0.1)
    if residual_scale is not None:
        scale = residual_scale
        if isinstance(scale, (list, tuple)):
            scale = list(scale) if len(scale) > 1 else scale[0]
    config = RunConfig(
        algo=algo, env_id=env_id, env_kwargs=env_kwargs, residual=base,
        residual_scale=scale if base else 0.0, seed=seed,
        n_timesteps=int(n_timesteps if n_timesteps is not None else hp.get("n_timesteps", 50_000)),
        n_envs=int(n_envs if n_envs is not None else hp.get("n_envs", 1)),
        eval_freq=int(eval_freq if eval_freq is not None else hp.get("eval_freq", 10_000)),
        eval_episodes=int(hp.get("eval_episodes", 1)),
        checkpoint_freq=int(checkpoint_freq if checkpoint_freq is not None else hp.get("checkpoint_freq", 25_000)),
        action_noise=hp.get("action_noise"),
        hyperparams={k: v for k, v in hp.items() if k not in SCRIPT_KEYS},
    )
    if config.n_timesteps < 1 or config.n_envs < 1:
        raise ConfigError("--timesteps and --n-envs must be >= 1")
    check_baseline(config.residual, direction)
    check_env(config.env_id, build_env_kwargs(config.env_kwargs))
    if config.residual:
        try:
            residual_scale_vector(config.residual_scale)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    return config


def default_run_dir(config: RunConfig) -> Path:
    """``runs/<algo>_<envname>_<seed>_<timestamp>``."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config.algo}_{env_name(config.env_id)}_{config.seed}_{stamp}"


def make_training_env(config: RunConfig, rank: int) -> gym.Env:
    """Env number ``rank`` of the run's vector env: the variant, residual wrapper, Monitor, seeded."""
    kwargs = build_env_kwargs(config.env_kwargs)
    if config.residual:
        repeat = int(kwargs.pop("action_repeat", 1))  # the wrapper repeats, so the baseline runs every period
        env = ResidualWrapper(gym.make(config.env_id, **kwargs), config.residual, config.residual_scale, repeat)
    else:
        env = gym.make(config.env_id, **kwargs)
    env = Monitor(env)
    env.reset(seed=config.seed + rank)
    env.action_space.seed(config.seed + rank)
    return env


def build_model(config: RunConfig, env) -> BaseAlgorithm:
    """The SB3 model of ``config.algo`` on ``env`` (CPU), with the configured action noise."""
    kwargs = dict(config.hyperparams)
    policy = kwargs.pop("policy", "MlpPolicy")
    noise = config.action_noise
    if noise:
        n = env.action_space.shape[0]
        sigma = np.broadcast_to(np.asarray(noise.get("sigma", 0.1), dtype=float), (n,)).copy()
        kind = noise.get("type", "normal")
        if kind == "normal":
            kwargs["action_noise"] = NormalActionNoise(np.zeros(n), sigma)
        elif kind == "ornstein_uhlenbeck":
            kwargs["action_noise"] = OrnsteinUhlenbeckActionNoise(np.zeros(n), sigma)
        else:
            raise ConfigError(f"unknown action_noise type {kind!r} (normal, ornstein_uhlenbeck)")
    if isinstance(kwargs.get("learning_rate"), str):  # YAML reads "1e-3" (no dot) as a string
        kwargs["learning_rate"] = float(kwargs["learning_rate"])
    try:
        return algo_class(config.algo)(policy, env, seed=config.seed, device="cpu", verbose=1, **kwargs)
    except TypeError as exc:
        raise ConfigError(f"bad hyperparameter for {config.algo}: {exc}") from None


def limit_reference(config: RunConfig) -> tuple[float, float] | None:
    """(time above the limit, max excess) of the residual baseline on the run's evaluation variant."""
    if not config.residual:
        return None
    ref = evaluate(baselines.make(config.residual, config.direction), config.env_id,
                   evaluation_kwargs(config.env_kwargs), config.eval_episodes, seed=EVALUATION_SEED).mean()
    return ref.get("time_above_limit_s", 0.0), ref.get("max_limit_excess_bar", 0.0)


class PeriodicEvaluation(BaseCallback):
    """Like SB3's EvalCallback: every ``config.eval_freq`` agent steps (and at the end) evaluate
    the deterministic policy on the run's variant (1 ms env, default reward), append the env's
    episode metrics to ``evaluations.csv`` and keep ``best_model.zip``: the lowest rms velocity
    error among the evaluations that do not terminate and, for a residual agent, exceed the
    pressure limit no more than ``limit_ref`` (the baseline's figures, :func:`limit_reference`).
    """

    keys = ("rms_velocity_error_mm_s", "max_velocity_error_mm_s", "rms_position_error_mm",
            "max_position_error_mm", "time_above_limit_s", "max_limit_excess_bar", "hydraulic_energy_j",
            "valve_throttled_energy_j", "episode_return", "terminated")
    logged = keys[:6]
    """Keys also recorded in the SB3 logger as ``eval/<key>``."""

    def __init__(self, config: RunConfig, out: Path, limit_ref: tuple[float, float] | None = None) -> None:
        super().__init__()
        self.config = config
        self.out = Path(out)
        self.path = self.out / "evaluations.csv"
        self.limit_ref = limit_ref
        self.eval_kwargs = evaluation_kwargs(config.env_kwargs)
        self.best = math.inf
        self.last = 0
        self.t0 = time.time()
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerow(["timesteps", "wall_s", *self.keys, f"{self.keys[0]}_std"])

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.config.eval_freq:
            self.last = self.num_timesteps
            self.run()
        return True

    def _on_training_end(self) -> None:
        if self.last != self.num_timesteps:
            self.last = self.num_timesteps
            self.run()

    def run(self) -> dict[str, float]:
        """One evaluation now; returns the mean metrics."""
        c = self.config
        policy = AgentPolicy(self.model, c.action_repeat, c.residual, c.residual_scale, c.direction)
        result = evaluate(policy, c.env_id, self.eval_kwargs, c.eval_episodes, seed=EVALUATION_SEED)
        m, s = result.mean(), result.std()
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([self.num_timesteps, round(time.time() - self.t0, 1),
                                    *(m.get(k, math.nan) for k in self.keys), s.get(self.keys[0], math.nan)])
        for k in self.logged:
            self.logger.record(f"eval/{k}", m.get(k, math.nan))
        within_limit = self.limit_ref is None or (m["time_above_limit_s"] <= self.limit_ref[0] + 1e-9
                                                  and m["max_limit_excess_bar"] <= self.limit_ref[1] + 1e-6)
        if within_limit and m.get("terminated", 0) == 0 and m["rms_velocity_error_mm_s"] < self.best:
            self.best = m["rms_velocity_error_mm_s"]
            self.model.save(self.out / "best_model.zip")
        return m


def agent_metadata(config: RunConfig, label: str) -> dict[str, Any]:
    """``model.json``: what :func:`agents.load_agent` rebuilds the policy from, and the provenance."""
    return {
        "label": label,
        "algo": config.algo,
        "env_id": config.env_id,
        "direction": config.direction,
        "env_kwargs": plain(config.env_kwargs),
        "action_repeat": config.action_repeat,
        "residual": config.residual,
        "residual_scale": plain(config.residual_scale),
        "n_timesteps": config.n_timesteps,
        "seed": config.seed,
        "hyperparams": plain(config.hyperparams),
        "stable_baselines3": stable_baselines3.__version__,
    }


def write_run_files(config: RunConfig, out: Path, command: Sequence[str]) -> None:
    """``command.txt``, ``seed.txt`` and ``config.yaml`` in a new (or existing) run folder."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(shlex.join(command) + "\n")
    (out / "seed.txt").write_text(f"{config.seed}\n")
    with open(out / "config.yaml", "w") as f:
        yaml.safe_dump(plain(config), f, sort_keys=False)


def train(config: RunConfig, out: Path, *, progress_bar: bool = True,
          command: Sequence[str] | None = None) -> dict[str, Any]:
    """Train, save ``model.zip`` / ``model.json`` (and ``best_model.json``); returns the metadata."""
    write_run_files(config, out, command if command is not None else [sys.executable, *sys.argv])
    print(f"run dir: {out}\nconfig: {json.dumps(plain(config))}", flush=True)
    t0 = time.time()
    env = DummyVecEnv([functools.partial(make_training_env, config, i) for i in range(config.n_envs)])
    env.seed(config.seed)
    model = build_model(config, env)
    model.set_logger(configure(str(out), ["csv", "stdout"]))
    callbacks = [CheckpointCallback(max(config.checkpoint_freq // config.n_envs, 1), str(out / "checkpoints"),
                                    name_prefix="model"),
                 PeriodicEvaluation(config, out, limit_reference(config))]
    model.learn(config.n_timesteps, callback=CallbackList(callbacks), progress_bar=progress_bar)
    train_s = time.time() - t0
    model.save(out / "model.zip")
    meta = {**agent_metadata(config, config.label), "train_wall_s": round(train_s, 1)}
    write_json(out / "model.json", meta)
    if (out / "best_model.zip").exists():
        write_json(out / "best_model.json",
                   {**meta, "label": config.label.replace("this run", "this run, best periodic eval")})
    env.close()
    print(f"trained {config.n_timesteps} steps in {train_s:.0f} s; saved {out / 'model.zip'}", flush=True)
    return meta


def evaluate_run(config: RunConfig, out: Path, episodes: int = 1, seed: int = 0) -> dict[str, Any]:
    """Final evaluation of ``out/model.zip`` on the run's own variant: ``evaluation.json``, and
    ``model.json`` gains it under ``evaluation.nominal`` (or ``own_variant``)."""
    policy, meta = load_agent(out / "model.zip", name=config.label)
    eval_kwargs = evaluation_kwargs(config.env_kwargs)
    result = evaluate(policy, config.env_id, eval_kwargs, episodes, seed=seed)
    evaluation = {"env_id": config.env_id, "env_kwargs": plain(eval_kwargs), "seed": seed, **summarise(result)}
    meta["evaluation"] = {"nominal" if not eval_kwargs else "own_variant": evaluation}
    write_json(out / "model.json", meta)
    write_json(out / "evaluation.json", evaluation)
    return evaluation


def run_job(config: RunConfig, out: Path | None = None, *, episodes: int = 1, eval_seed: int = 0,
            compare_after: bool = True, own_direction_only: bool = False, progress_bar: bool = True,
            threads: int = 1, command: Sequence[str] | None = None) -> Path:
    """Train, evaluate and (unless ``compare_after`` is False) compare with the baselines; the run folder."""
    torch.set_num_threads(threads)
    out = Path(out) if out else default_run_dir(config)
    t0 = time.time()
    train(config, out, progress_bar=progress_bar, command=command)
    evaluate_run(config, out, episodes, eval_seed)
    if compare_after:
        variant = {k: v for k, v in evaluation_kwargs(config.env_kwargs).items() if k not in COMPARISON_OWN_KWARGS}
        compare(variant, episodes, eval_seed, out, plot_dir=out, extra_agents=[(out / "model.zip", config.label)],
                directions=[config.direction] if own_direction_only else None)
    print(f"total wall time {time.time() - t0:.0f} s; outputs in {out}")
    return out
