"""The learning-curve table of docs/agents.md: the periodic validation-sample aggregate against
agent steps and wall time, from training runs' ``evaluations.csv``
(:class:`agents.periodic_evaluation.PeriodicEvaluation`).

    python tools/learning_curves.py "SAC positive=agents/trained/sac_SvDP-Positive-v0/evaluations/*.csv" \\
        "PPO batched positive=agents/trained/learning_curves/ppo_batched_SvDP-Positive-v0/*.csv" --points 8

Each argument is ``label=glob`` (one csv per training seed: ``seed_<k>.csv``, or a run folder's
``evaluations.csv``, named by its folder). A row per evaluation step (at most
``--points`` of them, spread evenly in log steps, the last always kept) gives the seeds' mean
wall time since the run's start, each seed's sample aggregate (geometric mean over the sample's
cases of the rms velocity error over the conservative set's; ``*``: the sample went above 25 bar,
which bars the checkpoint from ``best_model.zip`` where the better thesis set stays below) and
their median. Seeds evaluated
at other steps are matched on the step count; a seed without that step shows "-".
"""
from __future__ import annotations

import argparse
import glob
import math
import statistics
import sys
from pathlib import Path
from typing import Sequence

from agents.learning_curve import read_curve


def by_step(path: str | Path) -> dict[int, tuple[float, float, bool]]:
    """step -> (wall s, sample ratio, whether the sample went above 25 bar) of one ``evaluations.csv``."""
    curve = read_curve(path)
    return {step: (wall, ratio, above > 0.0) for step, wall, ratio, above in
            zip(curve["timesteps"], curve["wall_s"], curve["ratio"], curve["time_above_limit_s"])}


def pick_steps(steps: Sequence[int], points: int) -> list[int]:
    """At most ``points`` of the sorted ``steps``, about evenly spaced in log steps, the last kept."""
    steps = sorted(set(steps))
    if points < 2:
        raise ValueError(f"points must be >= 2, got {points}")
    if len(steps) <= points:
        return steps
    lo, hi = math.log(steps[0]), math.log(steps[-1])
    chosen = {min(steps, key=lambda s: abs(math.log(s) - (lo + (hi - lo) * i / (points - 1)))) for i in range(points)}
    return sorted(chosen | {steps[-1]})


def _name(path: Path) -> str:
    """A seed's column: the file's stem, or its folder's name for a run folder's ``evaluations.csv``."""
    return path.parent.name if path.stem == "evaluations" else path.stem


def table(label: str, paths: Sequence[str], points: int) -> str:
    """The Markdown rows of one label's runs."""
    curves = {_name(Path(p)): by_step(p) for p in sorted(paths)}
    if not curves:
        raise ValueError(f"{label}: no evaluations.csv matched")
    steps = pick_steps([s for c in curves.values() for s in c], points)
    head = f"| {label}: agent steps | wall s (mean) | " + " | ".join(curves) + " | median |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for s in steps:
        here = [c[s] for c in curves.values() if s in c]
        cells = [f"{c[s][1]:.3f}" + ("*" if c[s][2] else "") if s in c else "-" for c in curves.values()]
        lines.append(f"| {s:,} | {statistics.mean(h[0] for h in here):.0f} | " + " | ".join(cells)
                     + f" | {statistics.median(h[1] for h in here):.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="learning_curves", description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="LABEL=GLOB", help="a label and the glob of its seeds' csv files")
    p.add_argument("--points", type=int, default=8, help="evaluation steps shown per label (default 8)")
    args = p.parse_args(argv)
    try:
        for spec in args.runs:
            label, sep, pattern = spec.partition("=")
            if not sep:
                raise ValueError(f"runs must be LABEL=GLOB, got {spec!r}")
            print(table(label, glob.glob(pattern), args.points))
    except (OSError, ValueError, KeyError) as exc:
        print(f"learning_curves: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
