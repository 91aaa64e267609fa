"""A training run's folder: the run files, the saved model with its metadata, the final evaluation.

``config.yaml`` (the resolved :class:`agents.run_config.RunConfig`), ``command.txt``,
``seed.txt``, ``model.zip`` + ``model.json`` (what :func:`agents.load_agent` needs),
``best_model.zip`` + ``best_model.json`` and ``evaluation.json``.
"""
from __future__ import annotations

import shlex
from pathlib import Path
from typing import Any, Sequence

import yaml

from svdp_gym.protocol.rollout import EvaluationResult, evaluate

from .config import build_env_kwargs, evaluation_kwargs
from .run_config import RunConfig
from .store import load_agent, plain, write_json


def agent_metadata(config: RunConfig, label: str) -> dict[str, Any]:
    """``model.json``: what :func:`agents.load_agent` rebuilds the policy from, and the provenance."""
    import stable_baselines3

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


def save_model(model: Any, config: RunConfig, out: Path, **provenance: Any) -> dict[str, Any]:
    """``model.zip`` + ``model.json`` (the metadata and ``provenance``, e.g. the training wall time)
    and, where the periodic evaluation kept one, ``best_model.json``; returns the metadata."""
    model.save(out / "model.zip")
    meta = {**agent_metadata(config, config.label), **provenance}
    write_json(out / "model.json", meta)
    if (out / "best_model.zip").exists():
        write_json(out / "best_model.json",
                   {**meta, "label": config.label.replace("this run", "this run, best on validation")})
    return meta


def selected_model(run_dir: str | Path) -> Path:
    """The model a run reports: ``best_model.zip`` (the checkpoint chosen on the periodic
    validation sample) where the run wrote one, else the final ``model.zip``."""
    best = Path(run_dir) / "best_model.zip"
    return best if best.exists() else Path(run_dir) / "model.zip"


def summarise(result: EvaluationResult) -> dict[str, Any]:
    """Mean and population std of every metric, and the episode count (``evaluation.json``)."""
    return {"mean": result.mean(), "std": result.std(), "n_episodes": len(result.episodes)}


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
