"""Issue 19's six targets, judged on a benchmark report (docs/agents.md, "Targets").

    python -m svdp_app.targets agents/trained/<agent>/benchmark.json
    python -m svdp_app.targets runs/<main job>/benchmark.json      # also target 6

Per direction of the report, with ``hp`` the high-performance set (the blend on the full id,
thesis section 7.4) and, per case, the *better* thesis set: of conservative and ``hp`` the one
with the lower mean rms velocity error (target 1) or with less time above 25 bar, then the
smaller maximum excess (target 2):

1. in every case the agent's mean rms velocity error is below the better set's; stretch: the
   geometric mean over cases of agent / better set at most :data:`STRETCH_RATIO`;
2. in every case no more time above 25 bar than the better set and no larger maximum excess;
3. in every case throttled energy (valve and relief) at most ``hp``'s plus :data:`ENERGY_MARGIN_J`;
4. every training seed (``report["training_seeds"]``, what :mod:`svdp_app.ship` writes) beats
   conservative in every case;
5. at rest: in every case with a dwell the agent's mean ``rms_dwell_position_error_mm`` (over
   the periods whose reference velocity and acceleration are exactly 0,
   :func:`svdp_gym.task.reward.at_rest`) at most conservative's, and no termination (end stop)
   in any case where conservative has none;
6. the main job (``python train.py`` on its defaults) beats conservative in every case and ran,
   training plus its test suite, in under :data:`JOB_WALL_S` s (its run folder's files).

A case has a dwell where conservative's episodes spent time at rest in the window (or measured
an error there), so that a case whose conservative episodes ended before the dwell does not
hold the agent to 0 mm. A target whose figures the report lacks is "not judged" (``met``
None), with a note: reports written before the suites recorded the relief valve's energy or
the dwell figures, and directions without a dwell, judge targets 3 and 5 on what they have
(target 5 then on its terminations only). Aggregates are geometric means of the ratio of mean
rms velocity errors, with the stratified bootstrap of :func:`svdp_gym.protocol.ratio_geomean`
(pairs by seed); the interval over training seeds is the bootstrap of the seeds' aggregates.
Only reads the report: which suite it comes from is the caller's business.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from svdp_gym import protocol as bm
from svdp_gym.constants import ENV_IDS

STRETCH_RATIO = 0.5
"""Target 1's stretch: the aggregate over cases of agent / case-by-case better set at most this."""
ENERGY_MARGIN_J = 1.0
"""Target 3: throttled energy per episode at most the HP set's plus this [J]."""
JOB_WALL_S = 600.0
"""Target 6: the main job's wall time (training and its test suite) below this [s]."""
VELOCITY = "rms_velocity_error_mm_s"
THROTTLED = ("valve_throttled_energy_j", "relief_throttled_energy_j")
"""Target 3's energies; reports from before the suites recorded the relief valve's hold the first only."""
DWELL_POSITION = "rms_dwell_position_error_mm"
"""Target 5's figure."""
DWELL_DURATION = "dwell_duration_s"
"""Target 5's cases: those where conservative's episodes spend time at rest in the window."""
LIMIT_TOL_S, LIMIT_TOL_BAR = 1e-9, 1e-6
"""Rounding allowed on target 2 (as the checkpoint selection's)."""
BASELINES = ("conservative", "high_performance", "blended")


def high_performance_of(direction: str) -> str:
    """The HP comparator: the blend on the full id (thesis section 7.4), else the HP set."""
    return "blended" if direction == "full" else "high_performance"


def _direction(report: Mapping, case: str) -> str:
    return ENV_IDS[report["cases"][case]["env_id"]]


def _episodes(report: Mapping, policy: str, case: str) -> list[dict]:
    return report["policies"][policy]["cases"][case]["episodes"]


def _per_seed(report: Mapping, policy: str, case: str, metric: str = VELOCITY) -> list[float]:
    return [e[metric] for e in _episodes(report, policy, case)]


