"""The training-speed report: the machine's state and the side-by-side tables."""
from __future__ import annotations

import math
import os
import platform
from typing import Any, Mapping


def machine_state() -> dict[str, Any]:
    """Load average, cores, niceness and the installed versions (of this interpreter's packages)."""
    from importlib import metadata

    state: dict[str, Any] = {"load_average": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count(),
                             "nice": os.nice(0), "python": platform.python_version()}
    for package in ("torch", "stable-baselines3", "gymnasium", "numpy", "sbx-rl", "jax"):
        try:
            state[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            state[package] = None
    return state


def _reach_cell(row: Mapping[str, Any]) -> str:
    if row.get("error"):
        return "error"
    if row["reached"]:
        return f"{row['reached_timesteps']} steps, {row['reached_train_s']:.0f} s"
    return f"not reached in {row['train_s']:.0f} s (best {row['best_ratio']:.3f} at {row['best_ratio_timesteps']})"


def _hp_cell(row: Mapping[str, Any]) -> str:
    if "reached_hp" not in row:
        return "-"
    return f"{row['reached_hp_timesteps']} steps, {row['reached_hp_train_s']:.0f} s" if row["reached_hp"] else "no"


def _env_cell(row: Mapping[str, Any]) -> str:
    env = row.get("env_only")
    return f"{env['steps_per_s']:.0f} / {env['steps_per_cpu_s']:.0f}" if env else "-"


def markdown(report: Mapping[str, Any]) -> str:
    """The side-by-side table and the vector-env overhead table."""
    from svdp_gym.protocol.rollout import format_table

    rows = []
    for row in report["setups"]:
        if row.get("error"):
            rows.append({"setup": row["setup"], "what": row["what"], "reach": "error: " + row["error"]})
            continue
        final = row["final_validation"]
        rows.append({
            "setup": row["setup"], "what": row["what"], "sps": row["learning_steps_per_s"],
            "cpu": row.get("steps_per_cpu_s", math.nan), "env": _env_cell(row), "hp": _hp_cell(row),
            "reach": _reach_cell(row), "steps": str(row["timesteps"]),
            "sample": row["final_sample_ratio"],
            "final": (f"{final['ratio']:.3f}" + (" [{:.3f}, {:.3f}]".format(*final["ratio_ci95"])
                                                  if final["ratio_ci95"][0] < final["ratio_ci95"][1] else "")
                      + (f", {final['terminated_episodes']} terminated" if final["terminated_episodes"] else "")
                      if final else "-"),
        })
    columns = [("setup", "set-up"), ("what", "configuration"), ("sps", "agent steps/s while learning"),
               ("cpu", "agent steps per CPU s (all of training)"), ("env", "env alone, random actions: steps/s, per CPU s"),
               ("reach", f"to reach ratio < {report.get('target', 1.0):g} (steps, training s)"),
               ("hp", "to the HP bar (steps, training s)"),
               ("steps", "steps trained"), ("sample", "last sample ratio"), ("final", "final validation ratio [95 %]")]
    lines = [format_table(rows, columns, floatfmt={"sps": ".0f", "cpu": ".0f", "sample": ".3f"})] if rows else []
    overhead = report.get("vec_env_overhead")
    if overhead:
        bare = overhead["bare_env"]
        rows = [{"env": k, "us": v, "extra": v - bare} for k, v in overhead.items()]
        lines += [""] * bool(lines) + [format_table(rows, [("env", "env"), ("us", "us per agent step"),
                                                          ("extra", "over the bare env [us]")], floatfmt=".0f")]
    return "\n".join(lines) + "\n"


