"""The choice of a sweep's sample: on the validation suite only, among samples whose every seed finished."""
from __future__ import annotations

from typing import Mapping, Sequence

from .trials import Plan


def select_sample(plan: Plan, trials: Sequence[dict], validation: Mapping[str, dict], seeds: Sequence[int]) -> dict:
    """The sample with the lowest mean validation ratio over its seeds, among those whose every seed
    finished. Only the validation suite is looked at."""
    scores = {}
    for j in range(len(plan.samples)):
        mine = [t for t in trials if t["sample"] == j]
        if len(mine) == len(seeds) and all(t["status"] == "finished" for t in mine):
            scores[j] = sum(validation[t["name"]]["ratio"] for t in mine) / len(mine)
    if not scores:
        raise RuntimeError("no sample has all its seeds finished, so none can be selected")
    best = min(scores, key=scores.get)
    return {"sample": best, "hyperparams": dict(plan.samples[best]), "validation_ratio_mean_over_seeds": scores[best],
            "scores": {str(j): s for j, s in scores.items()},
            "rule": "lowest mean over seeds of the validation-suite ratio; the test suite is run on this sample only"}
