"""Ship an agent: the validation-selected seed of a multi-seed run, with its test-suite report.

    python train.py --env svdp_gym/SvDP-Negative-v0 --seeds 0,1,2 --ray local --out runs/neg
    python -m svdp_app.ship runs/neg

Reads ``OUT/summary.json`` (``train.py --seeds ... --ray``), picks the seed with the lowest
validation-suite aggregate (the test figures of the seeds are in the summary but play no part
in the choice), and writes into ``agents/trained/``:

- ``<name>.zip`` and ``<name>.json``: the seed's selected model (its ``best_model.zip``) with its
  metadata, the nominal evaluation on the thesis trajectory, the command that trained it, the
  selection rule and every seed's validation and test aggregates with their spread;
- ``<name>/benchmark.json`` (``.md``, ``.png``): the test suite of its direction with the
  conservative and high-performance baselines (and the blend on the full id): the run's own
  test report, the chosen seed under ``<name>`` beside the other seeds (``training_seeds``: the
  targets' every-seed figure), where it holds them, else run anew (the chosen seed only);
- ``<name>/targets.md`` and ``targets.json``: :mod:`svdp_app.targets` on that report;
- ``<name>/seeds.md``: the run's summary (every seed's validation and test aggregates).

``python -m svdp_app.ship --refresh agents/trained/<name>`` runs such a report again with its own
policies and seeds, so that it gains the metrics the suite has recorded since (:func:`refresh`).

``<name>`` defaults to ``<algo>_residual_<baseline>_<env name>`` (``<algo>_<env name>`` without
a residual).
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from agents.config import ConfigError
from agents.job_report import baselines_of
from agents.run_folder import selected_model, summarise
from agents.store import TRAINED_DIR, load_agent, read_metadata, write_json
from svdp_gym import protocol as bm
from svdp_gym.protocol.rollout import evaluate

from . import targets
from .suite_run import run_policies

SELECTION_RULE = ("the seed with the lowest validation-suite aggregate (geometric mean over the direction's "
                  "validation cases of the rms velocity error over the conservative set's), each seed's checkpoint "
                  "chosen on the periodic validation sample within the better thesis set's 25 bar figures; the "
                  "validation suite has its own trajectories (no test episode); the test suite plays no part")


def choose(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The finished trial of a seeds run with the lowest validation ratio; ValueError if none."""
    if summary.get("mode") != "seeds":
        raise ValueError(f"summary mode must be 'seeds' (train.py --seeds ... --ray), got {summary.get('mode')!r}")
    per = summary.get("validation", {}).get("per_trial", {})
    finished = [t for t in summary["trials"] if t["status"] == "finished" and t["name"] in per]
    if not finished:
        raise ValueError("the summary has no finished trial with a validation figure")
    return min(finished, key=lambda t: per[t["name"]]["ratio"])


def default_name(meta: Mapping[str, Any]) -> str:
    env_name = meta["env_id"].split("/")[-1]
    residual = meta.get("residual")
    return f"{meta['algo']}_residual_{residual}_{env_name}" if residual else f"{meta['algo']}_{env_name}"


def _portable(text: str) -> str:
    """``text`` without this machine's interpreter and working-directory paths."""
    return text.replace(sys.executable, "python").replace(str(Path.cwd()) + "/", "")


