"""The driver of a distributed run: the trials on Ray Tune, then the suites on the finished ones, the summary."""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from agents.config import ConfigError, env_name
from agents.job_report import baselines_of
from agents.run_folder import selected_model
from agents.store import write_json
from svdp_gym import protocol as bm

from .connect import LOCAL, connect
from .selection import select_sample
from .summary import suite_figures, summary_markdown
from .suites import Episodes, combine, episodes_of, evaluation_suites, run_suite_on_ray
from .sweeps import METRIC, Sweep, load_sweep
from .trials import Plan, read_attempts, train_trial, trial_dirname

if TYPE_CHECKING:
    from agents.run_config import RunConfig


@dataclass(frozen=True)
class Options:
    """The distributed run's options (``train.py --seeds / --ray / --sweep ...``)."""

    seeds: tuple[int, ...]
    address: str = LOCAL
    sweep: Path | None = None
    cpus_per_trial: int = 1
    ray_cpus: int | None = None
    suite_episodes: int | None = None
    suite_cases: tuple[str, ...] = ()
    max_failures: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.cpus_per_trial, bool) or not isinstance(self.cpus_per_trial, int) or self.cpus_per_trial < 1:
            raise ConfigError(f"--cpus-per-trial must be an integer >= 1, got {self.cpus_per_trial!r}")
        if isinstance(self.max_failures, bool) or not isinstance(self.max_failures, int) or self.max_failures < 0:
            raise ConfigError(f"--max-failures must be an integer >= 0, got {self.max_failures!r}")


def default_out_dir(config: RunConfig) -> Path:
    return Path("runs") / f"ray_{config.algo}_{env_name(config.env_id)}_{time.strftime('%Y%m%d-%H%M%S')}"


def run_distributed(config: RunConfig, options: Options, out: Path | None = None, *, episodes: int = 1,
                    eval_seed: int = 0, command: Sequence[str] | None = None) -> dict:
    """Train ``options.seeds`` (x the sweep's samples) as Tune trials, run the suites, write the summary.

    ``config`` is the resolved configuration of the first seed; returns the summary
    (``OUT/summary.json``).
    """
    import ray
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    out = (Path(out) if out else default_out_dir(config)).resolve()
    if (out / "tune").exists() or (out / "summary.json").exists():
        raise ConfigError(f"{out} already holds a distributed run; choose another --out")
    sweep = load_sweep(options.sweep, config.algo) if options.sweep else None
    samples = tuple(sweep.samples()) if sweep else ({},)
    validation, test, scope_note = evaluation_suites(config, options.suite_cases, options.suite_episodes)
    if scope_note:
        _say(scope_note)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    started = connect(options.address, options.ray_cpus)
    try:
        cluster = {"address": options.address, "nodes": len([n for n in ray.nodes() if n["Alive"]]),
                   "cpus": int(ray.cluster_resources().get("CPU", 0))}
        if cluster["cpus"] < options.cpus_per_trial:
            raise ConfigError(f"--cpus-per-trial {options.cpus_per_trial} exceeds the cluster's {cluster['cpus']} CPUs")
        _say(f"{bm.REFERENCE_POLICY} on the validation suite ({validation.episodes()} episodes), the reference")
        ref_report = run_suite_on_ray({bm.REFERENCE_POLICY: bm.REFERENCE_POLICY}, validation)
        reference = episodes_of(ref_report, bm.REFERENCE_POLICY)
        plan = Plan(base=config, out=out, samples=samples, sweep=sweep is not None,
                    command=tuple(command if command is not None else [sys.executable, *sys.argv]),
                    episodes=episodes, eval_seed=eval_seed, validation=validation if sweep else None,
                    reference=reference if sweep else None)
        scheduler = None
        if sweep:
            scheduler = ASHAScheduler(time_attr="timesteps", metric=METRIC, mode="min", max_t=config.n_timesteps,
                                      grace_period=min(sweep.grace_period or config.eval_freq, config.n_timesteps),
                                      reduction_factor=sweep.reduction_factor)
        trainable = tune.with_resources(tune.with_parameters(train_trial, plan=plan), {"cpu": options.cpus_per_trial})
        tuner = tune.Tuner(
            trainable,
            param_space={"sample": tune.grid_search(list(range(len(samples)))),
                         "seed": tune.grid_search(list(options.seeds))},
            tune_config=tune.TuneConfig(scheduler=scheduler, trial_dirname_creator=trial_dirname),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=1,
                                      failure_config=tune.FailureConfig(max_failures=options.max_failures),
                                      checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
        grid = tuner.fit()
        trials = [_trial_entry(plan, result) for result in grid]
        train_s = time.time() - t0
        _say(f"{len(trials)} trial(s) done in {train_s:.0f} s; now the suites on the finished ones")
        summary = _evaluate_and_summarise(plan, trials, validation, test, ref_report, cluster, options, sweep)
        if scope_note:
            summary["suite_scope"] = scope_note
    finally:
        if started:
            ray.shutdown()
    summary["wall_s"] = {"training": round(train_s, 1), "total": round(time.time() - t0, 1)}
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_markdown(summary))
    print(summary_markdown(summary))
    print(f"wrote {out / 'summary.json'} and {out / 'summary.md'}")
    return summary


