"""A training run's resolved configuration: the zoo entry and project.yaml overridden by the caller, checked.

:func:`resolve_config` is the one place that merges ``agents/hyperparams/<algo>.yaml``,
``project.yaml`` and the caller's overrides into a frozen :class:`RunConfig` (the run folder's
``config.yaml``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

from .config import (RESIDUAL_WRAPPER, SENSOR_MIX_WRAPPER, ZOO_KEYS, ConfigError, build_env_kwargs, check_baseline,
                     check_env, class_entries, direction_of, env_name, import_object, load_hyperparams,
                     load_project_settings, supports_batched)
from .residual import observation_indices, residual_scale_vector
from .validation_sample import validation_sample

OBSERVATION_WRAPPER = "agents.residual.ObservationSubset"
VEC_ENVS = ("batched", "dummy")
BATCHED_BY_DEFAULT = ("ppo", "a2c")
"""Algorithms that train on the batched env unless told otherwise (``--vec-env``)."""
REPLAYED_WRAPPERS = (RESIDUAL_WRAPPER, OBSERVATION_WRAPPER)
"""Wrappers :class:`agents.AgentPolicy` replays at evaluation (others may only reshape the reward)."""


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
    vec_env: str = "dummy"
    """The training envs: ``batched`` (one :class:`svdp_gym.vector.SvdpVectorEnv`, :mod:`agents.batched`)
    or ``dummy`` (N single envs in SB3's DummyVecEnv); the same episodes either way."""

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
        index = int(bool(wrappers) and wrappers[0][0] == SENSOR_MIX_WRAPPER)
        wrappers.insert(index, (RESIDUAL_WRAPPER, {"baseline": residual, "residual_scale": 0.1,
                                                   "action_repeat": int(env_kwargs.get("action_repeat", 1))}))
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
                   checkpoint_freq: int | None = None, hyperparams: dict[str, Any] | None = None,
                   vec_env: str | None = None) -> RunConfig:
    """The zoo entry of ``algo`` / ``env_id`` and ``project.yaml`` overridden by the given values, checked.

    ``hyperparams`` replace entries of the zoo entry (``--hyperparams``, the zoo's
    ``--hyperparams`` / ``-params``); ``residual`` "none" / "off" / "" switches off a residual
    the YAML sets; a one-element ``residual_scale`` is a single scale; ``vec_env`` None is
    :func:`default_vec_env`. Raises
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
        vec_env=vec_env if vec_env is not None else default_vec_env(algo, env_id, tuple(wrappers)),
    )
    for option, value in (("--timesteps", config.n_timesteps), ("--n-envs", config.n_envs),
                          ("--eval-freq", config.eval_freq)):
        if value < 1:
            raise ConfigError(f"{option} must be an integer >= 1, got {value}")
    if config.vec_env not in VEC_ENVS:
        raise ConfigError(f"--vec-env must be one of {', '.join(VEC_ENVS)}, got {config.vec_env!r}")
    if config.vec_env == "batched":
        reason = supports_batched(config.env_id, config.env_wrapper)
        if reason:
            raise ConfigError(f"--vec-env batched: {reason} (use --vec-env dummy)")
    check_wrappers(config)
    check_baseline(config.residual, direction)
    check_env(config.env_id, build_env_kwargs(config.env_kwargs))
    validation_sample(config)  # the sample exists for this id and these conditions
    return config


def default_vec_env(algo: str, env_id: str, wrappers: tuple[tuple[str, dict], ...]) -> str:
    """``batched`` for the on-policy algorithms (many envs per update) where the env id and the
    wrappers have a batched form, else ``dummy``."""
    return "batched" if algo in BATCHED_BY_DEFAULT and supports_batched(env_id, wrappers) is None else "dummy"


def check_wrappers(config: RunConfig) -> None:
    """The residual wrapper first (it needs the raw env; after the sensor mix, which remakes it),
    its kwargs and the observation keys valid."""
    for i, (path, kwargs) in enumerate(config.env_wrapper):
        import_object(path, "env_wrapper")
        if path == SENSOR_MIX_WRAPPER and i != 0:
            raise ConfigError(f"env_wrapper: {SENSOR_MIX_WRAPPER} must be the first (innermost) wrapper")
        if path == RESIDUAL_WRAPPER:
            if i != int(config.env_wrapper[0][0] == SENSOR_MIX_WRAPPER):
                raise ConfigError(f"env_wrapper: {RESIDUAL_WRAPPER} must be the first (innermost) wrapper, "
                                  f"or the second after {SENSOR_MIX_WRAPPER}")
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

