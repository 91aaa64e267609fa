"""The agents' targets, checked on a benchmark report (docs/agents.md, "Targets").

    python -m svdp_app.targets agents/trained/<agent>/benchmark.json
    python -m svdp_app.targets runs/x/benchmark.json --agent agent --markdown

Per direction of the report, the agent against the conservative baseline and against the
high-performance one (``blended`` on the full id, ``high_performance`` elsewhere):

1. lower mean rms velocity error than conservative in every case;
2. lower than high-performance on the aggregate of the cases with sensor noise
   (``sensor_noise`` and ``both``), and at most 1.5 times its error on every nominal case;
   the stretch goal: lower on the nominal aggregate too;
3. no more mean time above 25 bar than high-performance in any case;
4. no more mean valve-throttled energy than high-performance's plus 50 % in any case.

Aggregates are geometric means over cases of the ratio of mean rms velocity errors, with the
stratified bootstrap of :func:`svdp_gym.protocol.ratio_geomean` (pairs by seed). Only reads
the report: which suite it comes from is the caller's business (the README's figures are the
test suite's).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from svdp_gym import protocol as bm
from svdp_gym.constants import ENV_IDS

NOMINAL_FACTOR = 1.5
"""Target 2: the agent's rms velocity error at most this times high-performance's on each nominal case."""
ENERGY_FACTOR = 1.5
"""Target 4: the agent's valve-throttled energy at most this times high-performance's in each case."""
NOISY_CONDITIONS = ("sensor_noise", "both")
VELOCITY = "rms_velocity_error_mm_s"


def high_performance_of(direction: str) -> str:
    """The comparator of target 2-4: the blend on the full id (thesis section 7.4), else the HP set."""
    return "blended" if direction == "full" else "high_performance"


def _direction(report: Mapping, case: str) -> str:
    return ENV_IDS[report["cases"][case]["env_id"]]


def _per_seed(report: Mapping, policy: str, case: str, metric: str) -> list[float]:
    return [e[metric] for e in report["policies"][policy]["cases"][case]["episodes"]]


def _mean(report: Mapping, policy: str, case: str, metric: str) -> float:
    return report["policies"][policy]["cases"][case]["metrics"][metric]["mean"]


def _applies(report: Mapping, policy: str, case: str) -> bool:
    entry = report["policies"].get(policy, {}).get("cases", {}).get(case)
    return bool(entry) and entry.get("metrics") is not None


def _geomean(report: Mapping, agent: str, other: str, cases: Sequence[str]) -> dict | None:
    pairs = [(_per_seed(report, agent, c, VELOCITY), _per_seed(report, other, c, VELOCITY)) for c in cases]
    return bm.ratio_geomean(pairs) if pairs else None


def check_direction(report: Mapping, agent: str, direction: str) -> dict[str, Any]:
    """The four targets for ``agent`` on the report's cases of ``direction``."""
    hp = high_performance_of(direction)
    cases = [c for c in report["cases"] if _direction(report, c) == direction
             and all(_applies(report, p, c) for p in (agent, bm.REFERENCE_POLICY, hp))]
    if not cases:
        raise ValueError(f"the report has no {direction} case where {agent!r}, {bm.REFERENCE_POLICY!r} and "
                         f"{hp!r} all ran")
    condition = {c: report["cases"][c]["condition"] for c in cases}
    rows = []
    for c in cases:
        v = {p: _mean(report, p, c, VELOCITY) for p in (agent, bm.REFERENCE_POLICY, hp)}
        above = {p: _mean(report, p, c, "time_above_limit_s") for p in (agent, hp)}
        valve = {p: _mean(report, p, c, "valve_throttled_energy_j") for p in (agent, hp)}
        rows.append({
            "case": c, "condition": condition[c],
            "rms_velocity_error_mm_s": {"agent": v[agent], "conservative": v[bm.REFERENCE_POLICY], "hp": v[hp]},
            "agent_ci95": report["policies"][agent]["cases"][c]["metrics"][VELOCITY]["ci95"],
            "beats_conservative": v[agent] < v[bm.REFERENCE_POLICY],
            "ratio_to_hp": v[agent] / v[hp],
            "time_above_limit_s": {"agent": above[agent], "hp": above[hp]},
            "limit_ok": above[agent] <= above[hp],
            "valve_throttled_energy_j": {"agent": valve[agent], "hp": valve[hp]},
            "energy_ok": valve[agent] <= ENERGY_FACTOR * valve[hp],
        })
    noisy = [c for c in cases if condition[c] in NOISY_CONDITIONS]
    nominal = [c for c in cases if condition[c] == "nominal"]
    noisy_agg = _geomean(report, agent, hp, noisy)
    nominal_agg = _geomean(report, agent, hp, nominal)
    worst_nominal = max((r for r in rows if r["condition"] == "nominal"), key=lambda r: r["ratio_to_hp"], default=None)
    targets = {
        "beat_conservative_every_case": {
            "met": all(r["beats_conservative"] for r in rows),
            "cases_beaten": sum(r["beats_conservative"] for r in rows), "cases": len(rows),
            "vs_conservative": _geomean(report, agent, bm.REFERENCE_POLICY, cases)},
        "beat_hp_on_noise_aggregate": {"met": noisy_agg is not None and noisy_agg["mean"] < 1.0,
                                       "ratio": noisy_agg, "cases": len(noisy)},
        "within_1.5x_hp_every_nominal_case": {
            "met": all(r["ratio_to_hp"] <= NOMINAL_FACTOR for r in rows if r["condition"] == "nominal"),
            "worst_case": worst_nominal["case"] if worst_nominal else None,
            "worst_ratio": worst_nominal["ratio_to_hp"] if worst_nominal else None,
            "cases_within": sum(r["ratio_to_hp"] <= NOMINAL_FACTOR for r in rows if r["condition"] == "nominal"),
            "cases": len(nominal)},
        "stretch_beat_hp_on_nominal_aggregate": {"met": nominal_agg is not None and nominal_agg["mean"] < 1.0,
                                                 "ratio": nominal_agg, "cases": len(nominal)},
        "time_above_limit_at_most_hp": {"met": all(r["limit_ok"] for r in rows),
                                        "cases_ok": sum(r["limit_ok"] for r in rows), "cases": len(rows)},
        "valve_energy_at_most_hp_plus_50pct": {"met": all(r["energy_ok"] for r in rows),
                                               "cases_ok": sum(r["energy_ok"] for r in rows), "cases": len(rows)},
    }
    return {"direction": direction, "agent": agent, "hp": hp, "targets": targets, "cases": rows}