def _say(line: str) -> None:
    """A phase of the run on stderr (the suites' progress lines go there too)."""
    print(f"distributed: {line}", file=sys.stderr, flush=True)


def _trial_entry(plan: Plan, result) -> dict[str, Any]:
    sample, seed = int(result.config["sample"]), int(result.config["seed"])
    run_dir = plan.run_dir(sample, seed)
    attempts = read_attempts(run_dir)
    metrics = result.metrics or {}
    finished = bool(metrics.get("finished")) and (run_dir / "model.zip").exists()
    status = "finished" if finished else ("error" if result.error else "stopped by the scheduler")
    return {"name": plan.name(sample, seed), "sample": sample, "seed": seed, "run_dir": str(run_dir),
            "status": status, "model": str(selected_model(run_dir)) if finished else None,
            "error": None if result.error is None else str(result.error).splitlines()[0],
            "timesteps": metrics.get("timesteps"), "attempts": len(attempts), "retried": len(attempts) > 1,
            "resumed_from_timesteps": [a["resumed_from_timesteps"] for a in attempts[1:]],
            "node_ids": sorted({a["node_id"] for a in attempts}), "pids": [a["pid"] for a in attempts],
            "threads": metrics.get("threads"), METRIC: metrics.get(METRIC),
            "hyperparams": plan.samples[sample]}


def _agent_episodes(plan: Plan, trials: Sequence[dict], suite: bm.Suite, reuse_validation: bool) -> list[tuple]:
    """(name, spec, episodes) of the finished ``trials``' selected models on ``suite``: the trial's own
    final validation episodes where it wrote them for that model, the rest run on Ray now."""
    have: dict[str, Episodes] = {}
    todo = {}
    for t in trials:
        path = Path(t["run_dir"]) / "validation_episodes.json"
        model = selected_model(t["run_dir"])
        if reuse_validation and path.exists() and model.name == "model.zip":
            data = json.loads(path.read_text())
            have[t["name"]] = {(c, int(s)): m for c, s, m in data["episodes"]}
        else:
            todo[t["name"]] = str(model)
    if todo:
        _say(f"{len(todo)} trial model(s) on the {suite.name} suite ({suite.episodes()} episodes each)")
        report = run_suite_on_ray(todo, suite)
        have.update({name: episodes_of(report, name) for name in todo})
    return [(t["name"], str(selected_model(t["run_dir"])), have[t["name"]]) for t in trials]


def _evaluate_and_summarise(plan: Plan, trials: list[dict], validation: bm.Suite, test: bm.Suite, ref_report: dict,
                            cluster: dict, options: Options, sweep: Sweep | None) -> dict:
    finished = [t for t in trials if t["status"] == "finished"]
    summary: dict[str, Any] = {
        "mode": "sweep" if sweep else "seeds", "algo": plan.base.algo, "env_id": plan.base.env_id,
        "n_timesteps": plan.base.n_timesteps, "seeds": list(options.seeds), "ray": cluster,
        "cpus_per_trial": options.cpus_per_trial, "max_failures": options.max_failures,
        "suites": {s.name: {"cases": [c.name for c in s.cases], "episodes": s.episodes(),
                            "episodes_per_stochastic_case": max(len(c.seeds) for c in s.cases)}
                   for s in (validation, test)},
        "trials": trials, "retried": [t["name"] for t in trials if t["retried"]],
        "failed": [t["name"] for t in trials if t["status"] == "error"],
    }
    if not finished:
        summary["note"] = "no trial finished, so there are no suite figures"
        return summary
    reference = (bm.REFERENCE_POLICY, bm.REFERENCE_POLICY, episodes_of(ref_report, bm.REFERENCE_POLICY))
    val_report = combine(validation, [reference, *_agent_episodes(plan, finished, validation, sweep is not None)])
    bm.write_report(val_report, plan.out / "benchmark_validation")
    summary["validation"] = suite_figures(val_report, [t["name"] for t in finished])
    chosen = finished
    if sweep:
        summary["sweep"] = {"space": sweep.space, "num_samples": sweep.num_samples, "seed": sweep.seed,
                            "scheduler": {"name": "ASHA", "time_attr": "timesteps", "metric": METRIC, "mode": "min",
                                          "grace_period": sweep.grace_period or plan.base.eval_freq,
                                          "reduction_factor": sweep.reduction_factor},
                            "samples": [dict(s) for s in plan.samples]}
        summary["selection"] = select_sample(plan, trials, summary["validation"]["per_trial"], options.seeds)
        chosen = [t for t in finished if t["sample"] == summary["selection"]["sample"]]
    test_specs = {**{b: b for b in baselines_of(plan.base.direction)},
                  **{t["name"]: str(selected_model(t["run_dir"])) for t in chosen}}
    _say(f"{len(test_specs)} policies on the test suite ({test.episodes()} episodes each)")
    test_report = run_suite_on_ray(test_specs, test)
    bm.write_report(test_report, plan.out / "benchmark_test")
    summary["test"] = suite_figures(test_report, [t["name"] for t in chosen])
    summary["reports"] = {"validation": "benchmark_validation/benchmark.json", "test": "benchmark_test/benchmark.json"}
    return summary
