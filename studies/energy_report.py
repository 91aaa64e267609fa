"""The energy comparison's outputs: ``table.md``, ``table.json``, ``table.csv`` and ``energy.png``.

:func:`write` takes the rows of :func:`studies.energy_comparison.run` (one per case and policy,
means over the case's seeds) and writes the table, the summary per SvDP policy (ratios of shaft
energy in over the cases where the SvDP policy tracks at least as well as the valve-cylinder,
beside Bertelsen and Madsen's 47.7 % / 62.0 %, and how often each loss makes the difference)
and the plot (matplotlib, Agg).
"""
from __future__ import annotations

import csv
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from studies.energy_comparison import BERTELSEN_MADSEN_RATIOS, LOSSES
from studies.energy_shaft import GEAR_PUMPS
from svdp_gym.plant.valve_cylinder.efficiency import AXIAL_PISTON_PUMP

_TABLE_HEAD = ("| case | policy | e_v mm/s | shaft in J | hydraulic J | to load J | valve J | relief J | check J "
               "| leakage J | pump vol. J | pump mech. J | SvDP / VC-LS shaft | hydraulic | tracks | largest loss "
               "| SvDP / VC-CP shaft |")


def _pct(value: float, ok: bool = True) -> str:
    text = f"{100 * value:.1f} %"
    return text if ok else f"({text})"


def _line(r: dict[str, Any]) -> str:
    terms = {name: sum(r[k] for k in keys) for name, keys in LOSSES.items()}
    cells = [r["case"], r["policy"], f"{r['rms_velocity_error_mm_s']:.2f}", f"{r['shaft_energy_in_j']:.0f}",
             f"{r['hydraulic_energy_j']:.0f}", f"{r['piston_work_j']:.0f}",
             *(f"{terms[n]:.0f}" for n in ("valve", "relief", "check_valves", "leakage", "pump_volumetric",
                                           "pump_mechanical"))]
    if "ratio_shaft_ls" in r:
        ok = r["tracks_as_well_ls"]
        cells += [_pct(r["ratio_shaft_ls"], ok), _pct(r["ratio_hydraulic_ls"], ok), "yes" if ok else "no",
                  r["largest_loss_ls"], _pct(r["ratio_shaft_cp"], r["tracks_as_well_cp"])]
    else:
        cells += [""] * 5
    return "| " + " | ".join(cells) + " |"