def _mean(report: Mapping, policy: str, case: str, metric: str) -> float:
    return float(np.mean(_per_seed(report, policy, case, metric)))


def _applies(report: Mapping, policy: str, case: str) -> bool:
    entry = report["policies"].get(policy, {}).get("cases", {}).get(case)
    return bool(entry) and entry.get("metrics") is not None


def _has(report: Mapping, policy: str, cases: Sequence[str], metric: str) -> bool:
    return all(metric in e for c in cases for e in _episodes(report, policy, c))


def _terminated(report: Mapping, policy: str, case: str) -> bool:
    return any(e["terminated"] > 0 for e in _episodes(report, policy, case))


def _geomean(report: Mapping, agent: str, others: Mapping[str, str], cases: Sequence[str]) -> dict | None:
    """Geometric mean over ``cases`` of agent / ``others[case]``, paired by seed; None without cases."""
    pairs = [(_per_seed(report, agent, c), _per_seed(report, others[c], c)) for c in cases]
    return bm.ratio_geomean(pairs) if pairs else None


def training_seeds(report: Mapping) -> dict[str, str]:
    """Training seed -> its policy in the report (the shipped one under the agent's name); {} if none."""
    return dict(report.get("training_seeds", {}).get("policies", {}))


def agent_names(report: Mapping) -> list[str]:
    """The report's policies that are neither baselines nor the other training seeds of the agent."""
    seeds = training_seeds(report)
    shipped = report.get("training_seeds", {}).get("shipped")
    return [p for p in report["policies"] if p not in BASELINES and (p not in seeds.values() or p == shipped)]


def _seed_target(report: Mapping, agent: str, cases: Sequence[str]) -> dict[str, Any]:
    """Target 4, and each seed's aggregate against conservative with the interval over seeds."""
    seeds = training_seeds(report)
    if not seeds or agent not in seeds.values():
        return {"met": None, "note": "the report holds no training seeds of this agent (svdp_app.ship writes them)"}
    ref = {c: bm.REFERENCE_POLICY for c in cases}
    per = {}
    for seed, policy in seeds.items():
        mine = [c for c in cases if _applies(report, policy, c)]
        per[seed] = {"policy": policy, "cases_beaten": sum(_mean(report, policy, c, VELOCITY)
                                                          < _mean(report, bm.REFERENCE_POLICY, c, VELOCITY)
                                                          for c in mine),
                     "cases": len(mine), "vs_conservative": _geomean(report, policy, ref, mine)["mean"]}
    values = [p["vs_conservative"] for p in per.values()]
    lo, hi = bm.bootstrap_ci(values)
    worst = max(per, key=lambda s: per[s]["vs_conservative"])
    return {"met": all(p["cases_beaten"] == p["cases"] == len(cases) for p in per.values()), "per_seed": per,
            "worst_seed": worst, "over_seeds": {"mean": float(np.mean(values)), "ci95": [lo, hi], "n": len(values)}}


def _job_target(report: Mapping, rows: Sequence[Mapping], job: Mapping | None) -> dict[str, Any]:
    """Target 6 from the main job's run folder (:func:`read_job`); not judged for any other report."""
    if not job or not job.get("default"):
        return {"met": None, "note": "not a report of the main job (python train.py on its defaults)"}
    beaten = sum(r["beats_conservative"] for r in rows)
    return {"met": beaten == len(rows) and job["wall_s"] < JOB_WALL_S, "cases_beaten": beaten, "cases": len(rows),
            "wall_s": job["wall_s"]}


