"""The summary of a distributed run: per-trial suite figures, their spread over trials, the Markdown table."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from svdp_gym import protocol as bm
from svdp_gym.protocol.report import format_stat
from svdp_gym.protocol.rollout import format_table


def suite_figures(report: Mapping, names: Sequence[str]) -> dict[str, Any]:
    """Per policy the suite's aggregate figures, and their mean and bootstrap interval over the policies."""
    keys = {"ratio": "rms_velocity_error_ratio_geomean", "held_out_ratio": "held_out_rms_velocity_error_ratio_geomean"}
    per = {}
    for name in names:
        agg = report["policies"][name]["aggregate"]
        per[name] = {**{k: (agg[v]["mean"] if agg[v] else None) for k, v in keys.items()},
                     "ratio_ci95_over_episodes": agg[keys["ratio"]]["ci95"] if agg[keys["ratio"]] else None,
                     "cases": agg["cases"], "cases_terminated": agg["cases_terminated"]}
    over: dict[str, Any] = {}
    for k in (*keys, "cases_terminated"):
        values = [p[k] for p in per.values() if p[k] is not None]
        if values:
            lo, hi = bm.bootstrap_ci(values)
            over[k] = {"mean": float(sum(values) / len(values)), "ci95": [lo, hi], "n": len(values)}
    return {"per_trial": per, "over_trials": over}


def summary_markdown(summary: Mapping) -> str:
    lines = [f"# Distributed run: {summary['algo']} on {summary['env_id']}, {summary['n_timesteps']} steps "
             f"({summary['mode']})", "",
             f"Ray: {summary['ray']['address']}, {summary['ray']['nodes']} node(s), {summary['ray']['cpus']} CPUs; "
             f"{summary['cpus_per_trial']} CPU(s) per trial; max_failures {summary['max_failures']}.", "",
             "## Trials", ""]
    if summary.get("suite_scope"):
        lines[4:4] = [f"Suites: {summary['suite_scope']}.", ""]
    rows = [{"trial": t["name"], "status": t["status"], "steps": str(t["timesteps"]), "attempts": str(t["attempts"]),
             "resumed": ", ".join(str(r) for r in t["resumed_from_timesteps"]) or "-",
             "nodes": ", ".join(n[:8] for n in t["node_ids"]),
             "hp": ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in t["hyperparams"].items())}
            for t in summary["trials"]]
    lines.append(format_table(rows, [("trial", "trial"), ("status", "status"), ("steps", "agent steps"),
                                     ("attempts", "attempts"), ("resumed", "resumed from step"),
                                     ("nodes", "node(s)"), ("hp", "hyperparameters")]))
    lines += ["", f"Retried trials: {', '.join(summary['retried']) or 'none'}."]
    if summary.get("selection"):
        sel = summary["selection"]
        lines += ["", f"Selected on the validation suite: sample {sel['sample']} ({sel['hyperparams']}), mean ratio "
                      f"{sel['validation_ratio_mean_over_seeds']:.3f}."]
    for suite in ("validation", "test"):
        if suite not in summary:
            continue
        info = summary["suites"][suite]
        lines += ["", f"## {suite} suite ({len(info['cases'])} cases, {info['episodes']} episodes per policy)", "",
                  "rms velocity error / conservative's (geometric mean over cases; 95 % bootstrap interval over "
                  "episodes per trial, over trials for the mean)", ""]
        rows = [{"trial": name,
                 "ratio": "n/a" if f["ratio"] is None else format_stat(
                     {"mean": f["ratio"], "ci95": f["ratio_ci95_over_episodes"], "n": len(info["cases"])}),
                 "held": "n/a" if f["held_out_ratio"] is None else f"{f['held_out_ratio']:.3f}",
                 "term": str(f["cases_terminated"])} for name, f in summary[suite]["per_trial"].items()]
        over = summary[suite]["over_trials"]
        rows.append({"trial": "mean over trials", "ratio": format_stat(over.get("ratio")),
                     "held": format_stat(over.get("held_out_ratio")),
                     "term": format_stat(over.get("cases_terminated"), 1)})
        lines.append(format_table(rows, [("trial", "trial"), ("ratio", "all cases"), ("held", "held-out cases"),
                                         ("term", "cases with a termination")]))
    return "\n".join(lines) + "\n"
