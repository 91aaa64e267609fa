"""What a user configures: algorithm, hyperparameters, env id, env kwargs, baseline name.

Every check here raises :class:`ConfigError` with a message that names the bad value, so the
command line can report it in one line.

Hyperparameters (``agents/hyperparams/<algo>.yaml``, rl-baselines3-zoo's own schema)
------------------------------------------------------------------------------------

Each file maps an env id to a complete entry (``default`` is used for an id without one, as
the zoo does; entries share their common part through YAML anchors, ``<<: *common``), so
``python -m rl_zoo3.train --algo sac --env svdp_gym/SvDP-Positive-v0 --conf-file
agents/hyperparams/sac.yaml --gym-packages svdp_gym`` trains from the same file. Keys, as
the zoo reads them:

- ``n_timesteps``: training budget in agent steps (``--timesteps`` overrides).
- ``policy``: ``MlpPolicy``; ``policy_kwargs``: a Python expression string,
  ``"dict(net_arch=[64, 64])"`` (evaluated with ``dict``, ``nn`` = ``torch.nn``, ``th`` = torch).
- ``n_envs``: parallel envs (``DummyVecEnv``; ``--n-envs`` overrides).
- ``env_kwargs``: keyword arguments of ``gym.make`` (``--env-kwargs`` entries override);
  ``reward`` / ``sensor_noise`` / ``randomize`` / ``params`` may be plain mappings (the env
  takes them).
- ``env_wrapper``: a class path or a list of them, each optionally ``{path: {kwargs}}``,
  applied in order around the env. Residual RL is the entry
  ``agents.residual.ResidualWrapper: {baseline: conservative, residual_scale: [1.0, 0.0],
  action_repeat: 5}`` (the wrapper repeats itself, so such an entry's ``env_kwargs`` hold no
  ``action_repeat``); ``--residual`` / ``--residual-scale`` override it.
- ``noise_type`` (``normal`` / ``ornstein-uhlenbeck``) and ``noise_std``: action noise of
  the off-policy algorithms.
- ``callback``: class paths (or ``{path: {kwargs}}``) of extra SB3 callbacks.
- ``normalize`` and ``frame_stack``: accepted as ``false`` / null only (a saved agent is
  replayed on the raw 1 ms env by :class:`agents.AgentPolicy`, which has neither).
- everything else goes to the SB3 algorithm's constructor (``learning_rate`` may be
  ``lin_<value>``, a linear schedule, as in the zoo).

train.py's own settings, which have no zoo key, live in ``agents/hyperparams/project.yaml``
(the zoo never reads it): the periodic evaluation (its frequency and the validation-suite
sample), the checkpoint frequency and the main job's test-suite report; see that file.
"""
from __future__ import annotations

import copy
import importlib
from pathlib import Path
from typing import Any, Sequence

import yaml

from svdp_gym.constants import ENV_ID_OF, ENV_IDS

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
PROJECT_FILE = "project.yaml"
"""train.py's settings without a zoo key, in :data:`HYPERPARAMS_DIR`."""
ALGOS = ("sac", "td3", "ppo")
ZOO_KEYS = ("n_timesteps", "n_envs", "normalize", "env_wrapper", "callback", "frame_stack", "env_kwargs",
            "noise_type", "noise_std")
"""The rl-baselines3-zoo keys train.py consumes itself; all other keys (``policy`` and
``policy_kwargs`` included) go to the SB3 constructor."""
UNSUPPORTED_ZOO_KEYS = ("vec_env_wrapper", "monitor_kwargs", "replay_buffer_class")
RESIDUAL_WRAPPER = "agents.residual.ResidualWrapper"
SENSOR_MIX_WRAPPER = "agents.sensor_mix.SensorMix"
DEFAULT_ALGO = "sac"
DEFAULT_ENV = ENV_ID_OF["positive"]
TRAINING_ONLY_KWARGS = ("reward", "action_repeat", "trajectory")
"""Env kwargs that shape training only: evaluation runs the env at 1 ms with the default
reward (the agent's action repeat is replayed by :class:`agents.AgentPolicy`) and on the
evaluation's own trajectories (a run on ``trajectory: random`` draws its training references)."""
BATCHED_VECTOR_ENTRY = "svdp_gym.vector:SvdpVectorEnv"
BATCHED_WRAPPERS = (RESIDUAL_WRAPPER, "agents.residual.ObservationSubset")
"""The env wrappers :mod:`agents.batched` runs on the batched env."""
PROJECT_KEYS = ("n_evaluations", "eval_freq", "checkpoint_freq", "validation", "test")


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


def _read_yaml(path: Path) -> dict:
    try:
        with open(path) as f:
            table = yaml.safe_load(f) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path} must map env ids to entries")
    return table


