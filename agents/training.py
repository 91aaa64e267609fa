"""Training runs: resolved configuration, env factory, model builder, periodic evaluation, run folder.

A run folder holds ``config.yaml`` (the resolved :class:`RunConfig`), ``command.txt``,
``seed.txt``, ``progress.csv`` (SB3 logger), ``evaluations.csv`` (:class:`PeriodicEvaluation`
on a fixed sample of the validation suite), ``checkpoints/``, ``model.zip`` + ``model.json``
(the metadata :func:`agents.load_agent` needs), ``best_model.zip`` + ``best_model.json`` and
``evaluation.json``; :func:`run_job` adds the test-suite report (``benchmark.json``,
``benchmark.md``, ``benchmark.png``).

The protocol of :mod:`svdp_gym.protocol`: training draws its references and plant from the
training seeds, the periodic evaluation and the choice of ``best_model.zip`` use the
validation suite only, and the test suite is run once, on the selected model, for the report.
"""
from __future__ import annotations

import csv
import dataclasses
import fnmatch
import functools
import json
import math
import shlex
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, HumanOutputFormat, Logger, TensorBoardOutputFormat
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

import baselines  # noqa: F401  (imported before the benchmark's worker processes fork)
from svdp_gym import protocol as bm
from svdp_gym.protocol.rollout import evaluate

from .config import (RESIDUAL_WRAPPER, ZOO_KEYS, ConfigError, algo_class, build_env_kwargs, check_baseline,
                     check_env, class_entries, direction_of, env_name, eval_policy_kwargs, evaluation_kwargs,
                     import_object, load_hyperparams, load_project_settings)
from .evaluation import summarise
from .residual import AgentPolicy, observation_indices, residual_scale_vector
from .store import load_agent, plain, write_json

OBSERVATION_WRAPPER = "agents.residual.ObservationSubset"
REPLAYED_WRAPPERS = (RESIDUAL_WRAPPER, OBSERVATION_WRAPPER)
"""Wrappers :class:`agents.AgentPolicy` replays at evaluation (others may only reshape the reward)."""
BENCHMARK_RESOLVER = "agents.benchmark:resolve_policy"


@dataclass(frozen=True)
class LinearSchedule:
    """The zoo's ``lin_<value>``: ``value * progress_remaining`` (1 at the start, 0 at the end)."""

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial


@dataclass(frozen=True)
class RunConfig:
    """Everything a training run uses, resolved from the YAML files and the command line (``config.yaml``)."""

    algo: str
    env_id: str
    env_kwargs: dict[str, Any]
    """``gym.make`` kwargs (the YAML's ``env_kwargs`` updated by ``--env-kwargs``)."""
    env_wrapper: tuple[tuple[str, dict[str, Any]], ...]
    """The zoo's ``env_wrapper`` entries (class path, kwargs), innermost first."""
    seed: int
    n_timesteps: int
    n_envs: int
    eval_freq: int
    checkpoint_freq: int
    action_noise: dict[str, Any] | None
    """``{"type": "normal" | "ornstein-uhlenbeck", "std": s}`` (the zoo's noise_type / noise_std)."""
    hyperparams: dict[str, Any] = field(default_factory=dict)
    """What goes to the SB3 algorithm's constructor (``policy_kwargs`` as the zoo's string)."""
    callbacks: tuple[tuple[str, dict[str, Any]], ...] = ()
    validation: dict[str, Any] = field(default_factory=dict)
    """The periodic evaluation's sample of the validation suite: ``trajectories`` (names), ``seeds``."""
    test: dict[str, Any] = field(default_factory=dict)
    """The main job's test-suite report: ``seeds`` per stochastic case, ``workers``."""

    def _wrapper(self, path: str) -> dict[str, Any] | None:
        return next((kwargs for p, kwargs in self.env_wrapper if p == path), None)

    @property
    def direction(self) -> str:
        return direction_of(self.env_id)

    @property
    def residual(self) -> str | None:
        """The residual baseline (None: plain RL)."""
        w = self._wrapper(RESIDUAL_WRAPPER)
        return None if w is None else w["baseline"]

    @property
    def residual_scale(self) -> float | list[float]:
        w = self._wrapper(RESIDUAL_WRAPPER)
        return 0.0 if w is None else w.get("residual_scale", 0.1)

    @property
    def action_repeat(self) -> int:
        """The agent's decision period in 1 ms control periods."""
        w = self._wrapper(RESIDUAL_WRAPPER)
        return int(w.get("action_repeat", 1) if w is not None else self.env_kwargs.get("action_repeat", 1))

    @property
    def observation_keys(self) -> list[str] | None:
        w = self._wrapper(OBSERVATION_WRAPPER)
        return None if w is None else list(w["keys"])

    @property
    def label(self) -> str:
        """Policy name of this run's agent in the tables."""
        residual = f" residual {self.residual}" if self.residual else ""
        return f"{self.algo}{residual} (this run, {self.n_timesteps} steps)"


