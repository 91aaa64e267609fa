"""The SvDP against the valve-cylinder it is meant to replace: shaft energy per test case.

    python -m studies.energy_comparison [--cases all|nominal|PATTERN ...] [--episodes N] [--no-agents]
                                        [--out runs/energy_comparison] [--report-only]

Runs every case of the TEST suite (``svdp_gym.protocol.suites``: the thesis and held-out
trajectories under ideal sensors, sensor noise, randomised plants and both, its seeds) with,
on the SvDP ids, the thesis baselines (``conservative``, ``high_performance``) and the shipped
agents of ``agents/trained/`` (those of the case's direction), and on the ValveCylinder ids
the valve-cylinder baseline on both supplies, load sensing and constant pressure; a case
either architecture refuses is listed as not run, with the error. Per episode it records the
plant states and adds the pumps' losses to the ledger's hydraulic energy
(:mod:`studies.energy_shaft`), so that each row has the shaft energy, the hydraulic energy,
the energy to the load (piston work), the throttling in valves, reliefs and check valves, the
leakage and the pump losses. Per case and SvDP policy: whether it tracks at least as well as
the valve-cylinder (rms velocity error, episodes ended early), the ratio SvDP / valve-cylinder
of shaft energy in (and of hydraulic energy) against each supply, and the loss whose
difference is the largest. ``--cases`` / ``--episodes`` reduce a run, and the output says so.
:mod:`studies.energy_report` writes ``table.md``, ``table.json``, ``table.csv`` and
``energy.png``; docs/energy.md ("The SvDP against a valve-cylinder") shows the measured table.
"""
from __future__ import annotations

import argparse
import fnmatch
import time
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

import baselines
from studies.energy_shaft import LOSS_TERMS, EpisodeRecorder
from svdp_gym.protocol import get_suite
from svdp_gym.protocol.suites import DEFAULT_EPISODES, Case

BERTELSEN_MADSEN_RATIOS = (0.477, 0.620)
"""SvDP / valve-cylinder energy in Bertelsen and Madsen's two scenarios (thesis section 1.1)."""
SUPPLIES = {"vc_load_sensing": {"supply_mode": "load_sensing"},
            "vc_constant_pressure": {"supply_mode": "constant_pressure"}}
REFERENCES = {"vc_load_sensing": "ls", "vc_constant_pressure": "cp"}
SVDP_BASELINES = ("conservative", "high_performance")
LOSSES = {"valve": ("valve_throttled_energy_j",), "relief": ("relief_throttled_energy_j",),
          "check_valves": ("spring_check_valve_energy_j", "check_valve_energy_j", "suction_valve_energy_j"),
          "leakage": ("leakage_energy_j",), "pump_volumetric": ("pump_volumetric_j",),
          "pump_mechanical": ("pump_friction_j", "pump_drag_j"),
          "other": ("tank_return_energy_j", "compression_energy_j")}
"""Shaft energy = piston work (the load) + these terms (the hydraulic ledger plus the pump losses)."""
EPISODE_KEYS = ("rms_velocity_error_mm_s", "terminated", "shaft_energy_in_j", "shaft_energy_j", "hydraulic_energy_j",
                "hydraulic_sampled_j", "piston_work_j", *(f"pump_{t}_j" for t in LOSS_TERMS))
ROW_KEYS = EPISODE_KEYS + tuple(k for keys in LOSSES.values() for k in keys if k not in EPISODE_KEYS)
"""What a row averages over the case's seeds."""
TRACKING_TOLERANCE_MM_S = 0.05
"""Rms velocity errors within this (the tables' rounding) count as equal tracking."""


def select_cases(patterns: Sequence[str] = ("all",), episodes: int | None = None) -> list[Case]:
    """The test suite's cases matching ``patterns`` ("all", "nominal" or fnmatch patterns on the
    case names), with ``episodes`` seeds per stochastic case (the suite's default if None)."""
    cases = get_suite("test", episodes).cases
    if list(patterns) == ["all"]:
        return list(cases)
    chosen = [c for c in cases if any(c.condition == "nominal" if p == "nominal" else fnmatch.fnmatch(c.name, p)
                                      for p in patterns)]
    if not chosen:
        raise ValueError(f"cases must be 'all', 'nominal' or patterns matching test case names, got {list(patterns)}")
    return chosen


def svdp_policies(direction: str, agents: bool = True) -> dict[str, Any]:
    """The SvDP policies of one direction: the thesis baselines and the shipped agents."""
    policies = {f"svdp_{name}": baselines.make(name, direction) for name in SVDP_BASELINES}
    if agents:
        from agents import load_agent, read_metadata, shipped_agents
        for path in shipped_agents():
            if read_metadata(path).get("direction") == direction:
                policies[f"svdp_{Path(path).stem.split('_SvDP')[0]}"] = load_agent(path)[0]
    return policies


def _mean(episodes: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.mean([e[k] for e in episodes])) for k in episodes[0]}


def loss_terms(row: dict[str, float]) -> dict[str, float]:
    """The shaft energy's terms of a row: ``load`` (piston work) and :data:`LOSSES`."""
    terms = {"load": row["piston_work_j"]}
    terms.update({name: sum(row[k] for k in keys) for name, keys in LOSSES.items()})
    return terms


def _without_mechanical(row: dict[str, float]) -> float:
    """Shaft energy less the pump's mechanical losses (the assumed part of the pump models)."""
    return row["shaft_energy_j"] - sum(row[k] for k in LOSSES["pump_mechanical"])


