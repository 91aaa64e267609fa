"""Run the suites of :mod:`svdp_gym.protocol` on baselines and saved agents (``train.py --benchmark``).

    python train.py --benchmark conservative high_performance               # the test suite
    python train.py --benchmark agents/trained/legacy/sac_SvDP-Positive-v0.zip --suite validation --suite-episodes 3
    python -m svdp_app.suite_run --benchmark high_performance --cases 'positive/*' --out runs/hp

A policy is a baseline name (``conservative``, ``high_performance``, ``blended``) or the path
of a saved agent (its zip, json or run directory), built by :func:`agents.resolver.resolve_policy`.
Each applies to the ids it exists for: ``blended`` to the full id only, an agent to the id it
was trained on. With a saved agent among the policies only the cases of the agents' ids run
(the baselines follow), unless ``all_ids``; other cases are n/a. The conservative baseline is
always run, since the aggregate is relative to it. Writes ``OUT/benchmark.json``,
``benchmark.md`` and ``benchmark.png``, prints the table and one verdict line per policy.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import baselines
from agents.config import ConfigError
from agents.job_report import select_cases, verdict
from agents.resolver import RESOLVER
from agents.store import read_metadata
from svdp_gym.constants import ENV_IDS
from svdp_gym import protocol as bm


def check_specs(specs: Sequence[str]) -> dict[str, str]:
    """Policy name -> spec, the conservative reference first; ConfigError on an unknown or doubled one."""
    named: dict[str, str] = {}
    for spec in specs:
        name = bm.spec_name(spec)
        if not (Path(spec).exists() or spec in baselines.available()):
            raise ConfigError(f"{spec!r} is neither a baseline ({', '.join(baselines.available())}) "
                              "nor an existing path")
        if name in named:
            raise ConfigError(f"two policies are named {name!r}")
        named[name] = spec
    if bm.REFERENCE_POLICY not in named:
        named = {bm.REFERENCE_POLICY: bm.REFERENCE_POLICY, **named}
    return named


def default_out_dir(suite: str) -> Path:
    """``runs/benchmark_<suite>``."""
    return Path("runs") / f"benchmark_{suite}"


def agent_directions(specs: Mapping[str, Any]) -> list[str] | None:
    """The directions the saved agents among ``specs`` were trained on (None: only baselines)."""
    found = [read_metadata(spec).get("direction") or ENV_IDS.get(read_metadata(spec)["env_id"])
             for spec in specs.values() if not (isinstance(spec, str) and spec in baselines.available())]
    return sorted(set(found)) if found else None


def run_policies(specs: Mapping[str, Any], out: Path, suite: str = "test", seeds: int | None = None,
                 case_globs: Sequence[str] | None = None, workers: int | None = None, progress: bool = True,
                 directions: Sequence[str] | None = None, ray_address: str | None = None, all_ids: bool = False,
                 batched: bool | None = None) -> dict:
    """Run ``specs`` (name -> spec) on the suite (optionally a subset of its cases, see
    :func:`agents.job_report.select_cases`; only the agents' ids unless ``all_ids``), write the
    report into ``out``, print its tables and the verdicts; returns the report. ``ray_address``:
    the episodes run as Ray tasks there (:func:`svdp_app.distributed.run_suite_on_ray`, the same
    report) instead of in a process pool; ``batched``: all seeds of a case as one batched env (the
    same report; the default without Ray, the pool's single envs with ``False``)."""
    if ray_address and workers is not None:
        raise ConfigError("--workers sets the process pool; with --ray the cluster's CPUs run the episodes")
    if ray_address and batched:
        raise ConfigError("--batched runs in the process pool; with --ray the episodes are Ray tasks")
    if batched is None:
        batched = not ray_address
    if not all_ids and directions is None:
        directions = agent_directions(specs)
    try:
        whole = bm.get_suite(suite, seeds)
    except ValueError as exc:  # a bad suite name or episode count
        raise ConfigError(str(exc)) from None
    the_suite = select_cases(whole, case_globs, directions)
    print(f"{the_suite.name} suite: {len(the_suite.cases)} cases, {the_suite.episodes()} episodes per policy, "
          f"{len(specs)} policies" + (f", on Ray ({ray_address})" if ray_address else ""), flush=True)
    if ray_address:
        from .distributed import run_suite_on_ray  # Ray loads here only

        report = run_suite_on_ray(dict(specs), the_suite, progress=progress, address=ray_address)
    else:
        report = bm.run_suite(dict(specs), the_suite, workers=workers, progress=progress, resolver=RESOLVER,
                              batched=batched)
    description = _description(the_suite, whole)
    lines = [verdict(report, name, description)[0] for name in specs if name != bm.REFERENCE_POLICY
             and any(c["metrics"] is not None for c in report["policies"][name]["cases"].values())]
    report["verdicts"] = lines
    paths = bm.write_report(report, out)
    print(bm.markdown(report))
    print("wrote " + ", ".join(str(p) for p in paths.values()), flush=True)
    for line in lines:
        print(line, flush=True)
    return report


def _description(chosen: bm.Suite, whole: bm.Suite) -> str:
    """Which part of the suite ran, for the verdict line."""
    directions = sorted({c.direction for c in chosen.cases})
    cases = "all" if len(chosen.cases) == len(whole.cases) else f"{len(chosen.cases)} of the {len(whole.cases)}"
    episodes = max(len(c.seeds) for c in chosen.cases)
    return f"{cases} cases, ids {', '.join(directions)}, {episodes} episodes per stochastic case"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="svdp_app.suite_run", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--benchmark", nargs="+", required=True, metavar="POLICY",
                   help="baseline names (conservative, high_performance, blended, scheduled) and/or saved agent paths")
    p.add_argument("--suite", choices=bm.SUITES, default="test",
                   help="test (reported figures only) or validation (selection and tuning); default test")
    p.add_argument("--suite-episodes", type=int, default=None, metavar="N",
                   help=f"episodes per stochastic case (default {bm.DEFAULT_EPISODES})")
    p.add_argument("--cases", nargs="+", default=None, metavar="GLOB",
                   help="only the cases matching these globs, e.g. 'positive/*' or '*/thesis_*/nominal'")
    p.add_argument("--out", default=None, help="output directory (default runs/benchmark_<suite>)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all available cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--batched", action=argparse.BooleanOptionalAction, default=None,
                   help="all seeds of a case in one batched env (default without --ray; the same report as "
                        "--no-batched, the single envs)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the episodes on Ray: local, auto or ray://host:port (needs the distributed extra)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``--benchmark POLICY ... [--suite] [--suite-episodes] [--cases] [--out] [--workers]``; 2 on a user error."""
    args = parser().parse_args(argv)
    try:
        run_policies(check_specs(args.benchmark), Path(args.out) if args.out else default_out_dir(args.suite),
                     args.suite, args.suite_episodes, args.cases, args.workers, progress=not args.no_progress,
                     ray_address=args.ray, batched=args.batched)
    except ValueError as exc:
        print(f"svdp_app.suite_run: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
