"""The main job's test-suite report: the fixed subset of the test suite, the agent against its
direction's baselines, and the one-line verdict.

The subset is fixed before training and nothing is selected on it (:mod:`svdp_gym.protocol`).
"""
from __future__ import annotations

import dataclasses
import fnmatch
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from svdp_gym import protocol as bm

from .config import ConfigError
from .resolver import RESOLVER
from .run_config import RunConfig


def select_cases(suite: bm.Suite, case_globs: Sequence[str] | None = None,
                 directions: Sequence[str] | None = None) -> bm.Suite:
    """``suite`` with only the cases whose name matches one of ``case_globs`` (fnmatch globs such as
    ``*/thesis_*/nominal``) and whose direction is in ``directions`` (None: no restriction)."""
    cases = tuple(c for c in suite.cases
                  if (not case_globs or any(fnmatch.fnmatchcase(c.name, g) for g in case_globs))
                  and (not directions or c.direction in directions))
    if not cases:
        raise ConfigError(f"no {suite.name}-suite case matches {list(case_globs or [])} in the directions "
                          f"{list(directions or sorted({c.direction for c in suite.cases}))}; case names look like "
                          f"{suite.cases[0].name!r}")
    return dataclasses.replace(suite, cases=cases)


def baselines_of(direction: str) -> list[str]:
    """The baselines of a direction's report: conservative, high performance and, on "full", the blend."""
    return ["conservative", "high_performance"] + (["blended"] if direction == "full" else [])


def report_subset(config: RunConfig, seeds: int | None = None, case_globs: Sequence[str] | None = None) -> bm.Suite:
    """The main job's fixed subset of the test suite: the run's direction (an agent applies to its
    own id only), ``seeds`` (default ``project.yaml`` test.seeds) per stochastic case, optionally
    only the cases matching ``case_globs``. Fixed before training; nothing is selected on it."""
    n = int(seeds if seeds is not None else config.test.get("seeds", bm.DEFAULT_EPISODES))
    try:
        suite = bm.get_suite("test", n)
    except ValueError as exc:
        raise ConfigError(f"test-suite seeds: {exc}") from None
    return select_cases(suite, case_globs, [config.direction])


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
        if not mine:
            continue  # another agent of another id: no case in common
        ratio = bm.ratio_geomean([(_per_seed(report, agent, c), _per_seed(report, name, c)) for c in mine])
        wins = sum(np.mean(_per_seed(report, agent, c)) < np.mean(_per_seed(report, name, c)) for c in mine)
        same = all(np.allclose(_per_seed(report, agent, c), _per_seed(report, name, c), rtol=1e-9, atol=1e-12)
                   for c in mine)
        figures["vs"][name] = {"ratio": ratio, "cases_better": int(wins), "cases": len(mine), "identical": same}
        parts.append(f"vs {name} {ratio['mean']:.2f} [{ratio['ci95'][0]:.2f}, {ratio['ci95'][1]:.2f}]")
    wins_cons = figures["vs"].get(bm.REFERENCE_POLICY, {})
    copies = [n for n, f in figures["vs"].items() if f["identical"]]
    line = (f"{agent} {', '.join(parts)} on the {report['suite']} suite ({description}; geometric mean of the rms velocity "
            f"error ratio, 95 % bootstrap interval); better than {bm.REFERENCE_POLICY} in "
            f"{wins_cons.get('cases_better', 0)} of {wins_cons.get('cases', 0)} cases; "
            + (f"IDENTICAL to {', '.join(copies)}" if copies else "its figures differ from every baseline's"))
    return line, figures


def report_on_test_suite(config: RunConfig, out: Path, model_zip: Path, *, seeds: int | None = None,
                         case_globs: Sequence[str] | None = None, workers: int | None = None,
                         progress: bool = True) -> dict[str, Any]:
    """Run the agent at ``model_zip`` and the direction's baselines on :func:`report_subset` (process
    pool, all seeds of a case as one batched env), write ``benchmark.json`` / ``.md`` / ``.png`` in ``out``, print the table and the verdict."""
    n_seeds = int(seeds if seeds is not None else config.test.get("seeds", bm.DEFAULT_EPISODES))
    subset = report_subset(config, n_seeds, case_globs)
    description = subset_description(subset, n_seeds)
    n_workers = int(workers if workers is not None else config.test.get("workers", 2))
    specs = {name: name for name in baselines_of(config.direction)}
    specs["agent"] = str(model_zip)
    print(f"test suite ({description}): {subset.episodes()} episodes per policy, {len(specs)} policies, "
          f"{n_workers} workers", flush=True)
    t0 = time.time()
    report = bm.run_suite(specs, subset, workers=n_workers, progress=progress, resolver=RESOLVER, batched=True)
    line, figures = verdict(report, "agent", description)
    report["verdict"] = {"line": line, **figures, "model": str(model_zip), "wall_s": round(time.time() - t0, 1)}
    bm.write_report(report, out)
    print("\n" + bm.markdown(report), flush=True)
    print(line, flush=True)
    return report

