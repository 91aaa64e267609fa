"""Seeded episodes of one policy, a saved agent or a baseline, on any env variant (``train.py --evaluate``).

Agents and baselines go through the same :func:`svdp_gym.protocol.rollout.evaluate`, so their
figures compare directly; the metrics are the env's own ``episode_metrics``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import baselines
from agents.config import (DEFAULT_ENV, ConfigError, build_env_kwargs, check_baseline, check_env, direction_of,
                           evaluation_kwargs)
from agents.run_folder import summarise
from agents.store import load_agent, plain, write_json
from svdp_gym.constants import PRESSURE_LIMIT_BAR
from svdp_gym.protocol.rollout import EvaluationResult, evaluate, format_table, plot_traces

METRICS = (
    ("rms_velocity_error_mm_s", "v rms mm/s"),
    ("max_velocity_error_mm_s", "v max mm/s"),
    ("rms_position_error_mm", "x rms mm"),
    ("time_above_limit_s", f"t>{PRESSURE_LIMIT_BAR:g}bar s"),
    ("max_limit_excess_bar", "max excess bar"),
    ("hydraulic_energy_j", "E hyd J"),
    ("valve_throttled_energy_j", "E valve J"),
)
"""Episode metrics of the tables, with their column headers."""
FLOATFMT = {"rms_velocity_error_mm_s": ".2f", "max_velocity_error_mm_s": ".1f", "rms_position_error_mm": ".3f",
            "time_above_limit_s": ".3f", "max_limit_excess_bar": ".2f", "hydraulic_energy_j": ".0f",
            "valve_throttled_energy_j": ".1f", "terminated": ".2f"}
TABLE_FLOATFMT = {**FLOATFMT, **{f"{k}_std": v for k, v in FLOATFMT.items()}}
"""Number formats of the metric columns and of their ``_std`` columns."""


def is_baseline(spec: str) -> bool:
    """A baseline name (and not a file or folder of that name)."""
    return spec in baselines.available() and not Path(spec).exists()


def policy_for_variant(spec: str, env_id: str | None = None) -> tuple[Any, str, dict[str, Any]]:
    """A baseline name or a saved agent path -> (policy, label, the agent's metadata; {} for a baseline).

    A baseline runs on ``env_id`` (default :data:`DEFAULT_ENV`); an agent on its own env id
    unless ``env_id`` names another id of the same direction.
    """
    if is_baseline(spec):
        direction = direction_of(env_id or DEFAULT_ENV)
        check_baseline(spec, direction)
        return baselines.make(spec, direction), spec, {}
    try:
        policy, meta = load_agent(spec)
    except Exception as exc:  # a missing, corrupt or foreign file: one line, no traceback
        raise ConfigError(str(exc)) from None
    if env_id and env_id != meta["env_id"] and direction_of(env_id) != meta.get("direction"):
        raise ConfigError(f"{spec} was trained on {meta['env_id']} ({meta.get('direction')}); "
                          f"{env_id} runs the {direction_of(env_id)} direction")
    return policy, policy.name, meta


@dataclass(frozen=True)
class PolicyEvaluation:
    """Seeded episodes of one policy on one env variant."""

    label: str
    env_id: str
    env_kwargs: dict[str, Any]
    """The plain (YAML / JSON) kwargs; the env got them through :func:`agents.build_env_kwargs`."""
    seed: int
    result: EvaluationResult
    wall_s: float

    def report(self) -> str:
        """A heading line and the table of every metric's mean and spread."""
        m, s = self.result.mean(), self.result.std()
        row: dict[str, Any] = {"policy": self.label}
        cols = [("policy", "policy")]
        for key, header in METRICS + (("terminated", "terminated"),):
            row[key] = m.get(key, math.nan)
            row[f"{key}_std"] = s.get(key, math.nan)
            cols += [(key, header), (f"{key}_std", "+-")]
        n = len(self.result.episodes)
        head = (f"{self.label} on {self.env_id} {json.dumps(plain(self.env_kwargs))}: {n} episode(s), seeds "
                f"{self.seed}..{self.seed + n - 1} ({self.wall_s:.1f} s)")
        return head + "\n" + format_table([row], cols, floatfmt=TABLE_FLOATFMT)

    def write(self, out: Path) -> None:
        """``evaluation.json`` and, if the first episode was recorded, its trace ``evaluation.png``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "evaluation.json", {"policy": self.label, "env_id": self.env_id,
                                             "env_kwargs": plain(self.env_kwargs), "seed": self.seed,
                                             **summarise(self.result)})
        trace = self.result.episodes[0].trace
        if trace is not None:
            plot_traces({self.label: trace}, out / "evaluation.png", f"{self.label} on {self.env_id}")


def evaluate_spec(spec: str, env_id: str | None = None, env_kwargs: dict[str, Any] | None = None,
                  episodes: int = 1, seed: int = 0, record: bool = False) -> PolicyEvaluation:
    """Evaluate a baseline name or a saved agent on a variant: the agent's own evaluation kwargs
    (a baseline: none) updated by ``env_kwargs``, without the training-only ones."""
    policy, label, meta = policy_for_variant(spec, env_id)
    if not meta:
        env_id = env_id or DEFAULT_ENV
    env_id = env_id or meta["env_id"]
    kwargs = evaluation_kwargs({**evaluation_kwargs(meta.get("env_kwargs", {})), **(env_kwargs or {})})
    built = build_env_kwargs(kwargs)
    check_env(env_id, built)
    t0 = time.time()
    result = evaluate(policy, env_id, built, episodes, seed=seed, record_first=record)
    return PolicyEvaluation(label, env_id, kwargs, seed, result, time.time() - t0)