def compare(svdp: dict[str, float], vc: dict[str, float]) -> dict[str, Any]:
    """An SvDP row against a valve-cylinder row of the same case: tracking, ratios, the loss."""
    gaps = {name: vc_term - loss_terms(svdp)[name] for name, vc_term in loss_terms(vc).items()}
    tracks = (svdp["rms_velocity_error_mm_s"] <= vc["rms_velocity_error_mm_s"] + TRACKING_TOLERANCE_MM_S
              and svdp["terminated"] <= vc["terminated"])
    return {"tracks_as_well": bool(tracks), "ratio_shaft": svdp["shaft_energy_in_j"] / vc["shaft_energy_in_j"],
            "ratio_shaft_net": svdp["shaft_energy_j"] / vc["shaft_energy_j"],
            "ratio_hydraulic": svdp["hydraulic_energy_j"] / vc["hydraulic_energy_j"],
            "ratio_without_mechanical": _without_mechanical(svdp) / _without_mechanical(vc),
            "largest_loss": max(gaps, key=gaps.get), "largest_loss_j": max(gaps.values())}


def run_case(case: Case, policies: dict[str, Any], log=print) -> tuple[list[dict[str, Any]], str | None]:
    """The rows of one case (one per policy, means over its seeds), or ([], why) if an env refuses it."""
    direction = case.direction
    runs = [(name, case.env_id, case.env_kwargs, policy) for name, policy in policies.items()]
    vc_id = case.env_id.replace("SvDP-", "ValveCylinder-")
    runs += [(name, vc_id, dict(case.env_kwargs, supply=supply),
              baselines.make("valve_cylinder", direction, supply=supply)) for name, supply in SUPPLIES.items()]
    rows = []
    for name, env_id, kwargs, policy in runs:
        try:
            recorder = EpisodeRecorder(gym.make(env_id, **kwargs))
            episodes = [recorder.run(policy, seed) for seed in case.seeds]
        except (ValueError, TypeError) as exc:
            return [], f"{env_id}: {type(exc).__name__}: {exc}"
        row = {"case": case.name, "condition": case.condition, "thesis": case.thesis, "policy": name,
               "episodes": len(episodes)}
        row.update(_mean([{k: e[k] for k in ROW_KEYS} for e in episodes]))
        rows.append(row)
    references = {REFERENCES[r["policy"]]: r for r in rows if r["policy"] in REFERENCES}
    for r in rows:
        if r["policy"].startswith("svdp_"):
            for tag, reference in references.items():
                r.update({f"{key}_{tag}": value for key, value in compare(r, reference).items()})
    log(case.name + "".join(f"\n  {r['policy']}: shaft {r['shaft_energy_in_j']:.0f} J, hydraulic "
                            f"{r['hydraulic_energy_j']:.0f} J, e_v {r['rms_velocity_error_mm_s']:.2f} mm/s"
                            for r in rows))
    return rows, None


def run(cases: Sequence[Case], agents: bool = True, log=print) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """(rows of every case that ran, {case: why} of those that could not)."""
    rows: list[dict[str, Any]] = []
    skipped: dict[str, str] = {}
    policies: dict[str, dict[str, Any]] = {}
    for case in cases:
        if case.direction not in policies:
            policies[case.direction] = svdp_policies(case.direction, agents)
        case_rows, why = run_case(case, policies[case.direction], log)
        if why is None:
            rows.extend(case_rows)
        else:
            skipped[case.name] = why
            log(f"{case.name}: not run ({why})")
    return rows, skipped


def _revision() -> str | None:
    """The checkout's commit at the start (with "+changes" if files differ from it), for the report."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def main(argv: list[str] | None = None) -> None:
    from studies.energy_report import write
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=["all"],
                        help="'all' (default), 'nominal' or fnmatch patterns of test case names, e.g. 'positive/*'")
    parser.add_argument("--episodes", type=int, default=None,
                        help=f"seeds per stochastic case (default: the suite's {DEFAULT_EPISODES})")
    parser.add_argument("--no-agents", action="store_true", help="only the baselines (no torch)")
    parser.add_argument("--out", type=Path, default=Path("runs/energy_comparison"))
    parser.add_argument("--report-only", action="store_true",
                        help="write the table and plot again from OUT/table.json, running no episodes")
    args = parser.parse_args(argv)
    if args.report_only:
        from studies.energy_report import rewrite
        rewrite(args.out)
        print((args.out / "table.md").read_text())
        return
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes must be an integer >= 1, got {args.episodes}")
    try:
        cases = select_cases(args.cases, args.episodes)
    except ValueError as exc:
        parser.error(str(exc))
    full = len(cases) == len(get_suite("test").cases) and args.episodes in (None, DEFAULT_EPISODES)
    reduced = None if full else (f"reduced run: {len(cases)} of {len(get_suite('test').cases)} test cases, "
                                 f"{args.episodes or DEFAULT_EPISODES} seeds per stochastic case "
                                 f"(--cases {' '.join(args.cases)}"
                                 + (f" --episodes {args.episodes}" if args.episodes else "") + ")")
    if args.no_agents:
        reduced = (reduced + "; " if reduced else "reduced run: ") + "no agents (--no-agents)"
    if reduced:
        print(f"*** {reduced} ***", flush=True)
    revision = _revision()
    start = time.perf_counter()
    rows, skipped = run(cases, agents=not args.no_agents, log=lambda line: print(line, flush=True))
    wall_s = time.perf_counter() - start
    write(rows, skipped, args.out, reduced=reduced, wall_s=wall_s, revision=revision)
    print((args.out / "table.md").read_text())


if __name__ == "__main__":
    main()