def _apply_residual(wrappers: list[tuple[str, dict]], env_kwargs: dict[str, Any], residual: str | None,
                    residual_scale: Any) -> None:
    """``--residual`` / ``--residual-scale`` on the wrapper list, in place; the action repeat moves
    between the env (plain RL) and the residual wrapper (which repeats itself). ``none`` also
    drops the observation subset (plain RL needs the measured signals)."""
    index = next((i for i, (p, _) in enumerate(wrappers) if p == RESIDUAL_WRAPPER), None)
    removing = residual is not None and residual.lower() in ("none", "off", "")
    if residual_scale is not None and (removing or (index is None and residual is None)):
        raise ConfigError("residual_scale needs a residual baseline (--residual conservative, "
                          "high_performance or blended); this configuration has none")
    if removing:
        if index is not None:  # plain RL: on the whole observation, at the wrapper's decision period
            _, kwargs = wrappers.pop(index)
            wrappers[:] = [(p, k) for p, k in wrappers if p != OBSERVATION_WRAPPER]
            if int(kwargs.get("action_repeat", 1)) != 1:
                env_kwargs.setdefault("action_repeat", int(kwargs["action_repeat"]))
        return
    if residual is not None and index is None:
        wrappers.insert(0, (RESIDUAL_WRAPPER, {"baseline": residual, "residual_scale": 0.1,
                                               "action_repeat": int(env_kwargs.get("action_repeat", 1))}))
        index = 0
    if index is None:
        return
    kwargs = wrappers[index][1]
    if residual is not None:
        kwargs["baseline"] = residual
    if residual_scale is not None:
        kwargs["residual_scale"] = residual_scale
    if "action_repeat" in env_kwargs:  # the wrapper repeats (the baseline must run every 1 ms)
        kwargs["action_repeat"] = int(env_kwargs.pop("action_repeat"))