def check_direction(report: Mapping, agent: str, direction: str, job: Mapping | None = None) -> dict[str, Any]:
    """The six targets for ``agent`` on the report's cases of ``direction``."""
    hp, cons = high_performance_of(direction), bm.REFERENCE_POLICY
    cases = [c for c in report["cases"] if _direction(report, c) == direction
             and all(_applies(report, p, c) for p in (agent, cons, hp))]
    if not cases:
        raise ValueError(f"the report has no {direction} case where {agent!r}, {cons!r} and {hp!r} all ran")
    energies = [k for k in THROTTLED if all(_has(report, p, cases, k) for p in (agent, hp))]
    dwell = all(_has(report, p, cases, DWELL_POSITION) for p in (agent, cons))
    rows, better_v = [], {}
    for c in cases:
        v = {p: _mean(report, p, c, VELOCITY) for p in (agent, cons, hp)}
        better_v[c] = min((cons, hp), key=lambda p: v[p])
        limit = {p: (_mean(report, p, c, "time_above_limit_s"), max(_per_seed(report, p, c, "max_limit_excess_bar")))
                 for p in (agent, cons, hp)}
        better_l = min((cons, hp), key=lambda p: limit[p])
        energy = {p: sum(_mean(report, p, c, k) for k in energies) for p in (agent, hp)}
        rest = {p: _mean(report, p, c, DWELL_POSITION if dwell else "rms_position_error_mm") for p in (agent, cons)}
        has_dwell = dwell and any(e.get(DWELL_DURATION, 0.0) > 0.0 or e[DWELL_POSITION] > 0.0
                                  for e in _episodes(report, cons, c))
        rows.append({
            "case": c, "condition": report["cases"][c]["condition"], "thesis": report["cases"][c].get("thesis", False),
            "rms_velocity_error_mm_s": {"agent": v[agent], "conservative": v[cons], "hp": v[hp]},
            "agent_ci95": report["policies"][agent]["cases"][c]["metrics"][VELOCITY]["ci95"],
            "better": better_v[c], "ratio_to_better": v[agent] / v[better_v[c]],
            "beats_conservative": v[agent] < v[cons], "beats_better": v[agent] < v[better_v[c]],
            "limit_baseline": better_l,
            "time_above_limit_s": {"agent": limit[agent][0], "baseline": limit[better_l][0]},
            "max_limit_excess_bar": {"agent": limit[agent][1], "baseline": limit[better_l][1]},
            "limit_ok": limit[agent][0] <= limit[better_l][0] + LIMIT_TOL_S
            and limit[agent][1] <= limit[better_l][1] + LIMIT_TOL_BAR,
            "throttled_energy_j": {"agent": energy[agent], "hp": energy[hp]},
            "energy_ok": energy[agent] <= energy[hp] + ENERGY_MARGIN_J,
            "rest_position_error_mm": {"agent": rest[agent], "conservative": rest[cons]},
            "has_dwell": has_dwell, "rest_ok": rest[agent] <= rest[cons] or (dwell and not has_dwell),
            "terminated": {"agent": _terminated(report, agent, c), "conservative": _terminated(report, cons, c)},
        })
    agg = {key: _geomean(report, agent, better_v, sub) for key, sub in
           (("all", cases), ("held_out", [r["case"] for r in rows if not r["thesis"]]),
            ("thesis", [r["case"] for r in rows if r["thesis"]]))}
    new_terminations = [r["case"] for r in rows if r["terminated"]["agent"] and not r["terminated"]["conservative"]]
    dwells = sum(r["has_dwell"] for r in rows)
    rest_note = (f"no case has a dwell (conservative's {DWELL_DURATION} and {DWELL_POSITION} are 0)" if dwell else
                 f"the report lacks {DWELL_POSITION}: whole-window rms position error shown instead")
    rest_note += "; only the terminations are judged"
    worst = max(rows, key=lambda r: r["ratio_to_better"])
    targets = {
        "1_velocity_below_better_set": {
            "met": all(r["beats_better"] for r in rows), "cases_ok": sum(r["beats_better"] for r in rows),
            "cases": len(rows), "vs_better": agg, "worst_case": worst["case"], "worst_ratio": worst["ratio_to_better"],
            "stretch_met": agg["all"]["mean"] <= STRETCH_RATIO},
        "2_limit_at_most_better_set": {"met": all(r["limit_ok"] for r in rows),
                                       "cases_ok": sum(r["limit_ok"] for r in rows), "cases": len(rows)},
        "3_throttled_energy_at_most_hp_plus_1j": {
            "met": all(r["energy_ok"] for r in rows) if len(energies) == len(THROTTLED) else None,
            "cases_ok": sum(r["energy_ok"] for r in rows), "cases": len(rows), "energies": energies,
            "worst_excess_j": max(r["throttled_energy_j"]["agent"] - r["throttled_energy_j"]["hp"] for r in rows),
            **({} if len(energies) == len(THROTTLED) else
               {"note": f"judged on {', '.join(energies)} only: the report lacks "
                        f"{', '.join(k for k in THROTTLED if k not in energies)}"})},
        "4_every_seed_beats_conservative": _seed_target(report, agent, cases),
        "5_holds_at_rest": {
            "met": (all(r["rest_ok"] for r in rows) and not new_terminations) if dwells
            else (False if new_terminations else None),
            "cases_ok": sum(r["rest_ok"] for r in rows), "cases": len(rows), "cases_with_dwell": dwells,
            "new_terminations": new_terminations, "figure": DWELL_POSITION if dwell else "rms_position_error_mm",
            **({} if dwells else {"note": rest_note})},
        "6_main_job": _job_target(report, rows, job),
    }
    return {"direction": direction, "agent": agent, "hp": hp, "targets": targets, "cases": rows}


