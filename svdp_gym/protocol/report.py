"""The suite report: per-case statistics with bootstrap intervals, the aggregate, and its writers
(JSON, Markdown, a plot)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from svdp_gym.protocol.suites import (
    BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, METRICS, REFERENCE_POLICY, SEED_RANGES, Case, Suite, get_suite,
)


# ----------------------------------------------------------------------------- statistics


def bootstrap_ci(values: Sequence[float], n_resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED,
                 confidence: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values``; [x, x] for a single value."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {x.shape}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(n_resamples), x.size))].mean(axis=1)
    alpha = 0.5 * (1.0 - confidence)
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def summarize(values: Sequence[float], n_resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> dict:
    """{"mean", "ci95", "n"} of one metric over a case's episodes."""
    lo, hi = bootstrap_ci(values, n_resamples, seed)
    return {"mean": float(np.mean(values)), "ci95": [lo, hi], "n": len(values)}


def ratio_geomean(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], n_resamples: int = BOOTSTRAP_RESAMPLES,
                  seed: int = BOOTSTRAP_SEED) -> dict:
    """Geometric mean over cases of mean(policy) / mean(reference), with a stratified bootstrap.

    ``pairs``: per case the policy's and the reference's per-seed values on the same seeds.
    Each resample draws seed indices with replacement within every case (the same indices
    for both, so the pairing by seed is kept) and recomputes the geometric mean.
    """
    if not pairs:
        raise ValueError("pairs must not be empty")
    rng = np.random.default_rng(seed)
    logs = np.zeros(int(n_resamples))
    point = 0.0
    for policy_values, reference_values in pairs:
        p = np.asarray(policy_values, dtype=np.float64)
        r = np.asarray(reference_values, dtype=np.float64)
        if p.shape != r.shape or p.ndim != 1 or p.size == 0:
            raise ValueError(f"each pair must hold two equal-length 1-D value lists, got {p.shape} and {r.shape}")
        point += math.log(p.mean() / r.mean())
        idx = rng.integers(0, p.size, size=(int(n_resamples), p.size))
        logs += np.log(p[idx].mean(axis=1) / r[idx].mean(axis=1))
    k = len(pairs)
    lo, hi = np.quantile(np.exp(logs / k), [0.025, 0.975])
    return {"mean": math.exp(point / k), "ci95": [float(lo), float(hi)], "n": k}