def resolve_config(algo: str, env_id: str, cli_kwargs: dict[str, Any] | None = None, *, seed: int = 0,
                   residual: str | None = None, residual_scale: float | Sequence[float] | None = None,
                   n_timesteps: int | None = None, n_envs: int | None = None, eval_freq: int | None = None,
                   checkpoint_freq: int | None = None, hyperparams: dict[str, Any] | None = None) -> RunConfig:
    """The zoo entry of ``algo`` / ``env_id`` and ``project.yaml`` overridden by the given values, checked.

    ``hyperparams`` replace entries of the zoo entry (``--hyperparams``, the zoo's
    ``--hyperparams`` / ``-params``); ``residual`` "none" / "off" / "" switches off a residual
    the YAML sets; a one-element ``residual_scale`` is a single scale. Raises
    :class:`ConfigError` on a bad env id, env kwarg, wrapper, baseline, residual scale or budget.
    """
    direction = direction_of(env_id)
    hp = {**load_hyperparams(algo, env_id), **(hyperparams or {})}
    project = load_project_settings(env_id)
    env_kwargs = dict(hp.get("env_kwargs") or {})
    env_kwargs.update(cli_kwargs or {})
    wrappers = class_entries(hp.get("env_wrapper"), "env_wrapper")
    if isinstance(residual_scale, (list, tuple)):
        residual_scale = list(residual_scale) if len(residual_scale) > 1 else residual_scale[0]
    _apply_residual(wrappers, env_kwargs, residual, residual_scale)
    noise = None
    if hp.get("noise_type"):
        noise = {"type": str(hp["noise_type"]).strip(), "std": float(hp.get("noise_std", 0.1))}
        if noise["type"] not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(f"unknown noise_type {noise['type']!r} (normal, ornstein-uhlenbeck)")
    budget = int(n_timesteps if n_timesteps is not None else hp.get("n_timesteps", 50_000))
    if eval_freq is None:
        eval_freq = project.get("eval_freq") or max(budget // int(project.get("n_evaluations", 4)), 1)
    config = RunConfig(
        algo=algo, env_id=env_id, env_kwargs=env_kwargs, env_wrapper=tuple(wrappers), seed=seed,
        n_timesteps=budget, n_envs=int(n_envs if n_envs is not None else hp.get("n_envs", 1)),
        eval_freq=int(eval_freq),
        checkpoint_freq=int(checkpoint_freq if checkpoint_freq is not None else project.get("checkpoint_freq", 25_000)),
        action_noise=noise,
        hyperparams={k: v for k, v in hp.items() if k not in ZOO_KEYS},
        callbacks=tuple(class_entries(hp.get("callback"), "callback")),
        validation=dict(project.get("validation") or {}), test=dict(project.get("test") or {}),
    )
    if config.n_timesteps < 1 or config.n_envs < 1 or config.eval_freq < 1:
        raise ConfigError("--timesteps, --n-envs and --eval-freq must be >= 1")
    check_wrappers(config)
    check_baseline(config.residual, direction)
    check_env(config.env_id, build_env_kwargs(config.env_kwargs))
    validation_sample(config)  # the sample exists for this id and these conditions
    return config


def check_wrappers(config: RunConfig) -> None:
    """The residual wrapper first (it needs the raw env), its kwargs and the observation keys valid."""
    for i, (path, kwargs) in enumerate(config.env_wrapper):
        import_object(path, "env_wrapper")
        if path == RESIDUAL_WRAPPER:
            if i != 0:
                raise ConfigError(f"env_wrapper: {RESIDUAL_WRAPPER} must be the first (innermost) wrapper")
            if set(kwargs) - {"baseline", "residual_scale", "action_repeat"} or "baseline" not in kwargs:
                raise ConfigError(f"env_wrapper: {RESIDUAL_WRAPPER} takes baseline, residual_scale, action_repeat; "
                                  f"got {kwargs}")
            if int(config.env_kwargs.get("action_repeat", 1)) != 1:
                raise ConfigError("with the residual wrapper the action repeat is the wrapper's action_repeat, "
                                  "not an env kwarg")
            try:
                residual_scale_vector(kwargs.get("residual_scale", 0.1))
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            repeat = kwargs.get("action_repeat", 1)
            if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
                raise ConfigError(f"action_repeat must be an integer >= 1, got {repeat!r}")
        if path == OBSERVATION_WRAPPER:
            try:
                observation_indices(kwargs.get("keys"))
            except ValueError as exc:
                raise ConfigError(f"env_wrapper {OBSERVATION_WRAPPER}: {exc}") from None


def default_run_dir(config: RunConfig) -> Path:
    """``runs/<algo>_<envname>_<seed>_<timestamp>``."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config.algo}_{env_name(config.env_id)}_{config.seed}_{stamp}"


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


def build_model(config: RunConfig, env, tensorboard_log: str | Path | None = None) -> BaseAlgorithm:
    """The SB3 model of ``config.algo`` on ``env`` (CPU)."""
    kwargs = constructor_kwargs(config, env)
    if tensorboard_log is not None:
        kwargs["tensorboard_log"] = str(tensorboard_log)
    try:
        return algo_class(config.algo)(config.hyperparams.get("policy", "MlpPolicy"), env, seed=config.seed,
                                       device="cpu", verbose=1, **kwargs)
    except TypeError as exc:
        raise ConfigError(f"bad hyperparameter for {config.algo}: {exc}") from None


# ----------------------------------------------------------------------------- validation sample


def run_condition(env_kwargs: Mapping[str, Any]) -> str:
    """The benchmark condition of a run's env kwargs: nominal, sensor_noise, randomize or both."""
    noise = bool(env_kwargs.get("sensor_noise"))
    randomize = bool(env_kwargs.get("randomize"))
    return {(False, False): "nominal", (True, False): "sensor_noise", (False, True): "randomize",
            (True, True): "both"}[(noise, randomize)]


def validation_sample(config: RunConfig) -> bm.Suite:
    """The periodic evaluation's fixed sample of the validation suite: the run's env id, the
    trajectories named in ``project.yaml`` (``validation.trajectories``) under the run's
    condition (the suite runs its non-thesis trajectories nominal and ``both`` only: a noisy
    or randomised run gets their ``both`` case), ``validation.seeds`` seeds per stochastic case."""
    settings = config.validation
    seeds = int(settings.get("seeds", 1))
    names = list(settings.get("trajectories") or [])
    try:
        suite = bm.get_suite("validation", seeds)
    except ValueError as exc:
        raise ConfigError(f"project.yaml validation.seeds: {exc}") from None
    mine = [c for c in suite.cases if c.env_id == config.env_id]
    available = sorted({c.name.split("/")[1] for c in mine})
    unknown = [n for n in names if n not in available]
    if not names or unknown:
        raise ConfigError(f"project.yaml validation.trajectories for {config.env_id} must name some of "
                          f"{', '.join(available)}; got {names}")
    condition = run_condition(config.env_kwargs)
    cases = []
    for name in names:
        of_name = {c.condition: c for c in mine if c.name.split("/")[1] == name}
        case = of_name.get(condition) or of_name["nominal" if condition == "nominal" else "both"]
        cases.append(case)
    return dataclasses.replace(suite, cases=tuple(cases))


def sample_episodes(policy: Any, sample: bm.Suite) -> dict[str, list[dict[str, float]]]:
    """Per case of ``sample``, the episode metrics of ``policy`` (run in this process)."""
    report = bm.run_suite({"policy": "policy"}, sample, workers=1, progress=False,
                          resolver=lambda spec, direction: policy, n_resamples=1)
    return {name: [{k: v for k, v in e.items() if k != "seed"} for e in data["episodes"]]
            for name, data in report["policies"]["policy"]["cases"].items()}


def summarise_sample(episodes: Mapping[str, list[dict[str, float]]],
                     reference: Mapping[str, list[dict[str, float]]] | None = None) -> dict[str, float]:
    """Means over every episode of the sample, the geometric mean over cases of the case-mean rms
    velocity error and, given the reference's episodes, its ratio to the reference's (the
    benchmark aggregate restricted to the sample)."""
    every = [e for eps in episodes.values() for e in eps]
    out = {k: float(np.mean([e[k] for e in every])) for k in every[0]}
    out["max_limit_excess_bar"] = float(max(e["max_limit_excess_bar"] for e in every))
    key = "rms_velocity_error_mm_s"
    case_means = {c: float(np.mean([e[key] for e in eps])) for c, eps in episodes.items()}
    out["rms_velocity_error_geomean_mm_s"] = float(np.exp(np.mean(np.log(list(case_means.values())))))
    if reference is not None:
        logs = [math.log(case_means[c] / np.mean([e[key] for e in reference[c]])) for c in case_means]
        out["rms_velocity_error_ratio"] = float(math.exp(np.mean(logs)))
    for c, value in case_means.items():
        out[f"rms_velocity_error_mm_s:{c}"] = value
    return out


def limit_reference(config: RunConfig) -> tuple[float, float] | None:
    """(mean time above the limit, max excess) of the residual baseline on the validation sample."""
    if not config.residual:
        return None
    m = summarise_sample(sample_episodes(baselines.make(config.residual, config.direction), validation_sample(config)))
    return m["time_above_limit_s"], m["max_limit_excess_bar"]


class PeriodicEvaluation(BaseCallback):
    """Like SB3's EvalCallback, on the validation suite: every ``config.eval_freq`` agent steps
    (and at the end) run the deterministic policy on :func:`validation_sample` (1 ms env, default
    reward), append the metrics to ``evaluations.csv``, record them in the SB3 logger as
    ``eval/<key>`` (CSV, stdout and, with ``--tensorboard``, TensorBoard) and keep
    ``best_model.zip``: the lowest geometric-mean rms velocity error among the evaluations
    without a termination that, for a residual agent, exceed the pressure limit no more than
    ``limit_ref`` (the residual baseline's figures on the same sample, :func:`limit_reference`).

    ``reference``: the conservative baseline's episodes on the sample (computed at the first
    evaluation when not given), for the ratio column.
    """

    keys = ("rms_velocity_error_mm_s", "rms_position_error_mm", "time_above_limit_s", "max_limit_excess_bar",
            "hydraulic_energy_j", "valve_throttled_energy_j", "terminated")
    logged = ("rms_velocity_error_ratio", "rms_velocity_error_geomean_mm_s", "rms_velocity_error_mm_s",
              "rms_position_error_mm", "time_above_limit_s", "max_limit_excess_bar", "terminated")
    """Keys also recorded in the SB3 logger as ``eval/<key>``."""

    def __init__(self, config: RunConfig, out: Path, limit_ref: tuple[float, float] | None = None, *,
                 reference: Mapping[str, list[dict[str, float]]] | None = None, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.config = config
        self.out = Path(out)
        self.path = self.out / "evaluations.csv"
        self.limit_ref = limit_ref
        self.sample = validation_sample(config)
        self.reference = reference
        self.best = math.inf
        self.last = 0
        self.t0 = time.time()
        self.case_names = [c.name for c in self.sample.cases]
        self.columns = ["timesteps", "wall_s", "rms_velocity_error_ratio", "rms_velocity_error_geomean_mm_s",
                        *self.keys, *(f"rms_velocity_error_mm_s:{c}" for c in self.case_names), "best"]
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerow(self.columns)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.config.eval_freq:
            self.last = self.num_timesteps
            self.run()
        return True

    def _on_training_end(self) -> None:
        if self.last != self.num_timesteps:
            self.last = self.num_timesteps
            self.run()

    def policy(self) -> AgentPolicy:
        c = self.config
        return AgentPolicy(self.model, c.action_repeat, c.residual, c.residual_scale, c.direction,
                           observation_keys=c.observation_keys)

    def run(self) -> dict[str, float]:
        """One evaluation now; returns the metrics (means over the sample's episodes, ratio, geomean)."""
        t0 = time.time()
        if self.reference is None:
            self.reference = sample_episodes(baselines.make(bm.REFERENCE_POLICY, self.config.direction), self.sample)
        m = summarise_sample(sample_episodes(self.policy(), self.sample), self.reference)
        within_limit = self.limit_ref is None or (m["time_above_limit_s"] <= self.limit_ref[0] + 1e-9
                                                  and m["max_limit_excess_bar"] <= self.limit_ref[1] + 1e-6)
        best = within_limit and m["terminated"] == 0 and m["rms_velocity_error_geomean_mm_s"] < self.best
        if best:
            self.best = m["rms_velocity_error_geomean_mm_s"]
            self.model.save(self.out / "best_model.zip")
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([self.num_timesteps, round(time.time() - self.t0, 1),
                                    *(m.get(k, math.nan) for k in self.columns[2:-1]), int(best)])
        for k in self.logged:
            self.logger.record(f"eval/{k}", m.get(k, math.nan))
        self.logger.record("eval/wall_s", round(time.time() - t0, 1))
        self.logger.dump(self.num_timesteps)
        if self.verbose:
            print(f"validation sample at {self.num_timesteps} steps: rms v err / conservative "
                  f"{m['rms_velocity_error_ratio']:.3f} (geo. mean {m['rms_velocity_error_geomean_mm_s']:.2f} mm/s, "
                  f"{len(self.case_names)} cases){' new best' if best else ''} ({time.time() - t0:.0f} s)", flush=True)
        return m


# ----------------------------------------------------------------------------- run folder


def agent_metadata(config: RunConfig, label: str) -> dict[str, Any]:
    """``model.json``: what :func:`agents.load_agent` rebuilds the policy from, and the provenance."""
    return {
        "label": label,
        "algo": config.algo,
        "env_id": config.env_id,
        "direction": config.direction,
        "env_kwargs": plain(config.env_kwargs),
        "env_wrapper": plain([[p, k] for p, k in config.env_wrapper]),
        "action_repeat": config.action_repeat,
        "residual": config.residual,
        "residual_scale": plain(config.residual_scale),
        "observation_keys": config.observation_keys,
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


def make_logger(out: Path, tensorboard: str | Path | None = None, run_name: str = "run") -> Logger:
    """SB3 logger: ``progress.csv`` in ``out``, stdout and, with ``tensorboard``, event files in
    ``tensorboard/<run_name>`` (open with ``tensorboard --logdir tensorboard``)."""
    formats = [CSVOutputFormat(str(out / "progress.csv")), HumanOutputFormat(sys.stdout)]
    if tensorboard is not None:
        tb_dir = Path(tensorboard) / run_name
        tb_dir.mkdir(parents=True, exist_ok=True)
        formats.append(TensorBoardOutputFormat(str(tb_dir)))
    return Logger(str(out), formats)


def extra_callbacks(config: RunConfig) -> list[BaseCallback]:
    """The zoo ``callback`` entries, built with their kwargs."""
    out = []
    for path, kwargs in config.callbacks:
        try:
            out.append(import_object(path, "callback")(**kwargs))
        except TypeError as exc:
            raise ConfigError(f"callback {path}: {exc}") from None
    return out


def train(config: RunConfig, out: Path, *, progress_bar: bool = True, command: Sequence[str] | None = None,
          tensorboard: str | Path | None = None) -> dict[str, Any]:
    """Train, save ``model.zip`` / ``model.json`` (and ``best_model.json``); returns the metadata."""
    write_run_files(config, out, command if command is not None else [sys.executable, *sys.argv])
    print(f"run dir: {out}\nconfig: {json.dumps(plain(config))}", flush=True)
    t0 = time.time()
    env = DummyVecEnv([functools.partial(make_training_env, config, i) for i in range(config.n_envs)])
    env.seed(config.seed)
    model = build_model(config, env, tensorboard)
    model.set_logger(make_logger(out, tensorboard, out.name))
    sample = validation_sample(config)
    print(f"validation sample ({len(sample.cases)} cases, {sample.episodes()} episodes per evaluation, every "
          f"{config.eval_freq} agent steps): {', '.join(c.name for c in sample.cases)}", flush=True)
    reference = sample_episodes(baselines.make(bm.REFERENCE_POLICY, config.direction), sample)
    limit_ref = None
    if config.residual:
        ref = reference if config.residual == bm.REFERENCE_POLICY else sample_episodes(
            baselines.make(config.residual, config.direction), sample)
        m = summarise_sample(ref)
        limit_ref = (m["time_above_limit_s"], m["max_limit_excess_bar"])
    callbacks = [CheckpointCallback(max(config.checkpoint_freq // config.n_envs, 1), str(out / "checkpoints"),
                                    name_prefix="model"),
                 PeriodicEvaluation(config, out, limit_ref, reference=reference), *extra_callbacks(config)]
    model.learn(config.n_timesteps, callback=CallbackList(callbacks), progress_bar=progress_bar)
    train_s = time.time() - t0
    model.save(out / "model.zip")
    model.logger.close()
    meta = {**agent_metadata(config, config.label), "train_wall_s": round(train_s, 1)}
    write_json(out / "model.json", meta)
    if (out / "best_model.zip").exists():
        write_json(out / "best_model.json",
                   {**meta, "label": config.label.replace("this run", "this run, best on validation")})
    env.close()
    print(f"trained {config.n_timesteps} steps in {train_s:.0f} s; saved {out / 'model.zip'}", flush=True)
    return meta


def evaluate_run(config: RunConfig, out: Path, episodes: int = 1, seed: int = 0) -> dict[str, Any]:
    """Final evaluation of ``out/model.zip`` on the run's own variant (its env kwargs without the
    training-only ones): ``evaluation.json``, and ``model.json`` gains it under
    ``evaluation.nominal`` (or ``own_variant``)."""
    policy, meta = load_agent(out / "model.zip", name=config.label)
    eval_kwargs = evaluation_kwargs(config.env_kwargs)
    result = evaluate(policy, config.env_id, build_env_kwargs(eval_kwargs), episodes, seed=seed)
    evaluation = {"env_id": config.env_id, "env_kwargs": plain(eval_kwargs), "seed": seed, **summarise(result)}
    meta["evaluation"] = {"nominal" if not eval_kwargs else "own_variant": evaluation}
    write_json(out / "model.json", meta)
    write_json(out / "evaluation.json", evaluation)
    return evaluation


# ----------------------------------------------------------------------------- test-suite report


def baselines_of(direction: str) -> list[str]:
    """The baselines of a direction's report: conservative, high performance and, on "full", the blend."""
    return ["conservative", "high_performance"] + (["blended"] if direction == "full" else [])


def report_subset(config: RunConfig, seeds: int | None = None, case_globs: Sequence[str] | None = None) -> bm.Suite:
    """The main job's fixed subset of the test suite: the run's env id (an agent applies to its own
    id only), ``seeds`` (default ``project.yaml`` test.seeds) per stochastic case, optionally only
    the cases matching ``case_globs``. Fixed before training; nothing is selected on it."""
    n = int(seeds if seeds is not None else config.test.get("seeds", bm.DEFAULT_EPISODES))
    try:
        suite = bm.get_suite("test", n)
    except ValueError as exc:
        raise ConfigError(f"test-suite seeds: {exc}") from None
    cases = [c for c in suite.cases if c.env_id == config.env_id
             and (not case_globs or any(fnmatch.fnmatch(c.name, g) for g in case_globs))]
    if not cases:
        raise ConfigError(f"no test-suite case of {config.env_id} matches {list(case_globs or [])}")
    return dataclasses.replace(suite, cases=tuple(cases))


def subset_description(subset: bm.Suite, n_seeds: int) -> str:
    full = bm.get_suite("test", bm.DEFAULT_EPISODES)
    direction = subset.cases[0].direction
    all_cases = [c for c in full.cases if c.direction == direction]
    cases = "all" if len(subset.cases) == len(all_cases) else f"{len(subset.cases)} of the {len(all_cases)}"
    seeds = "" if n_seeds == bm.DEFAULT_EPISODES else f", {n_seeds} of the {bm.DEFAULT_EPISODES} seeds per stochastic case"
    return f"{cases} {direction} cases{seeds}"


def _per_seed(report: Mapping, name: str, case: str) -> list[float]:
    return [e["rms_velocity_error_mm_s"] for e in report["policies"][name]["cases"][case]["episodes"]]


def verdict(report: Mapping, agent: str, description: str) -> tuple[str, dict[str, Any]]:
    """The one-line verdict (agent vs each baseline: geometric-mean ratio with its bootstrap
    interval, cases won, whether its figures differ from every baseline's) and its figures."""
    policies = report["policies"]
    cases = [c for c, d in policies[agent]["cases"].items() if d["metrics"] is not None]
    figures: dict[str, Any] = {"subset": description, "cases": len(cases), "vs": {}}
    parts = []
    for name in policies:
        if name == agent:
            continue
        mine = [c for c in cases if policies[name]["cases"][c]["metrics"] is not None]
        ratio = bm.ratio_geomean([(_per_seed(report, agent, c), _per_seed(report, name, c)) for c in mine])
        wins = sum(np.mean(_per_seed(report, agent, c)) < np.mean(_per_seed(report, name, c)) for c in mine)
        same = all(np.allclose(_per_seed(report, agent, c), _per_seed(report, name, c), rtol=1e-9, atol=1e-12)
                   for c in mine)
        figures["vs"][name] = {"ratio": ratio, "cases_better": int(wins), "cases": len(mine), "identical": same}
        parts.append(f"vs {name} {ratio['mean']:.2f} [{ratio['ci95'][0]:.2f}, {ratio['ci95'][1]:.2f}]")
    wins_cons = figures["vs"].get(bm.REFERENCE_POLICY, {})
    copies = [n for n, f in figures["vs"].items() if f["identical"]]
    line = (f"agent {', '.join(parts)} on the test suite ({description}; geometric mean of the rms velocity "
            f"error ratio, 95 % bootstrap interval); better than {bm.REFERENCE_POLICY} in "
            f"{wins_cons.get('cases_better', 0)} of {wins_cons.get('cases', 0)} cases; "
            + (f"IDENTICAL to {', '.join(copies)}" if copies else "its figures differ from every baseline's"))
    return line, figures


def report_on_test_suite(config: RunConfig, out: Path, model_zip: Path, *, seeds: int | None = None,
                         case_globs: Sequence[str] | None = None, workers: int | None = None,
                         progress: bool = True) -> dict[str, Any]:
    """Run the agent at ``model_zip`` and the direction's baselines on :func:`report_subset` (process
    pool), write ``benchmark.json`` / ``.md`` / ``.png`` in ``out``, print the table and the verdict."""
    n_seeds = int(seeds if seeds is not None else config.test.get("seeds", bm.DEFAULT_EPISODES))
    subset = report_subset(config, n_seeds, case_globs)
    description = subset_description(subset, n_seeds)
    n_workers = int(workers if workers is not None else config.test.get("workers", 2))
    specs = {name: name for name in baselines_of(config.direction)}
    specs["agent"] = str(model_zip)
    print(f"test suite ({description}): {subset.episodes()} episodes per policy, {len(specs)} policies, "
          f"{n_workers} workers", flush=True)
    t0 = time.time()
    report = bm.run_suite(specs, subset, workers=n_workers, progress=progress, resolver=BENCHMARK_RESOLVER)
    line, figures = verdict(report, "agent", description)
    report["verdict"] = {"line": line, **figures, "model": str(model_zip), "wall_s": round(time.time() - t0, 1)}
    bm.write_report(report, out)
    print("\n" + bm.markdown(report), flush=True)
    print(line, flush=True)
    return report


def run_job(config: RunConfig, out: Path | None = None, *, episodes: int = 1, eval_seed: int = 0,
            compare_after: bool = True, progress_bar: bool = True, threads: int = 1,
            command: Sequence[str] | None = None, tensorboard: str | Path | None = None,
            test_seeds: int | None = None, test_cases: Sequence[str] | None = None,
            workers: int | None = None) -> Path:
    """Train, evaluate on the run's own variant and (unless ``compare_after`` is False) report the
    selected model (``best_model.zip``, else ``model.zip``) on the test subset; the run folder."""
    torch.set_num_threads(threads)
    out = Path(out) if out else default_run_dir(config)
    t0 = time.time()
    train(config, out, progress_bar=progress_bar, command=command, tensorboard=tensorboard)
    evaluate_run(config, out, episodes, eval_seed)
    if compare_after:
        selected = out / "best_model.zip" if (out / "best_model.zip").exists() else out / "model.zip"
        report_on_test_suite(config, out, selected, seeds=test_seeds, case_globs=test_cases, workers=workers,
                             progress=progress_bar)
    print(f"total wall time {time.time() - t0:.0f} s; outputs in {out}", flush=True)
    return out


__all__ = ["LinearSchedule", "PeriodicEvaluation", "RunConfig", "agent_metadata", "build_model", "evaluate_run",
           "limit_reference", "make_training_env", "report_on_test_suite", "resolve_config", "run_job", "train",
           "validation_sample", "verdict", "write_run_files"]