def check(report: Mapping, agent: str | None = None, job: Mapping | None = None) -> list[dict[str, Any]]:
    """:func:`check_direction` for every direction where ``agent`` (default: the report's only
    non-baseline policy) ran; ``job``: :func:`read_job` of the report's run folder."""
    names = agent_names(report)
    if agent is None:
        if len(names) != 1:
            raise ValueError(f"agent must name one of the report's agents {names}")
        agent = names[0]
    if agent not in report["policies"]:
        raise ValueError(f"agent {agent!r} is not in the report (policies: {sorted(report['policies'])})")
    directions = sorted({_direction(report, c) for c in report["cases"] if _applies(report, agent, c)})
    return [check_direction(report, agent, d, job) for d in directions]


JOB_OPTIONS = {"--out", "--no-progress-bar", "--tensorboard"}
"""Options that leave ``python train.py`` the main job (where it writes, what it shows)."""


def read_job(folder: str | Path) -> dict[str, Any] | None:
    """The main-job facts of a training run folder: whether ``command.txt`` is ``train.py`` on
    its defaults, and the wall time of training (``model.json``) plus the test suite (the
    report's verdict); None where the folder is not a training run's."""
    folder = Path(folder)
    try:
        words = shlex.split((folder / "command.txt").read_text())
        meta = json.loads((folder / "model.json").read_text())
        verdict = json.loads((folder / "benchmark.json").read_text()).get("verdict") or {}
    except (OSError, ValueError):
        return None
    script = next((i for i, w in enumerate(words) if w.endswith("train.py")), None)
    if script is None:
        return None
    options = [w for w in words[script + 1:] if w.startswith("--")]
    return {"default": all(o.split("=")[0] in JOB_OPTIONS for o in options),
            "wall_s": float(meta.get("train_wall_s", 0.0)) + float(verdict.get("wall_s", 0.0))}


MARK = {True: "met", False: "**missed**", None: "not judged"}


def _ratio(stat: Mapping | None) -> str:
    return "n/a" if stat is None else f"{stat['mean']:.3f} [{stat['ci95'][0]:.3f}, {stat['ci95'][1]:.3f}]"


def _seed_figure(t: Mapping) -> str:
    if t["met"] is None:
        return t["note"]
    per = "; ".join(f"{s}: {p['cases_beaten']} of {p['cases']}, {p['vs_conservative']:.3f}" for s, p in t["per_seed"].items())
    return (f"{per} (cases beaten, aggregate vs conservative); over seeds {_ratio(t['over_seeds'])}; "
            f"worst {t['worst_seed']}")


