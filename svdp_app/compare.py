"""``train.py --compare``: the test-suite report of the thesis baselines and the shipped agents.

The report is :func:`svdp_app.suite_run.run_policies` on the suite (default: the test suite, all cases,
10 seeds per stochastic case) with the baselines, the shipped agents (``agents/trained/``)
and any ``--agent`` paths: ``benchmark.json``, ``benchmark.md`` and ``benchmark.png``.
With ``--plot-dir`` it also draws the first episode of every policy on the nominal thesis
trajectories, one plot per direction and trajectory (the traces of docs/agents_*.png).
"""
from __future__ import annotations

import time
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

from agents.config import ENV_ID_OF, ConfigError
from agents.resolver import resolve_policy
from agents.store import read_metadata, shipped_agents
from svdp_gym.protocol.rollout import evaluate, plot_traces
from svdp_gym.task.trajectories import KINDS

from .suite_run import check_specs, run_policies

BASELINES = ("conservative", "high_performance", "blended")


def default_out_dir() -> Path:
    """``runs/compare_<timestamp>``."""
    return Path("runs") / f"compare_{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def extra_agent(path: str | Path) -> tuple[Path, str]:
    """(path, label) of a saved agent to add to the report; ConfigError if it has no metadata."""
    try:
        meta = read_metadata(path)
    except Exception as exc:  # a missing or unreadable json: one line, no traceback
        raise ConfigError(str(exc)) from None
    return Path(path), meta.get("label", Path(path).stem)


def check_rows(directions: Sequence[str], trajectories: Sequence[str]) -> None:
    """ConfigError on a direction or trajectory name the report does not know."""
    for t in trajectories:
        if t not in KINDS:
            raise ConfigError(f"unknown trajectory {t!r} ({', '.join(KINDS)})")
    for d in directions:
        if d not in ENV_ID_OF:
            raise ConfigError(f"unknown direction {d!r} ({', '.join(ENV_ID_OF)})")


def comparison_specs(extra_agents: Sequence[str | Path] = (), use_shipped: bool = True) -> list[str]:
    """The baselines, then the shipped agents' and ``extra_agents``' zip paths."""
    agents = [str(p) for p in (shipped_agents() if use_shipped else [])]
    agents += [str(extra_agent(p)[0]) for p in extra_agents]
    return [*BASELINES, *agents]


def compare(out: Path, *, suite: str = "test", seeds: int | None = None, directions: Sequence[str] | None = None,
            case_globs: Sequence[str] | None = None, extra_agents: Sequence[str | Path] = (),
            use_shipped: bool = True, workers: int | None = None, progress: bool = True) -> dict:
    """The suite report of the baselines and agents (cases of ``directions`` and ``case_globs``)."""
    specs = check_specs(comparison_specs(extra_agents, use_shipped))
    return run_policies(specs, Path(out), suite, seeds, case_globs, workers, progress, directions=directions)


def plot_thesis_traces(plot_dir: Path, prefix: str = "comparison", directions: Sequence[str] | None = None,
                       trajectories: Sequence[str] = KINDS, extra_agents: Sequence[str | Path] = (),
                       use_shipped: bool = True, seed: int = 0) -> list[Path]:
    """``<prefix>_<direction>_<trajectory>.png``: the first episode of every baseline and agent of the
    direction on the nominal thesis trajectory (one episode: the nominal env is deterministic)."""
    specs = comparison_specs(extra_agents, use_shipped)
    paths = []
    t0 = time.time()
    for direction in directions or list(ENV_ID_OF):
        env_id = ENV_ID_OF[direction]
        policies: list[tuple[Any, str]] = []
        for spec in specs:
            policy = resolve_policy(spec, direction)
            if policy is not None:
                policies.append((policy, spec if spec in BASELINES else read_metadata(spec).get("label", spec)))
        for trajectory in trajectories:
            traces = {label: evaluate(policy, env_id, {"trajectory": trajectory}, 1, seed=seed,
                                      record_first=True).episodes[0].trace for policy, label in policies}
            path = Path(plot_dir) / f"{prefix}_{direction}_{trajectory}.png"
            plot_traces(traces, path, f"{env_id} {trajectory} (nominal)")
            paths.append(path)
    print(f"wrote {len(paths)} trace plots into {plot_dir} ({time.time() - t0:.0f} s)", flush=True)
    return paths