def agent_names(report: Mapping) -> list[str]:
    """The report's policies that are not baselines."""
    return [p for p in report["policies"] if p not in ("conservative", "high_performance", "blended")]


def check(report: Mapping, agent: str | None = None) -> list[dict[str, Any]]:
    """:func:`check_direction` for every direction where ``agent`` (default: the report's only
    non-baseline policy) ran."""
    names = agent_names(report)
    if agent is None:
        if len(names) != 1:
            raise ValueError(f"agent must name one of the report's agents {names}")
        agent = names[0]
    if agent not in report["policies"]:
        raise ValueError(f"agent {agent!r} is not in the report (policies: {sorted(report['policies'])})")
    directions = sorted({_direction(report, c) for c in report["cases"] if _applies(report, agent, c)})
    return [check_direction(report, agent, d) for d in directions]


def _ratio(stat: Mapping | None) -> str:
    return "n/a" if stat is None else f"{stat['mean']:.3f} [{stat['ci95'][0]:.3f}, {stat['ci95'][1]:.3f}]"


def markdown(result: Mapping) -> str:
    """The targets of one direction, then the per-case figures, as Markdown."""
    t, hp = result["targets"], result["hp"]
    mark = {True: "met", False: "**missed**"}
    b, n, w = t["beat_conservative_every_case"], t["beat_hp_on_noise_aggregate"], t["within_1.5x_hp_every_nominal_case"]
    s, lim, e = t["stretch_beat_hp_on_nominal_aggregate"], t["time_above_limit_at_most_hp"], \
        t["valve_energy_at_most_hp_plus_50pct"]
    lines = [
        f"{result['direction']}: {result['agent']} against conservative and {hp}",
        "",
        "| target | result | figure |",
        "|---|---|---|",
        f"| beat conservative in every case | {mark[b['met']]} | {b['cases_beaten']} of {b['cases']} cases; "
        f"aggregate {_ratio(b['vs_conservative'])} of conservative |",
        f"| beat {hp} on the sensor-noise aggregate | {mark[n['met']]} | {_ratio(n['ratio'])} of {hp} "
        f"({n['cases']} cases) |",
        f"| within {NOMINAL_FACTOR}x of {hp} on every nominal case | {mark[w['met']]} | {w['cases_within']} of "
        f"{w['cases']}" + (f"; worst {w['worst_ratio']:.2f}x ({w['worst_case']})" if w["worst_case"] else "") + " |",
        f"| stretch: beat {hp} on the nominal aggregate | {mark[s['met']]} | {_ratio(s['ratio'])} of {hp} |",
        f"| time above 25 bar at most {hp}'s | {mark[lim['met']]} | {lim['cases_ok']} of {lim['cases']} cases |",
        f"| valve-throttled energy at most {hp}'s + 50 % | {mark[e['met']]} | {e['cases_ok']} of {e['cases']} cases |",
        "",
        f"| case | rms v err agent [mm/s] | conservative | {hp} | agent / {hp} | s above 25 bar agent / {hp} "
        f"| valve J agent / {hp} |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["cases"]:
        v, lo, hi = r["rms_velocity_error_mm_s"], *r["agent_ci95"]
        lines.append(f"| {r['case']} | {v['agent']:.2f} [{lo:.2f}, {hi:.2f}] | {v['conservative']:.2f} | {v['hp']:.2f} "
                     f"| {r['ratio_to_hp']:.2f} | {r['time_above_limit_s']['agent']:.3f} / "
                     f"{r['time_above_limit_s']['hp']:.3f} | {r['valve_throttled_energy_j']['agent']:.1f} / "
                     f"{r['valve_throttled_energy_j']['hp']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="svdp_app.targets", description=__doc__.split("\n\n")[0])
    p.add_argument("report", help="a benchmark.json (train.py --benchmark, the main job's run folder)")
    p.add_argument("--agent", default=None, help="the agent's name in the report (default: its only agent)")
    p.add_argument("--json", default=None, help="also write the results to this file")
    args = p.parse_args(argv)
    try:
        report = json.loads(Path(args.report).read_text())
        results = check(report, args.agent)
    except (OSError, json.JSONDecodeError, KeyError, ValueError) as exc:
        print(f"svdp_app.targets: error: {exc}", file=sys.stderr)
        return 2
    print(f"{report.get('suite', '?')} suite, {args.report}\n")
    for result in results:
        print(markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