def load_hyperparams(algo: str, env_id: str, directory: Path | None = None) -> dict[str, Any]:
    """The entry of ``env_id`` in ``<algo>.yaml`` (else its ``default`` entry), as the zoo reads it."""
    directory = Path(directory or HYPERPARAMS_DIR)
    path = directory / f"{algo}.yaml"
    if not path.is_file():
        available = sorted(p.stem for p in directory.glob("*.yaml") if p.name != PROJECT_FILE)
        raise ConfigError(f"no hyperparameters for algorithm {algo!r} ({path} missing); available: {', '.join(available)}")
    table = _read_yaml(path)
    entry = table.get(env_id, table.get("default"))
    if not isinstance(entry, dict):
        raise ConfigError(f"{path} has no entry for {env_id} and no 'default' entry")
    bad = sorted(set(entry) & set(UNSUPPORTED_ZOO_KEYS))
    if bad:
        raise ConfigError(f"{path} [{env_id}]: train.py does not support {', '.join(bad)}")
    for key in ("normalize", "frame_stack"):
        if entry.get(key) not in (None, False):
            raise ConfigError(f"{path} [{env_id}]: {key} must be false or null (AgentPolicy replays the raw env)")
    return copy.deepcopy(entry)


def load_project_settings(env_id: str, directory: Path | None = None) -> dict[str, Any]:
    """``project.yaml``: its ``default`` entry merged with the entry of ``env_id`` (key by key)."""
    path = Path(directory or HYPERPARAMS_DIR) / PROJECT_FILE
    if not path.is_file():
        raise ConfigError(f"{path} is missing (train.py's evaluation settings)")
    table = _read_yaml(path)
    settings = _merge(table.get("default") or {}, table.get(env_id) or {})
    unknown = sorted(set(settings) - set(PROJECT_KEYS))
    if unknown:
        raise ConfigError(f"{path}: unknown keys {unknown}; accepted: {', '.join(PROJECT_KEYS)}")
    return settings


def import_object(path: str, what: str = "class") -> Any:
    """``"package.module.Name"`` -> the object (ConfigError if it cannot be imported)."""
    if not isinstance(path, str) or "." not in path:
        raise ConfigError(f"{what} {path!r} must be a dotted path 'package.module.Name'")
    module, name = path.rsplit(".", 1)
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot import {what} {path!r}: {exc}") from None


def class_entries(value: Any, key: str) -> list[tuple[str, dict[str, Any]]]:
    """A zoo ``env_wrapper`` / ``callback`` value -> [(class path, kwargs)], in order."""
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            (path, kwargs), = item.items()
            if kwargs is not None and not isinstance(kwargs, dict):
                raise ConfigError(f"{key}: the kwargs of {path} must be a mapping, got {kwargs!r}")
            out.append((path, dict(kwargs or {})))
        else:
            raise ConfigError(f"{key}: each entry is a class path or {{path: {{kwargs}}}}, got {item!r}")
    return out


def eval_policy_kwargs(value: Any) -> dict[str, Any]:
    """The zoo's ``policy_kwargs`` string (``"dict(net_arch=[64, 64])"``) -> dict."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    if not isinstance(value, str):
        raise ConfigError(f"policy_kwargs must be a string such as 'dict(net_arch=[64, 64])', got {value!r}")
    import torch

    try:
        result = eval(value, {"__builtins__": {}}, {"dict": dict, "nn": torch.nn, "th": torch})  # the zoo's convention
    except Exception as exc:  # a syntax or name error in the YAML string
        raise ConfigError(f"cannot evaluate policy_kwargs {value!r}: {exc}") from None
    if not isinstance(result, dict):
        raise ConfigError(f"policy_kwargs {value!r} must evaluate to a dict")
    return result


def parse_kwargs(items: list[str] | None, what: str = "env kwarg") -> dict[str, Any]:
    """``["trajectory=ramp", "action_repeat=2"]`` -> dict; values are parsed as YAML
    (``2`` -> int, ``true`` -> bool, ``{velocity_error_scale_m_s: 0.03}`` -> dict)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"{what} {item!r} is not of the form key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key.isidentifier():
            raise ConfigError(f"{what} name {key!r} is not a valid identifier")
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"cannot parse the value of {what} {key!r}: {raw!r} ({exc})") from None
    return out


def build_env_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Plain (YAML / JSON) env kwargs -> the objects ``SvdpEnv`` takes (checked here, for a clear error)."""
    from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters
    from svdp_gym.task.reward import RewardConfig
    from svdp_gym.task.sensors import SensorConfig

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
    """``env_kwargs`` without the training-only entries (:data:`TRAINING_ONLY_KWARGS`), except
    a fixed trajectory (``quintic``, ``ramp``, ...), which is the run's own variant."""
    out = {k: v for k, v in env_kwargs.items() if k not in TRAINING_ONLY_KWARGS}
    trajectory = env_kwargs.get("trajectory")
    if trajectory is not None and trajectory != "random":
        out["trajectory"] = trajectory
    return out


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


def supports_batched(env_id: str, wrappers: Sequence[tuple[str, dict]]) -> str | None:
    """None if the run can train on the batched env, else why not (for the error message)."""
    import gymnasium as gym

    spec = gym.spec(env_id)
    if spec.vector_entry_point != BATCHED_VECTOR_ENTRY:
        return f"{env_id} has no batched env (its vector_entry_point is {spec.vector_entry_point!r})"
    others = [p for p, _ in wrappers if p not in BATCHED_WRAPPERS]
    if others:
        return f"the batched env runs only the wrappers {', '.join(BATCHED_WRAPPERS)}, not {', '.join(others)}"
    return None