def _seed_figures(summary: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for suite in ("validation", "test"):
        block = summary.get(suite) or {}
        out[suite] = {"per_seed": {name: {"ratio": f["ratio"], "ratio_ci95_over_episodes": f["ratio_ci95_over_episodes"],
                                          "held_out_ratio": f["held_out_ratio"]}
                                   for name, f in block.get("per_trial", {}).items()},
                      "over_seeds": block.get("over_trials")}
    return out


def _reuse_test_report(run_out: Path, trial: str, name: str, spec: str, baselines: Sequence[str]) -> dict | None:
    """The run's test report (``OUT/benchmark_test``) with the direction's baselines, ``trial``
    renamed ``name`` and the run's other seeds under their trial names, listed in
    ``training_seeds`` (trial -> policy; :mod:`svdp_app.targets`' target 4), or None where it
    lacks the trial or a baseline. The aggregates stay valid: each is the policy's own ratio
    to the conservative set."""
    path = run_out / "benchmark_test" / "benchmark.json"
    if not path.is_file():
        return None
    report = json.loads(path.read_text())
    policies = report["policies"]
    if trial not in policies or any(b not in policies for b in baselines):
        return None
    others = [p for p in policies if p not in baselines and p != trial]
    report["policies"] = {**{b: policies[b] for b in baselines}, name: {**policies[trial], "spec": spec},
                          **{p: policies[p] for p in others}}
    report["training_seeds"] = {"shipped": name, "policies": {t: (name if t == trial else t)
                                                              for t in sorted([trial, *others])}}
    report.pop("verdict", None)
    return report


def _write_targets(report: Mapping[str, Any], name: str, folder: Path) -> None:
    results = targets.check(report, name)
    table = "".join(targets.markdown(r) for r in results)
    (folder / "targets.md").write_text(table)
    (folder / "targets.json").write_text(json.dumps(results, indent=2))
    print(table)


def refresh(folder: str | Path, workers: int | None = None, progress: bool = True) -> dict:
    """Run a shipped agent's test report (``folder/benchmark.json``) again with the same
    policies (each seed's model included), cases and episodes per stochastic case, so that it
    holds every metric the suite records now; its ``training_seeds`` are kept and its targets
    rewritten. The figures it had stay the same (the suite's episodes are deterministic); the
    returned report is the new one."""
    folder = Path(folder)
    path = folder / "benchmark.json"
    if not path.is_file():
        raise ValueError(f"folder must hold a shipped agent's benchmark.json, got {folder}")
    old = json.loads(path.read_text())
    seeds = old.get("training_seeds")
    if not seeds:
        raise ValueError(f"{path} has no training_seeds: not a report svdp_app.ship wrote")
    specs = {name: entry["spec"] for name, entry in old["policies"].items()}
    missing = [spec for spec in specs.values() if spec.endswith(".zip") and not Path(spec).is_file()]
    if missing:
        raise ValueError(f"the report's models are not on this machine: {', '.join(missing)}")
    cases = list(old["cases"])
    directions = sorted({case.split("/")[0] for case in cases})
    episodes = max(len(entry["episodes"]) for entry in old["policies"]["conservative"]["cases"].values())
    report = run_policies(specs, folder, "test", episodes, cases, workers, progress, directions)
    report["training_seeds"] = seeds
    bm.write_report(report, folder)
    _write_targets(report, seeds["shipped"], folder)
    return report


def ship(run_out: str | Path, name: str | None = None, dest: str | Path = TRAINED_DIR, workers: int | None = None,
         episodes: int | None = None, progress: bool = True, case_globs: Sequence[str] | None = None) -> Path:
    """Copy the chosen seed's model into ``dest`` and write its reports (module docstring); the zip path.

    ``episodes`` (per stochastic case) and ``case_globs`` shrink the test report below the whole
    suite of the direction (for tests; a shipped agent's report is the whole suite)."""
    run_out, dest = Path(run_out), Path(dest)
    summary_path = run_out / "summary.json"
    if not summary_path.is_file():
        raise ValueError(f"run_out must hold a summary.json (train.py --seeds ... --ray --out DIR), got {run_out}")
    summary = json.loads(summary_path.read_text())
    trial = choose(summary)
    model = selected_model(trial["run_dir"])
    meta = read_metadata(model)
    name = name or default_name(meta)
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{name}.zip"
    shutil.copy(model, target)
    command = (Path(trial["run_dir"]) / "command.txt")
    direction = meta["direction"]
    meta["label"] = f"{name} (shipped)"
    meta["shipped"] = {
        "trained_by": _portable(command.read_text().strip()) if command.is_file() else None,
        "source": _portable(str(model)), "seed": trial["seed"], "selection": SELECTION_RULE,
        "validation_ratio": summary["validation"]["per_trial"][trial["name"]]["ratio"],
        "seeds": _seed_figures(summary),
        "test_report": f"{name}/benchmark.json",
    }
    policy, _ = load_agent(model)  # the same model, with the run's metadata beside it
    meta["evaluation"] = {"nominal": {"env_id": meta["env_id"], "env_kwargs": {}, "seed": 0,
                                      **summarise(evaluate(policy, meta["env_id"], {}, 1, seed=0))}}
    write_json(dest / f"{name}.json", meta)
    report = _reuse_test_report(run_out, trial["name"], name, _portable(str(target)), baselines_of(direction)) \
        if episodes is None and case_globs is None else None
    if report is None:
        specs = {name: _portable(str(target)), **{b: b for b in baselines_of(direction)}}
        report = run_policies(specs, dest / name, "test", episodes, case_globs, workers, progress, [direction])
    else:
        bm.write_report(report, dest / name)
        print(bm.markdown(report))
    if (run_out / "summary.md").is_file():
        (dest / name / "seeds.md").write_text(_portable((run_out / "summary.md").read_text()))
    _write_targets(report, name, dest / name)
    print(f"shipped {target} (seed {trial['seed']}, validation ratio {meta['shipped']['validation_ratio']:.3f})")
    return target


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="svdp_app.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("run_out", help="the --out folder of train.py --seeds ... --ray (with --refresh: a shipped "
                                   "agent's report folder, agents/trained/<name>)")
    p.add_argument("--refresh", action="store_true",
                   help="run the shipped report in RUN_OUT again with its own policies and seeds (the suite's "
                        "present metrics), keep its training seeds, rewrite its targets")
    p.add_argument("--name", default=None, help="file name of the shipped agent (default from its metadata)")
    p.add_argument("--dest", default=str(TRAINED_DIR), help="destination folder (default agents/trained)")
    p.add_argument("--workers", type=int, default=None, help="benchmark worker processes (default: all cores)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        if args.refresh:
            refresh(args.run_out, args.workers, progress=not args.no_progress)
        else:
            ship(args.run_out, args.name, args.dest, args.workers, progress=not args.no_progress)
    except (ValueError, ConfigError) as exc:
        print(f"svdp_app.ship: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
