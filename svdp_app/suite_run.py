"""Run the benchmark suites (:mod:`svdp_gym.protocol`) on baselines and saved agents.

    python train.py --benchmark conservative high_performance               # the test suite
    python train.py --benchmark agents/trained/legacy/sac_SvDP-Positive-v0.zip --suite validation --seeds 3
    python -m agents.benchmark --benchmark high_performance --cases 'positive/*' --out runs/hp

A policy is a baseline name (``conservative``, ``high_performance``, ``blended``) or the path
of a saved agent (its zip, json or run directory). Each applies to the ids it exists for:
``blended`` to the full id only, an agent to the id it was trained on; other cases are n/a.
The conservative baseline is always run, since the aggregate is relative to it.
Writes ``OUT/benchmark.json``, ``benchmark.md`` and ``benchmark.png`` and prints the table.
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import baselines  # imported here, so that the forked benchmark workers inherit it (scipy takes seconds)
from svdp_gym import protocol as bm
from svdp_gym.constants import ENV_IDS

RESOLVER = "agents.benchmark:resolve_policy"


def resolve_policy(spec: Any, direction: str) -> Any:
    """The policy ``spec`` names for ``direction``, or None where it does not apply.

    A baseline name gives ``baselines.make(name, direction)`` (None for ``blended`` outside
    "full"); anything else is the path of a saved agent, loaded with
    :func:`agents.store.load_agent` if it was trained on ``direction`` (else None).
    """
    if direction not in ENV_IDS.values():
        raise ValueError(f"direction must be one of {sorted(ENV_IDS.values())}, got {direction!r}")
    if isinstance(spec, str) and spec in baselines.available():
        try:
            return baselines.make(spec, direction)
        except ValueError:  # the family has no controller for this direction
            return None
    from .store import load_agent, read_metadata

    meta = read_metadata(spec)
    trained_on = meta.get("direction") or ENV_IDS.get(meta["env_id"])
    if trained_on != direction:
        return None
    policy, _ = load_agent(spec)
    return policy


def select_cases(suite: bm.Suite, case_globs: Sequence[str] | None = None,
                 directions: Sequence[str] | None = None) -> bm.Suite:
    """``suite`` with only the cases whose name matches one of ``case_globs`` and whose direction
    is in ``directions`` (None: no restriction)."""
    cases = tuple(c for c in suite.cases if (not case_globs or any(fnmatch.fnmatch(c.name, g) for g in case_globs))
                  and (not directions or c.direction in directions))
    if not cases:
        raise ValueError(f"no {suite.name}-suite case matches {list(case_globs or [])} in the directions "
                         f"{list(directions or ENV_IDS.values())}; case names look like {suite.cases[0].name!r}")
    return dataclasses.replace(suite, cases=cases)


def check_specs(specs: Sequence[str]) -> dict[str, str]:
    """Policy name -> spec, the conservative reference first; ValueError on an unknown or doubled one."""
    named: dict[str, str] = {}
    for spec in specs:
        name = bm.spec_name(spec)
        if not (Path(spec).exists() or spec in baselines.available()):
            raise ValueError(f"{spec!r} is neither a baseline ({', '.join(baselines.available())}) "
                             "nor an existing path")
        if name in named:
            raise ValueError(f"two policies are named {name!r}")
        named[name] = spec
    if bm.REFERENCE_POLICY not in named:
        named = {bm.REFERENCE_POLICY: bm.REFERENCE_POLICY, **named}
    return named


def run(specs: Mapping[str, Any], out: Path, suite: str = "test", seeds: int | None = None,
        case_globs: Sequence[str] | None = None, workers: int | None = None, progress: bool = True,
        directions: Sequence[str] | None = None, ray_address: str | None = None) -> dict:
    """Run ``specs`` (name -> spec) on the suite (optionally a subset of its cases, see
    :func:`select_cases`), write the report into ``out`` and print its tables; returns the report.
    ``ray_address``: the episodes run as Ray tasks there (:func:`agents.distributed.run_suite_on_ray`,
    the same report) instead of in a process pool."""
    the_suite = select_cases(bm.get_suite(suite, seeds), case_globs, directions)
    print(f"{the_suite.name} suite: {len(the_suite.cases)} cases, {the_suite.episodes()} episodes per policy, "
          f"{len(specs)} policies" + (f", on Ray ({ray_address})" if ray_address else ""), flush=True)
    if ray_address:
        if workers is not None:
            raise ValueError("--workers sets the process pool; with --ray the cluster's CPUs run the episodes")
        from .distributed import run_suite_on_ray  # Ray loads here only

        report = run_suite_on_ray(dict(specs), the_suite, progress=progress, address=ray_address)
    else:
        report = bm.run_suite(dict(specs), the_suite, workers=workers, progress=progress, resolver=RESOLVER)
    paths = bm.write_report(report, out)
    print(bm.markdown(report))
    print("wrote " + ", ".join(str(p) for p in paths.values()), flush=True)
    return report


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agents.benchmark", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--benchmark", nargs="+", required=True, metavar="POLICY",
                   help="baseline names (conservative, high_performance, blended) and/or saved agent paths")
    p.add_argument("--suite", choices=bm.SUITES, default="test",
                   help="test (reported figures only) or validation (selection and tuning); default test")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"episodes per stochastic case (default {bm.DEFAULT_EPISODES})")
    p.add_argument("--cases", nargs="+", default=None, metavar="GLOB",
                   help="only the cases matching these globs, e.g. 'positive/*' or '*/thesis_*/nominal'")
    p.add_argument("--out", default=None, help="output directory (default runs/benchmark_<suite>)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all available cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the episodes on Ray: local, auto or ray://host:port (needs the distributed extra)")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "agents.benchmark") -> int:
    """``--benchmark POLICY ... [--suite] [--seeds] [--cases] [--out] [--workers]``; 2 on a user error."""
    args = parser().parse_args(argv)
    try:
        specs = check_specs(args.benchmark)
        out = Path(args.out) if args.out else Path("runs") / f"benchmark_{args.suite}"
        run(specs, out, args.suite, args.seeds, args.cases, args.workers, progress=not args.no_progress,
            ray_address=args.ray)
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
