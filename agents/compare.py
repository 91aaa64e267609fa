"""The comparison table: thesis baselines and agents on every direction x trajectory (``train.py --compare``).

Each row is one policy on one variant, evaluated by :func:`svdp_gym.evaluation.evaluate`
from the same seeds; ``comparison.md`` / ``comparison.json`` hold the table, one trace plot
per direction and trajectory shows the first episode of every policy.
"""
from __future__ import annotations

import json
import math
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

import baselines
from svdp_gym.evaluation import evaluate, format_table, plot_traces
from svdp_gym.trajectories import KINDS

from .config import DEFAULT_ENV, ENV_ID_OF, ConfigError, build_env_kwargs, check_env, evaluation_kwargs
from .evaluation import METRICS, TABLE_FLOATFMT
from .store import load_agent, plain, read_metadata, shipped_agents, write_json

COMPARISON_OWN_KWARGS = ("trajectory", "start")
"""Kwargs the comparison sets itself per row (the rest of the env kwargs form the variant)."""
SPREAD_COLUMNS = ("rms_velocity_error_mm_s", "max_limit_excess_bar", "time_above_limit_s")
"""Metrics whose spread gets a column when there is more than one episode."""


def default_out_dir() -> Path:
    """``runs/compare_<timestamp>``."""
    return Path("runs") / f"compare_{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def comparison_variant(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The env kwargs every row shares: without the training-only ones and those set per row; checked."""
    variant = {k: v for k, v in evaluation_kwargs(env_kwargs).items() if k not in COMPARISON_OWN_KWARGS}
    check_env(DEFAULT_ENV, build_env_kwargs(variant))
    return variant


def extra_agent(path: str | Path) -> tuple[Path, str]:
    """(path, label) of a saved agent to add to the table; ConfigError if it has no metadata."""
    try:
        meta = read_metadata(path)
    except Exception as exc:  # a missing or unreadable json: one line, no traceback
        raise ConfigError(str(exc)) from None
    return Path(path), meta.get("label", Path(path).stem)


def check_rows(directions: Sequence[str], trajectories: Sequence[str]) -> None:
    """ConfigError on a direction or trajectory name the table does not know."""
    for t in trajectories:
        if t not in KINDS:
            raise ConfigError(f"unknown trajectory {t!r} ({', '.join(KINDS)})")
    for d in directions:
        if d not in ENV_ID_OF:
            raise ConfigError(f"unknown direction {d!r} ({', '.join(ENV_ID_OF)})")


def baseline_policies(direction: str) -> list[tuple[Any, str]]:
    """The baselines of a row group: conservative, high performance and, on "full", the blend."""
    names = ["conservative", "high_performance"] + (["blended"] if direction == "full" else [])
    return [(baselines.make(name, direction), name) for name in names]


def compare(variant: dict[str, Any], episodes: int, seed: int, out: Path, plot_dir: Path | None = None,
            extra_agents: list[tuple[Path, str]] | None = None, directions: Sequence[str] | None = None,
            trajectories: Sequence[str] = KINDS, plot_prefix: str = "comparison",
            use_shipped: bool = True) -> list[dict[str, Any]]:
    """Baselines, shipped agents and ``extra_agents`` on every direction x trajectory; prints
    and writes ``comparison.md`` / ``comparison.json`` and one trace plot per row group."""
    agents = []
    for path in (shipped_agents() if use_shipped else []):
        policy, meta = load_agent(path)
        agents.append((policy, meta, f"{meta.get('label', path.stem)}"))
    for path, label in extra_agents or []:
        policy, meta = load_agent(path, name=label)
        agents.append((policy, meta, label))
    kwargs_variant = build_env_kwargs(variant)
    rows: list[dict[str, Any]] = []
    t0 = time.time()
    for direction in directions or list(ENV_ID_OF):
        env_id = ENV_ID_OF[direction]
        for trajectory in trajectories:
            policies = baseline_policies(direction)
            policies += [(p, label) for p, meta, label in agents if meta.get("direction") == direction]
            traces = {}
            for policy, label in policies:
                kwargs = {**kwargs_variant, "trajectory": trajectory}
                result = evaluate(policy, env_id, kwargs, episodes, seed=seed, record_first=plot_dir is not None)
                m, s = result.mean(), result.std()
                row = {"direction": direction, "trajectory": trajectory, "policy": label}
                for key, _ in METRICS:
                    row[key] = m.get(key, math.nan)
                    row[f"{key}_std"] = s.get(key, math.nan)
                row["terminated"] = m.get("terminated", math.nan)
                rows.append(row)
                if result.episodes[0].trace is not None:
                    traces[label] = result.episodes[0].trace
            if plot_dir is not None and traces:
                plot_traces(traces, Path(plot_dir) / f"{plot_prefix}_{direction}_{trajectory}.png",
                            f"{env_id} {trajectory} {json.dumps(plain(variant)) if variant else ''} (seed {seed})")
    cols = [("direction", "direction"), ("trajectory", "traj"), ("policy", "policy")]
    for key, header in METRICS:
        cols.append((key, header))
        if episodes > 1 and key in SPREAD_COLUMNS:
            cols.append((f"{key}_std", "+-"))
    cols.append(("terminated", "term."))
    table = format_table(rows, cols, floatfmt=TABLE_FLOATFMT)
    header = (f"Comparison on {json.dumps(plain(variant)) if variant else 'the nominal env'}: {episodes} episode(s) "
              f"per row, seeds {seed}..{seed + episodes - 1}; mean over episodes"
              + (", +- = population std" if episodes > 1 else "") + f" ({time.time() - t0:.0f} s)")
    print("\n" + header + "\n\n" + table + "\n", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.md").write_text(header + "\n\n" + table + "\n")
    write_json(out / "comparison.json", {"variant": variant, "episodes": episodes, "seed": seed, "rows": rows})
    return rows
