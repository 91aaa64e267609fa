"""The trials of a distributed run: one (hyperparameter sample, seed) training run as a Ray Tune function trainable.

A trial trains with the building blocks of :mod:`agents.training` into its usual run folder
and, after each periodic evaluation, reports to Tune with a checkpoint (model, replay buffer,
evaluation log); in a sweep the report carries the validation-suite metric that ASHA compares.
A trial whose worker dies is restarted from its last checkpoint; each start is logged in the
run folder's ``attempts.jsonl``, each report Tune has taken in ``tune_reports.jsonl``.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from agents.resolver import RESOLVER
from agents.store import plain, write_json
from svdp_gym import protocol as bm

from .connect import limit_threads
from .suites import Episodes, combine, episodes_of
from .sweeps import METRIC

if TYPE_CHECKING:
    from agents.run_config import RunConfig


@dataclass(frozen=True)
class Plan:
    """What every trial of one distributed run shares (sent to the workers once)."""

    base: RunConfig
    out: Path
    samples: tuple[dict[str, Any], ...]
    sweep: bool
    command: tuple[str, ...]
    episodes: int
    eval_seed: int
    validation: bm.Suite | None = None
    """Suite a sweep's trials report at each periodic evaluation (None: no per-evaluation suite)."""
    reference: Episodes | None = None
    """The reference policy's episodes on ``validation``, run once by the driver."""

    def name(self, sample: int, seed: int) -> str:
        return f"sample_{sample}_seed_{seed}" if self.sweep else f"seed_{seed}"

    def run_dir(self, sample: int, seed: int) -> Path:
        return self.out / f"sample_{sample}" / f"seed_{seed}" if self.sweep else self.out / f"seed_{seed}"

    def config(self, sample: int, seed: int) -> RunConfig:
        return dataclasses.replace(self.base, seed=seed, hyperparams={**self.base.hyperparams, **self.samples[sample]})


def _make_reporting_evaluation():
    """The :class:`agents.training.PeriodicEvaluation` subclass of the trials (defined where torch is loaded)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from agents.periodic_evaluation import PeriodicEvaluation
    from agents.run_folder import agent_metadata

    class ReportingEvaluation(PeriodicEvaluation):
        """After each periodic evaluation: write a checkpoint, optionally run the validation suite,
        hand both to ``report(metrics, checkpoint_dir, final)``; resumes from a checkpoint's state."""

        def __init__(self, config, out, limit_ref, report, validate=None, tags=None, resume: Path | None = None):
            super().__init__(config, out, limit_ref)
            self.report, self.validate, self.tags = report, validate, dict(tags or {})
            if resume is not None:  # the evaluations up to the checkpoint, then go on from there
                state = json.loads((resume / "state.json").read_text())
                self.best, self.last = state["best"], state["last"]
                rows = (resume / "evaluations.csv").read_text().splitlines(keepends=True)[1:]
                with open(self.path, "a") as f:
                    f.writelines(rows)
                if (resume / "best_model.zip").exists():
                    shutil.copy(resume / "best_model.zip", self.out / "best_model.zip")

        def run(self) -> dict[str, float]:
            m = super().run()
            final = self.num_timesteps >= self.config.n_timesteps
            ckpt = Path(tempfile.mkdtemp(prefix="svdp_checkpoint_"))
            self.model.save(ckpt / "model.zip")
            write_json(ckpt / "model.json", agent_metadata(self.config, self.config.label))
            if isinstance(self.model, OffPolicyAlgorithm):
                self.model.save_replay_buffer(ckpt / "replay_buffer.pkl")
            shutil.copy(self.path, ckpt / "evaluations.csv")
            if (self.out / "best_model.zip").exists():
                shutil.copy(self.out / "best_model.zip", ckpt / "best_model.zip")
            write_json(ckpt / "state.json", {"timesteps": self.num_timesteps, "best": self.best, "last": self.last})
            metrics = {"timesteps": self.num_timesteps, **self.tags,
                       **{f"periodic_{k}": m.get(k, math.nan) for k in self.logged}}
            if self.validate is not None:
                metrics.update(self.validate(ckpt / "model.zip", final))
            self.report(metrics, ckpt, final)
            return m

    return ReportingEvaluation