def summary(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per SvDP policy: cases, cases tracked as well as VC-LS, the ratios' range there, the losses."""
    out = {}
    for policy in dict.fromkeys(r["policy"] for r in rows if "ratio_shaft_ls" in r):
        mine = [r for r in rows if r["policy"] == policy]
        entry: dict[str, Any] = {"cases": len(mine)}
        for tag in ("ls", "cp"):
            ok = [r for r in mine if r[f"tracks_as_well_{tag}"]]
            entry[f"tracks_as_well_{tag}"] = len(ok)
            for ratio in ("ratio_shaft", "ratio_shaft_net", "ratio_hydraulic", "ratio_without_mechanical"):
                for label, chosen in (("", ok), ("_all_cases", mine)):
                    values = [r[f"{ratio}_{tag}"] for r in chosen]
                    entry[f"{ratio}_{tag}{label}"] = ([float(np.min(values)), float(np.median(values)),
                                                      float(np.max(values))] if values else None)
            entry[f"largest_loss_{tag}"] = dict(Counter(r[f"largest_loss_{tag}"] for r in mine))
        out[policy] = entry
    return out


def _summary_lines(summ: dict[str, dict[str, Any]]) -> list[str]:
    lines = ["| SvDP policy | cases | tracks as well as VC-LS | SvDP / VC-LS shaft in (min / median / max) "
             "| net shaft | hydraulic | without pump mech. losses | all cases, shaft in | largest loss vs VC-LS "
             "| tracks as well as VC-CP | SvDP / VC-CP shaft in |",
             "|" + "---|" * 11]

    def rng(values):
        return "-" if values is None else " / ".join(f"{100 * v:.1f} %" for v in values)

    for policy, e in summ.items():
        losses = ", ".join(f"{k} {n}" for k, n in sorted(e["largest_loss_ls"].items(), key=lambda kv: -kv[1]))
        lines.append(f"| {policy} | {e['cases']} | {e['tracks_as_well_ls']} | {rng(e['ratio_shaft_ls'])} "
                     f"| {rng(e['ratio_shaft_net_ls'])} | {rng(e['ratio_hydraulic_ls'])} "
                     f"| {rng(e['ratio_without_mechanical_ls'])} | {rng(e['ratio_shaft_ls_all_cases'])} | {losses} "
                     f"| {e['tracks_as_well_cp']} | {rng(e['ratio_shaft_cp'])} |")
    return lines


def _by_case_lines(rows: list[dict[str, Any]]) -> list[str]:
    """One line per case: the valve-cylinder's tracking and shaft energy, each SvDP policy's
    rms velocity error and ratio (in parentheses where it tracks worse), the loss."""
    policies = list(dict.fromkeys(r["policy"] for r in rows if "ratio_shaft_ls" in r))
    lines = ["| case | VC-LS e_v mm/s | VC-LS shaft in kJ | " + " | ".join(
        f"{p.removeprefix('svdp_')} e_v / shaft ratio" for p in policies) + " | largest loss vs VC-LS |",
             "|" + "---|" * (len(policies) + 4)]
    for case in dict.fromkeys(r["case"] for r in rows):
        mine = {r["policy"]: r for r in rows if r["case"] == case}
        if "vc_load_sensing" not in mine:
            continue
        vc = mine["vc_load_sensing"]
        cells = [case, f"{vc['rms_velocity_error_mm_s']:.2f}", f"{vc['shaft_energy_in_j'] / 1e3:.2f}"]
        for p in policies:
            r = mine.get(p)
            cells.append("" if r is None else
                         f"{r['rms_velocity_error_mm_s']:.2f} / {_pct(r['ratio_shaft_ls'], r['tracks_as_well_ls'])}")
        losses = Counter(r["largest_loss_ls"] for r in mine.values() if "largest_loss_ls" in r)
        cells.append(", ".join(losses))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def rewrite(out: Path) -> None:
    """Write the files again from ``out/table.json`` (after a change of the report, no episodes)."""
    data = json.loads((out / "table.json").read_text())
    write(data["rows"], data["skipped"], out, reduced=data["reduced"], wall_s=data["wall_s"],
          revision=data.get("revision"))


def write(rows: list[dict[str, Any]], skipped: dict[str, str], out: Path, reduced: str | None = None,
          wall_s: float | None = None, revision: str | None = None) -> None:
    """Write the four files into ``out`` (module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(rows)
    check = max((abs(r["hydraulic_sampled_j"] - r["hydraulic_energy_j"]) / max(abs(r["hydraulic_energy_j"]), 1.0)
                 for r in rows), default=float("nan"))
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, keys)
        writer.writeheader()
        writer.writerows(rows)
    (out / "table.json").write_text(json.dumps({
        "reduced": reduced, "wall_s": wall_s, "revision": revision, "skipped": skipped, "summary": summ, "rows": rows,
        "bertelsen_madsen": list(BERTELSEN_MADSEN_RATIOS), "hydraulic_quadrature_max_rel_error": check,
        "gear_pump_losses": vars(GEAR_PUMPS), "axial_pump_losses": vars(AXIAL_PISTON_PUMP)}, indent=1))
    lines = []
    if reduced:
        lines += [f"**{reduced}**", ""]
    lines += [_TABLE_HEAD, "|" + "---|" * 17, *(_line(r) for r in rows), "",
              "Ratios of shaft energy in (the servo's or the electric motor's positive shaft power, integrated) and "
              "of hydraulic energy; in parentheses where the SvDP policy tracks worse than the valve-cylinder "
              "(rms velocity error, episodes ended early). Largest loss: the term of VC-LS minus SvDP that is "
              "largest (load, valve, relief, check valves, leakage, pump volumetric, pump mechanical, other).", "",
              *_summary_lines(summ), "", "By case (SvDP / VC-LS shaft energy in):", "", *_by_case_lines(rows), "",
              f"Bertelsen and Madsen (2013): {100 * BERTELSEN_MADSEN_RATIOS[0]:.1f} % and "
              f"{100 * BERTELSEN_MADSEN_RATIOS[1]:.1f} % (their two scenarios; a sanity range, not a target).", "",
              f"Hydraulic energy integrated from the recorded states against the ledger: at most {100 * check:.3f} % apart."]
    if skipped:
        lines += ["", "Not run:", *(f"- {name}: {why}" for name, why in skipped.items())]
    else:
        lines += ["", "Every selected case ran on both architectures."]
    if wall_s is not None:
        lines += ["", f"Wall time: {wall_s:.0f} s" + (f", at commit {revision}." if revision else ".")]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    plot(rows, out / "energy.png")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Shaft energy in per case and policy (top) and the SvDP / VC-LS ratio (bottom)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cases = list(dict.fromkeys(r["case"] for r in rows))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(13, 8), sharex=True)
    width = 0.8 / max(len(policies), 1)
    x = np.arange(len(cases))
    for i, policy in enumerate(policies):
        by_case = {r["case"]: r for r in rows if r["policy"] == policy}
        top.bar(x + i * width, [by_case[c]["shaft_energy_in_j"] if c in by_case else np.nan for c in cases], width,
                label=policy)
        if policy.startswith("svdp_"):
            for ok, marker in ((True, "o"), (False, "x")):
                pts = [(j + i * width, 100 * by_case[c]["ratio_shaft_ls"]) for j, c in enumerate(cases)
                       if c in by_case and by_case[c]["tracks_as_well_ls"] == ok]
                if pts:
                    bottom.plot(*zip(*pts), marker, color=f"C{i}", label=f"{policy}" + ("" if ok else " (tracks worse)"))
    for ratio in BERTELSEN_MADSEN_RATIOS:
        bottom.axhline(100 * ratio, color="k", ls="--", lw=0.8)
    bottom.text(0, 100 * BERTELSEN_MADSEN_RATIOS[1] + 1, "Bertelsen and Madsen 47.7 % / 62.0 %", fontsize=7)
    top.set_yscale("log")
    top.set_ylabel("shaft energy in [J]")
    top.legend(fontsize=7, ncol=3)
    bottom.set_ylabel("SvDP / VC-LS shaft energy [%]")
    ratios = [100 * r["ratio_shaft_ls"] for r in rows if "ratio_shaft_ls" in r]
    bottom.set_ylim(0, max([70.0, *(1.05 * v for v in ratios)]))
    bottom.legend(fontsize=6, ncol=3)
    bottom.set_xticks(x + 0.4 - width / 2, cases, rotation=60, ha="right", fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
