"""Wall time of one suite run, process pool against batched, side by side in one run.

    python benchmarks/suite_speed.py                                   # test suite, positive id, both baselines
    python benchmarks/suite_speed.py --suite validation --cases 'positive/*' --episodes 3 --workers 2

Runs the same policies on the same cases twice, ``run_suite(..., workers=W)`` (the pool, one
episode per task) and ``run_suite(..., workers=W, batched=True)`` (all seeds of a case in one
batched env), prints both wall times, their ratio and whether the two reports are equal.
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import time

from agents.resolver import RESOLVER
from svdp_gym import protocol as bm


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--suite", choices=bm.SUITES, default="test")
    p.add_argument("--cases", nargs="+", default=["positive/*"], help="fnmatch globs of case names")
    p.add_argument("--episodes", type=int, default=None, help="episodes per stochastic case (default 10)")
    p.add_argument("--policies", nargs="+", default=["conservative", "high_performance"],
                   help="baselines and/or saved agent paths")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    whole = bm.get_suite(args.suite, args.episodes)
    suite = dataclasses.replace(whole, cases=tuple(c for c in whole.cases
                                                   if any(fnmatch.fnmatchcase(c.name, g) for g in args.cases)))
    print(f"{suite.name} suite {args.cases}: {len(suite.cases)} cases, {suite.episodes()} episodes per policy, "
          f"{len(args.policies)} policies, {args.workers} workers", flush=True)
    reports, times = {}, {}
    for mode in ("pool", "batched"):
        t0 = time.perf_counter()
        reports[mode] = bm.run_suite(args.policies, suite, workers=args.workers, progress=False, resolver=RESOLVER,
                                     batched=mode == "batched")
        times[mode] = time.perf_counter() - t0
        print(f"{mode:8s} {times[mode]:8.1f} s", flush=True)
    print(f"batched / pool: {times['batched'] / times['pool']:.2f}; reports equal: {reports['pool'] == reports['batched']}")


if __name__ == "__main__":
    main()