def _record_attempt(out: Path, resumed_from: int | None) -> dict[str, Any]:
    """Append this start of the trial to ``attempts.jsonl``; the entry."""
    import ray

    path = out / "attempts.jsonl"
    previous = path.read_text().splitlines() if path.exists() else []
    entry = {"attempt": len(previous) + 1, "pid": os.getpid(), "node_id": ray.get_runtime_context().get_node_id(),
             "resumed_from_timesteps": resumed_from, "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
    with open(path, "a") as f:
        f.write(json.dumps(entry) + "\n")
    return entry


def read_attempts(out: Path) -> list[dict[str, Any]]:
    """The entries of a run folder's ``attempts.jsonl``, first start first."""
    path = Path(out) / "attempts.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _validator(plan: Plan, run_dir: Path) -> Callable[[Path, bool], dict[str, float]]:
    """The sweep's per-evaluation metric: the validation suite on a checkpoint's model, with the
    driver's reference episodes; the final model's episodes go to ``validation_episodes.json``.

    The episodes run in the trial's own process: a process pool would fork a Ray worker, and
    Ray tasks would need CPUs beyond the trial's reservation."""

    def validate(model_zip: Path, final: bool) -> dict[str, float]:
        name = "agent"
        report = bm.run_suite({name: str(model_zip)}, plan.validation, workers=1, progress=False,
                              resolver=RESOLVER, n_resamples=1)
        episodes = episodes_of(report, name)
        merged = combine(plan.validation, [(bm.REFERENCE_POLICY, bm.REFERENCE_POLICY, plan.reference),
                                           (name, str(model_zip), episodes)], n_resamples=1)
        agg = merged["policies"][name]["aggregate"]
        if final:
            write_json(run_dir / "validation_episodes.json",
                       {"suite": plan.validation.name, "episodes": [[c, s, m] for (c, s), m in episodes.items()]})
        held = agg["held_out_rms_velocity_error_ratio_geomean"]
        return {METRIC: agg["rms_velocity_error_ratio_geomean"]["mean"],
                f"held_out_{METRIC}": held["mean"] if held else math.nan}

    return validate


def train_trial(params: dict[str, int], plan: Plan) -> None:
    """The Tune function trainable: one (sample, seed) run, resumed from Tune's checkpoint if any.

    The steps of :func:`agents.training.train` (run files, env, model, CheckpointCallback and the
    periodic evaluation, model.zip / model.json / best_model.json) and the final
    :func:`agents.training.evaluate_run`, with a model and replay buffer loaded from the checkpoint
    on a restart and the periodic evaluation reporting to Tune.
    """
    from ray import tune
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import configure

    from agents.config import algo_class
    from agents.learner import build_model, checkpoint_callback, training_vec_env
    from agents.run_folder import evaluate_run, save_model, write_run_files
    from agents.validation_sample import limit_reference

    cpus = max(1, int(tune.get_context().get_trial_resources().required_resources.get("CPU", 1)))
    threads = limit_threads(cpus)
    sample, seed = int(params["sample"]), int(params["seed"])
    config, out = plan.config(sample, seed), plan.run_dir(sample, seed)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = tune.get_checkpoint()
    resume = Path(tempfile.mkdtemp(prefix="svdp_resume_")) if checkpoint else None
    if checkpoint:
        checkpoint.to_directory(str(resume))
    state = json.loads((resume / "state.json").read_text()) if resume else None
    attempt = _record_attempt(out, state["timesteps"] if state else None)
    tags = {"sample": sample, "seed": seed, "attempt": attempt["attempt"], "node_id": attempt["node_id"],
            "pid": attempt["pid"], "threads": threads}
    pending: list[tuple[dict, Path]] = []

    def report(metrics: dict, ckpt: Path, final: bool) -> None:
        if final:  # reported once the run folder is complete, so that a scheduler stop cannot cut it short
            pending.append((metrics, ckpt))
            return
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(ckpt)))
        shutil.rmtree(ckpt, ignore_errors=True)
        with open(out / "tune_reports.jsonl", "a") as f:  # Tune has registered the checkpoint once report returns
            f.write(json.dumps(plain(metrics)) + "\n")

    write_run_files(config, out, plan.command)
    t0 = time.time()
    env = training_vec_env(config)
    if resume is None:
        model = build_model(config, env)
    else:
        model = algo_class(config.algo).load(str(resume / "model.zip"), env=env, device="cpu")
        if (resume / "replay_buffer.pkl").exists():
            model.load_replay_buffer(str(resume / "replay_buffer.pkl"))
        if (out / "progress.csv").exists():  # the logger starts a new file; keep the earlier attempt's
            (out / "progress.csv").rename(out / f"progress.attempt{attempt['attempt'] - 1}.csv")
    model.set_logger(configure(str(out), ["csv"]))
    evaluation = _make_reporting_evaluation()(
        config, out, limit_reference(config), report,
        _validator(plan, out) if plan.validation is not None else None, tags, resume)
    callbacks = [checkpoint_callback(config, out), evaluation]
    remaining = config.n_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks), progress_bar=False,
                    reset_num_timesteps=resume is None)
    if not pending:  # resumed from a checkpoint at the full budget: its final evaluation
        evaluation.init_callback(model)
        evaluation.run()
    train_s = time.time() - t0
    save_model(model, config, out, train_wall_s=round(train_s, 1), ray_node_id=attempt["node_id"],
               attempts=attempt["attempt"])
    env.close()
    evaluate_run(config, out, plan.episodes, plan.eval_seed)
    if resume is not None:
        shutil.rmtree(resume, ignore_errors=True)
    metrics, ckpt = pending[-1]
    tune.report({**metrics, "finished": True}, checkpoint=tune.Checkpoint.from_directory(str(ckpt)))
    shutil.rmtree(ckpt, ignore_errors=True)


def trial_dirname(trial) -> str:
    """A trial's folder name under ``OUT/tune``."""
    return f"sample_{trial.config['sample']}_seed_{trial.config['seed']}"