def build_report(the_suite: Suite, named: Sequence[tuple[str, Any]], results: Mapping[tuple[int, int, int], dict | None],
                 reference: str = REFERENCE_POLICY, n_resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """The JSON-ready report from per-episode metrics keyed by (policy index, case index, seed)."""
    cases = the_suite.cases
    report: dict[str, Any] = {
        "suite": the_suite.name,
        "purpose": the_suite.purpose,
        "protocol": {
            "seed_ranges": {k: [r.start, r.stop] for k, r in SEED_RANGES.items()},
            "bootstrap": {"resamples": int(n_resamples), "seed": BOOTSTRAP_SEED, "interval": "percentile, 95 %"},
            "aggregate": f"geometric mean over cases of mean rms velocity error / {reference}'s",
        },
        "cases": {c.name: {"env_id": c.env_id, "condition": c.condition, "thesis": c.thesis, "seeds": list(c.seeds),
                           "trajectory": {"name": c.trajectory.name, **c.trajectory.description}} for c in cases},
        "policies": {},
    }
    per_seed: dict[str, dict[str, list[dict] | None]] = {}
    for p, (name, spec) in enumerate(named):
        entry: dict[str, Any] = {"spec": os.fspath(spec) if isinstance(spec, (str, os.PathLike)) else repr(spec),
                                 "cases": {}}
        per_seed[name] = {}
        for c, case in enumerate(cases):
            episodes = [results[(p, c, s)] for s in case.seeds]
            if any(e is None for e in episodes):
                entry["cases"][case.name] = {"metrics": None, "applicable": False}
                per_seed[name][case.name] = None
                continue
            metrics = {k: summarize([e[k] for e in episodes], n_resamples) for k in METRICS}
            entry["cases"][case.name] = {
                "metrics": metrics,
                "any_terminated": any(e["terminated"] > 0 for e in episodes),
                "episodes": [{"seed": s, **e} for s, e in zip(case.seeds, episodes)],
            }
            per_seed[name][case.name] = episodes
        report["policies"][name] = entry
    for name in report["policies"]:
        report["policies"][name]["aggregate"] = _aggregate(name, per_seed, cases, reference, n_resamples)
    return report


def _aggregate(name: str, per_seed: Mapping[str, Mapping[str, list[dict] | None]], cases: Sequence[Case],
               reference: str, n_resamples: int) -> dict:
    mine = per_seed[name]
    applicable = [c for c in cases if mine[c.name] is not None]
    out: dict[str, Any] = {
        "reference": reference,
        "cases": len(applicable),
        "cases_terminated": sum(any(e["terminated"] > 0 for e in mine[c.name]) for c in applicable),
        "rms_velocity_error_ratio_geomean": None,
        "held_out_rms_velocity_error_ratio_geomean": None,
        "thesis_rms_velocity_error_ratio_geomean": None,
    }
    if reference not in per_seed:
        out["note"] = f"{reference!r} was not run, so there is no ratio"
        return out
    key = "rms_velocity_error_mm_s"
    both = [c for c in applicable if per_seed[reference][c.name] is not None]
    pairs = {c.name: ([e[key] for e in mine[c.name]], [e[key] for e in per_seed[reference][c.name]]) for c in both}
    if pairs:
        out["rms_velocity_error_ratio_geomean"] = ratio_geomean(list(pairs.values()), n_resamples)
    for key, subset in (("held_out", [c for c in both if not c.thesis]), ("thesis", [c for c in both if c.thesis])):
        if subset:
            out[f"{key}_rms_velocity_error_ratio_geomean"] = ratio_geomean([pairs[c.name] for c in subset], n_resamples)
    return out


# ----------------------------------------------------------------------------- writers


def write_json(report: Mapping, path: str | os.PathLike) -> Path:
    """``{"suite", "policies": {name: {"cases": {case: {"metrics": {metric: {"mean", "ci95", "n"}}}},
    "aggregate"}}}`` plus the case definitions and the protocol, indented."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    return path


def format_stat(stat: Mapping | None, digits: int = 2) -> str:
    """A ``{"mean", "ci95", "n"}`` statistic as ``mean [lo, hi]`` (the mean alone for one value), or n/a."""
    if stat is None:
        return "n/a"
    lo, hi = stat["ci95"]
    if stat["n"] == 1 or lo == hi:
        return f"{stat['mean']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


_COLUMNS = (("rms_velocity_error_mm_s", "rms v err [mm/s]", 2), ("rms_position_error_mm", "rms x err [mm]", 2),
            ("rms_dwell_position_error_mm", "at rest x err [mm]", 2),
            ("time_above_limit_s", "t > 25 bar [s]", 3), ("max_limit_excess_bar", "max excess [bar]", 2),
            ("valve_throttled_energy_j", "valve E [J]", 0), ("hydraulic_energy_j", "pump E [J]", 0))


def reduction(report: Mapping) -> str | None:
    """How a report falls short of its named suite on the ids it ran (fewer cases or seeds), or None."""
    try:
        whole = get_suite(report["suite"])
    except ValueError:
        return None
    ids = {case["env_id"] for case in report["cases"].values()}
    full = {c.name: len(c.seeds) for c in whole.cases if c.env_id in ids}
    ran = {name: len(case["seeds"]) for name, case in report["cases"].items()}
    notes = []
    if set(ran) != set(full):
        notes.append(f"{len(ran)} of the suite's {len(full)} cases of {', '.join(sorted(ids))}")
    fewer = sorted({n for name, n in ran.items() if name in full and n < full[name]})
    if fewer:
        notes.append(f"{'/'.join(map(str, fewer))} of {max(full.values())} seeds per stochastic case")
    return ", ".join(notes) or None


def markdown(report: Mapping) -> str:
    """Readable tables: the aggregate, rms velocity error per case and policy, then per-policy details."""
    from svdp_gym.protocol.rollout import format_table

    policies = report["policies"]
    purpose = report.get("purpose")
    lines = [f"# Benchmark: {report['suite']} suite" + (f", for {purpose}" if purpose else ""), "",
             "Mean over the case's episodes with the 95 % bootstrap interval in brackets (none for a single, "
             "deterministic episode); n/a: the policy does not exist for that id.", ""]
    reduced = reduction(report)
    if reduced:
        lines += [f"**Reduced run**: {reduced}; not the suite's figure.", ""]
    lines += ["## Aggregate", ""]
    rows = []
    for name, entry in policies.items():
        agg = entry["aggregate"]
        rows.append({"policy": name, "all": format_stat(agg["rms_velocity_error_ratio_geomean"], 3),
                     "thesis": format_stat(agg.get("thesis_rms_velocity_error_ratio_geomean"), 3),
                     "held": format_stat(agg["held_out_rms_velocity_error_ratio_geomean"], 3),
                     "cases": str(agg["cases"]), "term": str(agg["cases_terminated"])})
    ref_name = next(iter(policies.values()))["aggregate"]["reference"] if policies else REFERENCE_POLICY
    lines.append(format_table(rows, [("policy", "policy"), ("all", f"rms v err / {ref_name} (geo. mean, all cases)"),
                                     ("thesis", "same, thesis cases"), ("held", "same, other cases"),
                                     ("cases", "cases"),
                                     ("term", "cases with a termination")]))
    lines += ["", "## rms velocity error [mm/s] per case", ""]
    rows = []
    for case in report["cases"]:
        row = {"case": case}
        for name, entry in policies.items():
            row[name] = format_stat(entry["cases"][case]["metrics"] and entry["cases"][case]["metrics"]["rms_velocity_error_mm_s"])
        rows.append(row)
    lines.append(format_table(rows, [("case", "case")] + [(n, n) for n in policies]))
    for name, entry in policies.items():
        lines += ["", f"## {name}", ""]
        rows = []
        for case, data in entry["cases"].items():
            m = data["metrics"]
            row = {"case": case, "term": "n/a" if m is None else ("yes" if data["any_terminated"] else "no")}
            for key, _, digits in _COLUMNS:
                row[key] = "n/a" if m is None else format_stat(m.get(key), digits)  # older reports lack some
            rows.append(row)
        lines.append(format_table(rows, [("case", "case")] + [(k, h) for k, h, _ in _COLUMNS] + [("term", "terminated")]))
    return "\n".join(lines) + "\n"


def write_markdown(report: Mapping, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(markdown(report))
    return path


def plot_report(report: Mapping, path: str | os.PathLike) -> Path:
    """Per-case rms velocity error (log scale) with its 95 % interval, one marker series per policy."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cases = list(report["cases"])
    policies = report["policies"]
    fig = Figure(figsize=(9, 1.5 + 0.26 * len(cases)), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    k = max(len(policies), 1)
    for i, (name, entry) in enumerate(policies.items()):
        ys, xs, lo, hi = [], [], [], []
        for j, case in enumerate(cases):
            m = entry["cases"][case]["metrics"]
            if m is None:
                continue
            stat = m["rms_velocity_error_mm_s"]
            ys.append(j + (i - (k - 1) / 2) * 0.8 / k)
            xs.append(stat["mean"])
            lo.append(stat["mean"] - stat["ci95"][0])
            hi.append(stat["ci95"][1] - stat["mean"])
        ax.errorbar(xs, ys, xerr=[lo, hi], fmt="o", ms=3.5, lw=1, capsize=2, color=f"C{i % 10}", label=name)
    ax.set_yticks(range(len(cases)), cases, fontsize=7)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("rms velocity error [mm/s] (mean, 95 % bootstrap interval)")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{report['suite']} suite")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def write_report(report: Mapping, out_dir: str | os.PathLike) -> dict[str, Path]:
    """benchmark.json, benchmark.md and benchmark.png in ``out_dir``."""
    out = Path(out_dir)
    return {"json": write_json(report, out / "benchmark.json"), "md": write_markdown(report, out / "benchmark.md"),
            "png": plot_report(report, out / "benchmark.png")}
