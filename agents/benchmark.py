"""Run the benchmark suites (:mod:`svdp_gym.benchmark`) on baselines and saved agents.

    python -c "import agents.benchmark as b; b.main(['--benchmark', 'conservative', 'high_performance'])"
    ... main(['--benchmark', 'high_performance', 'agents/trained/sac_SvDP-Positive-v0.zip', '--suite', 'validation'])

A policy is a baseline name (``conservative``, ``high_performance``, ``blended``) or the path
of a saved agent (its zip, json or run directory). Each applies to the ids it exists for:
``blended`` to the full id only, an agent to the id it was trained on; other cases are n/a.
The conservative baseline is always run, since the aggregate is relative to it.
Writes ``OUT/benchmark.json``, ``benchmark.md`` and ``benchmark.png`` and prints the table.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import baselines  # imported here, so that the forked benchmark workers inherit it (scipy takes seconds)
from svdp_gym import benchmark as bm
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


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agents.benchmark", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--benchmark", nargs="+", required=True, metavar="POLICY",
                   help="baseline names (conservative, high_performance, blended) and/or saved agent paths")
    p.add_argument("--suite", choices=bm.SUITES, default="test",
                   help="test (reported figures only) or validation (selection and tuning); default test")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"episodes per stochastic case (default {bm.DEFAULT_EPISODES})")
    p.add_argument("--out", default=None, help="output directory (default runs/benchmark_<suite>)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all available cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    specs: dict[str, Any] = {}
    for spec in args.benchmark:
        name = bm.spec_name(spec)
        if not (Path(spec).exists() or spec in _baseline_names()):
            print(f"agents.benchmark: {spec!r} is neither a baseline ({', '.join(_baseline_names())}) "
                  "nor an existing path", file=sys.stderr)
            return 2
        if name in specs:
            print(f"agents.benchmark: two policies are named {name!r}", file=sys.stderr)
            return 2
        specs[name] = spec
    if bm.REFERENCE_POLICY not in specs:
        specs = {bm.REFERENCE_POLICY: bm.REFERENCE_POLICY, **specs}
    out = Path(args.out) if args.out else Path("runs") / f"benchmark_{args.suite}"
    report = bm.run_suite(specs, suite=args.suite, seeds=args.seeds, workers=args.workers,
                          progress=not args.no_progress, resolver=RESOLVER)
    paths = bm.write_report(report, out)
    print(bm.markdown(report))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _baseline_names() -> list[str]:
    return baselines.available()


if __name__ == "__main__":
    sys.exit(main())
