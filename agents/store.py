"""Saved agents: ``<name>.zip`` (``model.save``) with ``<name>.json`` beside it.

The json holds what rebuilds the policy (algo, env id, env kwargs, action repeat, residual
baseline and scale, the observed entries) and, for shipped agents, their evaluation figures.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from svdp_gym.constants import ENV_IDS

from .config import ConfigError, algo_class
from .residual import AgentPolicy

TRAINED_DIR = Path(__file__).resolve().parent / "trained"


def plain(value: Any) -> Any:
    """JSON / YAML-safe copy (dataclasses and numpy values become plain values)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_json(path: str | Path, data: Any) -> None:
    """``data`` (made :func:`plain`) as indented JSON at ``path``."""
    with open(path, "w") as f:
        json.dump(plain(data), f, indent=2)


def metadata_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_suffix(".json") if p.suffix == ".zip" else Path(str(p) + ".json")


def zip_path(path: str | Path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    if p.suffix == ".json":
        p = p.with_suffix(".zip")
    if p.suffix != ".zip":
        p = p.with_suffix(".zip")
    return p


def read_metadata(path: str | Path) -> dict[str, Any]:
    z = zip_path(path)
    meta = metadata_path(z)
    if not z.is_file():
        raise ConfigError(f"no saved agent at {path} ({z} does not exist)")
    if not meta.is_file():
        raise ConfigError(f"{z} has no metadata file {meta.name} beside it (written by train.py)")
    try:
        with open(meta) as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"cannot read {meta}: {exc}") from None
    for key in ("algo", "env_id"):
        if key not in data:
            raise ConfigError(f"{meta} lacks {key!r}")
    return data


def load_agent(path: str | Path, name: str | None = None) -> tuple[AgentPolicy, dict[str, Any]]:
    """(policy, metadata) of the agent saved at ``path`` (the zip, its json, or a run dir)."""
    data = read_metadata(path)
    z = zip_path(path)
    cls = algo_class(data["algo"])
    try:
        model = cls.load(str(z), device="cpu")
    except Exception as exc:  # a corrupt or foreign zip
        raise ConfigError(f"cannot load {z} as a {data['algo']} model: {exc}") from None
    direction = data.get("direction") or ENV_IDS.get(data["env_id"], "full")
    policy = AgentPolicy(model, action_repeat=int(data.get("action_repeat", 1)), residual=data.get("residual"),
                         residual_scale=data.get("residual_scale", 0.0), direction=direction,
                         name=name or data.get("label") or z.stem, observation_keys=data.get("observation_keys"))
    return policy, data


def shipped_agents(directory: str | Path | None = None) -> list[Path]:
    """Zip files of the shipped agents (those with a json beside them), sorted."""
    d = Path(directory) if directory else TRAINED_DIR
    return sorted(p for p in d.glob("*.zip") if metadata_path(p).is_file())
