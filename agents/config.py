"""What a user configures: algorithm, hyperparameters, env id, env kwargs, baseline name.

Every check here raises :class:`ConfigError` with a message that names the bad value, so the
command line (``agents.cli``) can report it in one line.

Hyperparameters (``agents/hyperparams/<algo>.yaml``)
----------------------------------------------------

Each YAML file holds a ``default`` entry and optional per-env-id entries (rl-baselines3-zoo
style). An id entry is merged over ``default`` (mappings such as ``env_kwargs`` or
``policy_kwargs`` are merged key by key). Keys understood by the training script, all others
go to the SB3 algorithm's constructor:

- ``n_timesteps``: training budget in agent steps (``--timesteps`` overrides).
- ``n_envs``: parallel envs (``DummyVecEnv``; ``--n-envs`` overrides).
- ``env_kwargs``: keyword arguments of ``gym.make`` (``--env-kwargs`` entries override).
  ``reward`` / ``sensor_noise`` / ``randomize`` / ``params`` may be mappings: they become
  ``RewardConfig`` / ``SensorConfig`` / ``RandomizationRanges`` / ``SvdpParameters``.
- ``residual``: a baseline name (``baselines.available()``) or null; ``residual_scale``:
  one number or one per action dimension (see ``agents.residual``).
- ``action_noise``: ``{type: normal|ornstein_uhlenbeck, sigma: s}`` (off-policy algorithms).
- ``eval_freq`` / ``eval_episodes``: periodic evaluation (agent steps, summed over envs).
- ``checkpoint_freq``: CheckpointCallback period (agent steps, summed over envs).
"""
from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from svdp_gym.constants import ENV_IDS

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGOS = ("sac", "td3", "ppo")
SCRIPT_KEYS = ("n_timesteps", "n_envs", "env_kwargs", "residual", "residual_scale", "action_noise",
               "eval_freq", "eval_episodes", "checkpoint_freq")
ENV_ID_OF = {direction: env_id for env_id, direction in ENV_IDS.items()}
"""Motion direction -> registered env id (the inverse of ``svdp_gym.constants.ENV_IDS``)."""
DEFAULT_ALGO = "td3"
DEFAULT_ENV = ENV_ID_OF["positive"]
TRAINING_ONLY_KWARGS = ("reward", "action_repeat")
"""Env kwargs that shape training only: evaluation always runs the env at 1 ms with the
default reward (the agent's action repeat is replayed by :class:`agents.AgentPolicy`)."""


class ConfigError(ValueError):
    """A user error in the configuration or the command line (reported without a traceback)."""


def algo_class(algo: str):
    import stable_baselines3 as sb3

    classes = {"sac": sb3.SAC, "td3": sb3.TD3, "ppo": sb3.PPO, "a2c": sb3.A2C, "ddpg": sb3.DDPG}
    if algo not in classes:
        raise ConfigError(f"unknown algorithm {algo!r}: choose one of {', '.join(sorted(classes))}")
    return classes[algo]


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in (over or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_hyperparams(algo: str, env_id: str, directory: Path | None = None) -> dict[str, Any]:
    """The ``default`` entry of ``<algo>.yaml`` merged with the entry of ``env_id`` (if any)."""
    path = Path(directory or HYPERPARAMS_DIR) / f"{algo}.yaml"
    if not path.is_file():
        available = sorted(p.stem for p in Path(directory or HYPERPARAMS_DIR).glob("*.yaml"))
        raise ConfigError(f"no hyperparameters for algorithm {algo!r} ({path} missing); available: {', '.join(available)}")
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    if "default" not in table:
        raise ConfigError(f"{path} has no 'default' entry")
    return _merge(table["default"], table.get(env_id) or {})


def parse_kwargs(items: list[str] | None) -> dict[str, Any]:
    """``["trajectory=ramp", "action_repeat=2"]`` -> dict; values are parsed as YAML
    (``2`` -> int, ``true`` -> bool, ``{velocity_error_scale_m_s: 0.03}`` -> dict)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"env kwarg {item!r} is not of the form key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key.isidentifier():
            raise ConfigError(f"env kwarg name {key!r} is not a valid identifier")
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"cannot parse the value of env kwarg {key!r}: {raw!r} ({exc})") from None
    return out


def build_env_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Plain (YAML / JSON) env kwargs -> the objects ``SvdpEnv`` takes."""
    from svdp_gym.parameters import RandomizationRanges, SvdpParameters
    from svdp_gym.reward import RewardConfig
    from svdp_gym.sensors import SensorConfig

    classes = {"reward": RewardConfig, "sensor_noise": SensorConfig, "randomize": RandomizationRanges,
               "params": SvdpParameters}
    out = dict(kwargs)
    for key, cls in classes.items():
        if isinstance(out.get(key), dict):
            try:
                out[key] = cls(**out[key])
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"bad env kwarg {key}={kwargs[key]!r}: {exc}") from None
    return out


def env_name(env_id: str) -> str:
    """``svdp_gym/SvDP-Positive-v0`` -> ``SvDP-Positive-v0`` (for file names)."""
    return env_id.split("/")[-1]


def evaluation_kwargs(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``env_kwargs`` without the training-only entries (:data:`TRAINING_ONLY_KWARGS`)."""
    return {k: v for k, v in env_kwargs.items() if k not in TRAINING_ONLY_KWARGS}


def direction_of(env_id: str) -> str:
    """Motion direction of a registered env id ("full" for an id without one)."""
    import gymnasium as gym

    import svdp_gym  # noqa: F401  (registers the ids)

    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        raise ConfigError(f"unknown env id {env_id!r} ({exc}); registered SvDP ids: {', '.join(ENV_IDS)}") from None
    return (spec.kwargs or {}).get("direction", "full")


def check_env(env_id: str, env_kwargs: dict[str, Any]) -> None:
    """Build and reset the env once, so that a bad id or kwarg fails here with a clear message."""
    import gymnasium as gym

    direction_of(env_id)
    try:
        env = gym.make(env_id, **env_kwargs)
        env.reset(seed=0)
        env.close()
    except (TypeError, ValueError, KeyError, gym.error.Error) as exc:
        raise ConfigError(f"cannot make {env_id} with env kwargs {env_kwargs!r}: {exc}") from None


def check_baseline(name: str | None, direction: str) -> None:
    """A baseline name (or None) that ``baselines.make`` accepts for ``direction``."""
    if not name:
        return
    import baselines

    if name not in baselines.available():
        raise ConfigError(f"unknown baseline {name!r}: choose one of {', '.join(baselines.available())}")
    try:
        baselines.make(name, direction)
    except ValueError as exc:
        raise ConfigError(f"baseline {name!r} cannot run on this env: {exc}") from None