def markdown(result: Mapping) -> str:
    """The six targets of one direction, then the per-case figures, as Markdown."""
    t, hp = result["targets"], result["hp"]
    one, two, three, four, five, six = (t[k] for k in sorted(t))
    agg = one["vs_better"]
    rest = " at rest" if five["figure"] == DWELL_POSITION else ""
    lines = [
        f"{result['direction']}: {result['agent']} against conservative and {hp} (better set: per case, the lower "
        f"rms velocity error / the less time above 25 bar)", "",
        "| target | result | figure |", "|---|---|---|",
        f"| 1 rms velocity error below the better set in every case | {MARK[one['met']]} | {one['cases_ok']} of "
        f"{one['cases']}; worst {one['worst_ratio']:.2f}x ({one['worst_case']}) |",
        f"| 1 stretch: aggregate at most {STRETCH_RATIO}x the better set | {MARK[one['stretch_met']]} | "
        f"all cases {_ratio(agg['all'])}; held-out {_ratio(agg['held_out'])}; thesis {_ratio(agg['thesis'])} |",
        f"| 2 time above 25 bar and max excess at most the better set's | {MARK[two['met']]} | {two['cases_ok']} of "
        f"{two['cases']} |",
        f"| 3 throttled energy at most {hp}'s + {ENERGY_MARGIN_J:g} J | {MARK[three['met']]} | {three['cases_ok']} of "
        f"{three['cases']}; worst excess {three['worst_excess_j']:+.2f} J" + (f"; {three['note']}" if "note" in three
                                                                               else "") + " |",
        f"| 4 every training seed beats conservative in every case | {MARK[four['met']]} | {_seed_figure(four)} |",
        f"| 5 at rest: position error at most conservative's, no new termination | {MARK[five['met']]} | "
        f"{five['cases_ok']} of {five['cases']}; terminations where conservative has none: "
        f"{', '.join(five['new_terminations']) or 'none'}" + (f"; {five['note']}" if "note" in five else "") + " |",
        f"| 6 main job beats conservative everywhere, under {JOB_WALL_S:.0f} s | {MARK[six['met']]} | "
        + (six["note"] if six["met"] is None else f"{six['cases_beaten']} of {six['cases']}; {six['wall_s']:.0f} s")
        + " |", "",
        f"| case | rms v err agent [mm/s] | conservative | {hp} | agent / better | s above 25 bar agent / set "
        f"| max excess [bar] agent / set | throttled J agent / {hp} | rms x err{rest} [mm] agent / conservative |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["cases"]:
        v, (lo, hi) = r["rms_velocity_error_mm_s"], r["agent_ci95"]
        short = {"conservative": "cons.", "high_performance": "HP", "blended": "blend"}
        lines.append(f"| {r['case']} | {v['agent']:.2f} [{lo:.2f}, {hi:.2f}] | {v['conservative']:.2f} | {v['hp']:.2f} "
                     f"| {r['ratio_to_better']:.2f} ({short[r['better']]}) | {r['time_above_limit_s']['agent']:.3f} / "
                     f"{r['time_above_limit_s']['baseline']:.3f} | {r['max_limit_excess_bar']['agent']:.2f} / "
                     f"{r['max_limit_excess_bar']['baseline']:.2f} | {r['throttled_energy_j']['agent']:.2f} / "
                     f"{r['throttled_energy_j']['hp']:.2f} | {r['rest_position_error_mm']['agent']:.2f} / "
                     f"{r['rest_position_error_mm']['conservative']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="svdp_app.targets", description=__doc__.split("\n\n")[0])
    p.add_argument("report", help="a benchmark.json (a shipped agent's, train.py --benchmark, the main job's run folder)")
    p.add_argument("--agent", default=None, help="the agent's name in the report (default: its only agent)")
    p.add_argument("--json", default=None, help="also write the results to this file")
    args = p.parse_args(argv)
    try:
        report = json.loads(Path(args.report).read_text())
        results = check(report, args.agent, read_job(Path(args.report).parent))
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
