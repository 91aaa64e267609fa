"""Training runs: train an agent into its run folder, then the main job's evaluation and report.

A run folder (:mod:`agents.run_folder`) holds ``config.yaml``, ``command.txt``, ``seed.txt``,
``progress.csv`` (SB3 logger), ``evaluations.csv`` (:class:`PeriodicEvaluation` on a fixed
sample of the validation suite), ``checkpoints/``, ``model.zip`` + ``model.json``,
``best_model.zip`` + ``best_model.json``, ``learning_curve.png`` and ``evaluation.json``; :func:`run_job` adds the
test-suite report (``benchmark.json``, ``benchmark.md``, ``benchmark.png``).

The protocol of :mod:`svdp_gym.protocol`: training draws its references and plant from the
training seeds, the periodic evaluation and the choice of ``best_model.zip`` use the
validation suite only, and the test suite is run once, on the selected model, for the report.
The pieces live by concern: :mod:`agents.run_config` (the resolved configuration),
:mod:`agents.learner` (envs, model, logger), :mod:`agents.validation_sample` and
:mod:`agents.periodic_evaluation`, :mod:`agents.run_folder`, :mod:`agents.job_report`.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import torch
from stable_baselines3.common.callbacks import CallbackList

import baselines
from svdp_gym import protocol as bm

from .job_report import report_on_test_suite, verdict
from .learner import (LinearSchedule, build_model, checkpoint_callback, extra_callbacks, make_logger,
                      make_training_env, training_vec_env, wrap)
from .periodic_evaluation import PeriodicEvaluation
from .run_config import RunConfig, default_run_dir, resolve_config
from .run_folder import agent_metadata, evaluate_run, save_model, selected_model, write_run_files
from .store import plain
from .validation_sample import limit_reference, sample_episodes, validation_sample


def train(config: RunConfig, out: Path, *, progress_bar: bool = True, command: Sequence[str] | None = None,
          tensorboard: str | Path | None = None, verbose: bool = False) -> dict[str, Any]:
    """Train, save ``model.zip`` / ``model.json`` (and ``best_model.json``); returns the metadata.
    ``verbose``: SB3's logger tables on stdout too (else the progress bar and one line per evaluation)."""
    write_run_files(config, out, command if command is not None else [sys.executable, *sys.argv])
    print(f"run dir: {out}\nconfig: {json.dumps(plain(config))}", flush=True)
    t0 = time.time()
    env = training_vec_env(config)
    model = build_model(config, env, tensorboard, verbose=int(verbose))
    model.set_logger(make_logger(out, tensorboard, out.name, verbose=verbose))
    sample = validation_sample(config)
    print(f"validation sample ({len(sample.cases)} cases, {sample.episodes()} episodes per evaluation, every "
          f"{config.eval_freq} agent steps): {', '.join(c.name for c in sample.cases)}", flush=True)
    reference = sample_episodes(baselines.make(bm.REFERENCE_POLICY, config.direction), sample)
    callbacks = [checkpoint_callback(config, out),
                 PeriodicEvaluation(config, out, limit_reference(config, reference), reference=reference),
                 *extra_callbacks(config)]
    model.learn(config.n_timesteps, callback=CallbackList(callbacks), progress_bar=progress_bar)
    train_s = time.time() - t0
    meta = save_model(model, config, out, train_wall_s=round(train_s, 1))
    model.logger.close()
    env.close()
    print(f"trained {config.n_timesteps} steps in {train_s:.0f} s; saved {out / 'model.zip'}", flush=True)
    return meta


def run_job(config: RunConfig, out: Path | None = None, *, episodes: int = 1, eval_seed: int = 0,
            compare_after: bool = True, progress_bar: bool = True, threads: int = 1,
            command: Sequence[str] | None = None, tensorboard: str | Path | None = None,
            test_seeds: int | None = None, test_cases: Sequence[str] | None = None,
            workers: int | None = None, verbose: bool = False) -> Path:
    """Train, evaluate on the run's own variant and (unless ``compare_after`` is False) report the
    selected model (``best_model.zip``, else ``model.zip``) on the test subset; the run folder."""
    torch.set_num_threads(threads)
    out = Path(out) if out else default_run_dir(config)
    t0 = time.time()
    train(config, out, progress_bar=progress_bar, command=command, tensorboard=tensorboard, verbose=verbose)
    evaluate_run(config, out, episodes, eval_seed)
    if compare_after:
        report_on_test_suite(config, out, selected_model(out), seeds=test_seeds, case_globs=test_cases, workers=workers,
                             progress=progress_bar)
    print(f"total wall time {time.time() - t0:.0f} s; outputs in {out}", flush=True)
    return out


__all__ = [  # train and run_job, and the names this module had before its split (still importable from it)
    "LinearSchedule", "PeriodicEvaluation", "RunConfig", "agent_metadata", "build_model", "checkpoint_callback",
    "evaluate_run", "extra_callbacks", "limit_reference", "make_logger", "make_training_env", "report_on_test_suite",
    "resolve_config", "run_job", "save_model", "selected_model", "train", "training_vec_env", "validation_sample",
    "verdict", "wrap", "write_run_files",
]
