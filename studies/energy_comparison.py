"""The SvDP against the valve-cylinder it is meant to replace: energy per test case at equal tracking.

    python -m studies.energy_comparison [--cases nominal|all] [--out runs/energy_comparison]

Runs, on the TEST suite's deterministic (``nominal``) cases by default (the stochastic ones add
sensor noise and parameter draws that the energy ledger does not need; ``--cases all`` runs
the first seed of every case), the SvDP ids with the conservative thesis set and the shipped
agents of ``agents/trained/`` (those of the case's direction), and the ValveCylinder ids with
their baseline (``baselines.make("valve_cylinder", ...)``) on both supplies, load sensing and
constant pressure. Writes ``table.csv``, ``table.md`` and ``energy.png``: per case and policy
the rms velocity error, the hydraulic energy the pumps deliver, the energy to the load
(piston work), the throttling in valves, reliefs and check valves, the leakage, and the ratio
SvDP / valve-cylinder (load sensing) of delivered energy, with Bertelsen and Madsen's 47.7 % /
62.0 % beside it (their scenarios, a sanity range), and for each case the loss that makes
the difference. docs/energy.md ("The SvDP against a valve-cylinder") shows the measured table.
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import baselines
from svdp_gym.protocol import get_suite
from svdp_gym.protocol.rollout import evaluate

BERTELSEN_MADSEN_RATIOS = (0.477, 0.620)
"""SvDP / valve-cylinder energy in Bertelsen and Madsen's two scenarios (thesis section 1.1)."""
SUPPLIES = {"vc_load_sensing": {"supply_mode": "load_sensing"},
            "vc_constant_pressure": {"supply_mode": "constant_pressure"}}
LOSSES = {"valve": ("valve_throttled_energy_j",), "relief": ("relief_throttled_energy_j",),
          "check_valves": ("spring_check_valve_energy_j", "check_valve_energy_j", "suction_valve_energy_j"),
          "leakage": ("leakage_energy_j",)}
COLUMNS = ("case", "policy", "rms_velocity_error_mm_s", "hydraulic_energy_j", "piston_work_j",
           *(f"{name}_j" for name in LOSSES), "ratio_svdp_to_vc_ls")


def _row(case_name: str, policy_name: str, metrics: dict) -> dict:
    row = {"case": case_name, "policy": policy_name,
           "rms_velocity_error_mm_s": metrics["rms_velocity_error_mm_s"],
           "hydraulic_energy_j": metrics["hydraulic_energy_j"], "piston_work_j": metrics["piston_work_j"]}
    for name, keys in LOSSES.items():
        row[f"{name}_j"] = sum(metrics[k] for k in keys)
    return row


def _svdp_policies(direction: str) -> dict:
    from agents import load_agent, read_metadata, shipped_agents
    policies = {"svdp_conservative": baselines.make("conservative", direction)}
    for path in shipped_agents():
        meta = read_metadata(path)
        if meta.get("direction") == direction:
            policies[f"svdp_{Path(path).stem.split('_SvDP')[0]}"] = load_agent(path)[0]
    return policies


def run(cases: str = "nominal") -> list[dict]:
    """The table's rows: every policy on every selected test case (module docstring)."""
    rows = []
    for case in get_suite("test").cases:
        if cases == "nominal" and case.condition != "nominal":
            continue
        direction = case.name.split("/")[0]
        seed = case.seeds[0]
        case_rows = []
        for name, policy in _svdp_policies(direction).items():
            result = evaluate(policy, case.env_id, case.env_kwargs, seed=seed)
            case_rows.append(_row(case.name, name, result.episodes[0].metrics))
        vc_id = case.env_id.replace("SvDP-", "ValveCylinder-")
        for name, supply in SUPPLIES.items():
            result = evaluate(baselines.make("valve_cylinder", direction, supply=supply), vc_id,
                              dict(case.env_kwargs, supply=supply), seed=seed)
            case_rows.append(_row(case.name, name, result.episodes[0].metrics))
        reference = next(r for r in case_rows if r["policy"] == "vc_load_sensing")
        for r in case_rows:
            r["ratio_svdp_to_vc_ls"] = (r["hydraulic_energy_j"] / reference["hydraulic_energy_j"]
                                        if r["policy"].startswith("svdp") else float("nan"))
        rows.extend(case_rows)
        print(case.name, *(f"{r['policy']}: {r['hydraulic_energy_j']:.0f} J, {r['rms_velocity_error_mm_s']:.1f} mm/s"
                           for r in case_rows), sep="\n  ", flush=True)
    return rows


def difference(rows: list[dict], case: str) -> str:
    """The loss by which the load-sensing valve-cylinder's delivered energy exceeds the
    conservative SvDP's most, in this case."""
    svdp = next(r for r in rows if r["case"] == case and r["policy"] == "svdp_conservative")
    vc = next(r for r in rows if r["case"] == case and r["policy"] == "vc_load_sensing")
    gaps = {name: vc[f"{name}_j"] - svdp[f"{name}_j"] for name in LOSSES}
    gaps["load"] = vc["piston_work_j"] - svdp["piston_work_j"]
    return max(gaps, key=gaps.get)


def write(rows: list[dict], out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| case | policy | rms e_v mm/s | delivered J | to load J | valve J | relief J | check J | leakage J "
             "| SvDP / VC-LS |", "|" + "---|" * 10]
    for r in rows:
        ratio = "" if np.isnan(r["ratio_svdp_to_vc_ls"]) else f"{100 * r['ratio_svdp_to_vc_ls']:.1f} %"
        lines.append(f"| {r['case']} | {r['policy']} | {r['rms_velocity_error_mm_s']:.1f} | {r['hydraulic_energy_j']:.0f} "
                     f"| {r['piston_work_j']:.0f} | {r['valve_j']:.0f} | {r['relief_j']:.0f} | {r['check_valves_j']:.0f} "
                     f"| {r['leakage_j']:.0f} | {ratio} |")
    cases = list(dict.fromkeys(r["case"] for r in rows))
    lines += ["", "Loss that makes the difference (VC load sensing minus SvDP conservative, largest):", ""]
    lines += [f"- {case}: {difference(rows, case)}" for case in cases]
    lines += ["", f"Bertelsen and Madsen (2013): {100 * BERTELSEN_MADSEN_RATIOS[0]:.1f} % and "
              f"{100 * BERTELSEN_MADSEN_RATIOS[1]:.1f} % (their two scenarios)."]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    fig, ax = plt.subplots(figsize=(11, 4.5))
    width = 0.8 / len(policies)
    for i, policy in enumerate(policies):
        values = [next((r["hydraulic_energy_j"] for r in rows if r["case"] == c and r["policy"] == policy), np.nan)
                  for c in cases]
        ax.bar(np.arange(len(cases)) + i * width, values, width, label=policy)
    ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, [c.replace("/nominal", "") for c in cases],
                  rotation=30, ha="right", fontsize=7)
    ax.set_ylabel("energy delivered by the pumps [J]")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "energy.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", choices=("nominal", "all"), default="nominal")
    parser.add_argument("--out", type=Path, default=Path("runs/energy_comparison"))
    args = parser.parse_args(argv)
    rows = run(args.cases)
    write(rows, args.out)
    print((args.out / "table.md").read_text())


if __name__ == "__main__":
    main()
