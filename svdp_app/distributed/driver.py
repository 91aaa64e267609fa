"""Training and evaluation on Ray: seeds and sweeps as Ray Tune trials, benchmark episodes as Ray tasks.

    python train.py --seeds 0,1,2 --ray                  # embedded local Ray instance (same as --ray local)
    python train.py --seeds 0,1,2 --ray auto             # an existing cluster (ray start --head ...)
    python train.py --sweep sweep.yaml --seeds 0,1 --ray auto

Every (hyperparameter sample, seed) pair is one Tune trial (``tune.with_resources``,
``--cpus-per-trial`` CPUs, torch / numba / OpenMP limited to them). A trial trains with the
building blocks of :mod:`agents.training` into its usual run folder (``OUT/seed_<k>/`` or, for a
sweep, ``OUT/sample_<j>/seed_<k>/``) and, after each periodic evaluation
(:class:`agents.training.PeriodicEvaluation`), reports to Tune with a checkpoint (model, replay
buffer, evaluation log); in a sweep the report carries the validation-suite metric that ASHA
compares. A trial whose worker dies is restarted from its last checkpoint
(``FailureConfig(max_failures=...)``); each start is logged in the run folder's ``attempts.jsonl``,
each report Tune has taken (with its checkpoint) in ``tune_reports.jsonl``.

Afterwards the driver runs the benchmark suites (:mod:`svdp_gym.protocol`) restricted to the
trained direction (and ``--suite-cases``) on Ray: the validation suite on every finished trial,
the test suite on every seed (a sweep: on the seeds of the sample selected on the validation
suite only) and writes ``OUT/summary.json`` / ``summary.md`` and the suites' reports
(``OUT/benchmark_validation/``, ``OUT/benchmark_test/``).

The run folders must be on a filesystem every node sees (the trials write there, the driver
reads there, and Tune keeps its checkpoints in ``OUT/tune``). See docs/distributed.md.

Ray is imported inside the functions only: the env and the single-machine workflow never load it.
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import functools
import json
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

from svdp_gym import protocol as bm

from .config import ConfigError
from .store import plain, write_json

if TYPE_CHECKING:
    from .training import RunConfig

LOCAL = "local"
"""``--ray`` address that starts an embedded Ray instance in this process."""
RESOLVER = "agents.benchmark:resolve_policy"
"""Builds baselines and saved agents inside the workers (:func:`agents.benchmark.resolve_policy`)."""
METRIC = "validation_ratio"
"""What a sweep's trials report and ASHA minimises: the validation-suite aggregate, the
geometric mean over cases of the agent's rms velocity error relative to the conservative baseline's."""
DISTRIBUTIONS = ("loguniform", "uniform", "choice", "randint")
"""Search-space entries of a sweep file, each mapping to the ``ray.tune`` function of that name."""
SWEEP_KEYS = ("num_samples", "seed", "scheduler", "space")
SCHEDULER_KEYS = ("grace_period", "reduction_factor")


# ----------------------------------------------------------------------------- Ray connection


def connect(address: str = LOCAL, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray; True when it started an embedded instance (``local``).

    ``local`` starts one with ``num_cpus`` CPUs (default: all); ``auto`` joins the cluster of this
    machine (``ray start`` or ``RAY_ADDRESS``); ``ray://host:port`` (Ray Client) or a GCS
    ``host:port`` joins that cluster. Already connected: nothing happens.
    """
    import ray

    if not isinstance(address, str) or not address:
        raise ConfigError(f"--ray address must be 'local', 'auto', 'ray://host:port' or 'host:port', got {address!r}")
    if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
        raise ConfigError(f"--ray-cpus must be an integer >= 1, got {num_cpus!r}")
    if ray.is_initialized():
        return False
    if address == LOCAL:
        ray.init(num_cpus=num_cpus, include_dashboard=False)
        return True
    if num_cpus is not None:
        raise ConfigError("--ray-cpus applies to --ray local only (a cluster has the CPUs its nodes started with)")
    try:
        ray.init(address=address)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ConfigError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from None
    return False


def limit_threads(cpus: int, load: bool = True) -> int:
    """Keep torch, numba and OpenMP to ``cpus`` threads in this process (and the ones it starts);
    the torch thread count. ``load=False`` leaves torch and numba unloaded if they are: the
    environment variables then set their thread counts when something imports them."""
    n = max(1, int(cpus))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = str(n)
    if load or "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    if load or "torch" in sys.modules:
        import torch

        torch.set_num_threads(n)
        return torch.get_num_threads()
    return n


# ----------------------------------------------------------------------------- suites on Ray


def suite_subset(name: str, direction: str | None = None, patterns: Sequence[str] = (),
                 episodes: int | None = None) -> bm.Suite:
    """The named suite with only the cases of ``direction`` whose names match one of ``patterns``
    (fnmatch globs such as ``*/thesis_*/nominal``; none: every case); ``episodes`` per stochastic case."""
    try:
        suite = bm.get_suite(name, episodes)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    cases = tuple(c for c in suite.cases if (direction is None or c.direction == direction)
                  and (not patterns or any(fnmatch.fnmatchcase(c.name, p) for p in patterns)))
    if not cases:
        raise ConfigError(f"no case of the {name} suite matches direction {direction!r} and --suite-cases "
                          f"{' '.join(patterns)!r}; case names look like {suite.cases[0].name!r}")
    return bm.Suite(suite.name, suite.purpose, cases)


Episodes = dict[tuple[str, int], "dict[str, float] | None"]
"""Per-episode metrics of one policy keyed by (case name, seed); None where it does not apply."""


def episodes_of(report: Mapping, name: str) -> Episodes:
    """The per-episode metrics of policy ``name`` in a :func:`svdp_gym.protocol.run_suite` report."""
    out: Episodes = {}
    for case, entry in report["policies"][name]["cases"].items():
        seeds = report["cases"][case]["seeds"]
        if entry["metrics"] is None:
            out.update({(case, s): None for s in seeds})
        else:
            out.update({(case, e["seed"]): {k: v for k, v in e.items() if k != "seed"} for e in entry["episodes"]})
    return out


def combine(suite: bm.Suite, policies: Sequence[tuple[str, Any, Episodes]], *, reference: str = bm.REFERENCE_POLICY,
            n_resamples: int = bm.BOOTSTRAP_RESAMPLES) -> dict:
    """One report (:func:`svdp_gym.protocol.build_report`) of (name, spec, episodes) run separately."""
    named = [(name, spec) for name, spec, _ in policies]
    results = {(p, c, s): episodes[(case.name, s)] for p, (_, _, episodes) in enumerate(policies)
               for c, case in enumerate(suite.cases) for s in case.seeds}
    return bm.build_report(suite, named, results, reference=reference, n_resamples=n_resamples)


def _run_chunk(name: str, spec: Any, chunk: bm.Suite, resolver: str | Callable) -> Episodes:
    """A Ray task: ``chunk``'s episodes of one policy, in this worker, by the pool's own runner."""
    limit_threads(1, load=False)  # a baseline needs no torch
    report = bm.run_suite({name: spec}, chunk, workers=1, progress=False, resolver=resolver, n_resamples=1)
    return episodes_of(report, name)


def _chunks(suite: bm.Suite, n: int) -> list[bm.Suite]:
    """``suite``'s episodes dealt, longest first, into at most ``n`` sub-suites of the same cases."""
    tasks = sorted(((c, s) for c in suite.cases for s in c.seeds), key=lambda t: -t[0].periods)
    n = max(1, min(n, len(tasks)))
    out = []
    for i in range(n):
        seeds: dict[str, list[int]] = {}
        for case, seed in tasks[i::n]:
            seeds.setdefault(case.name, []).append(seed)
        cases = tuple(dataclasses.replace(c, seeds=tuple(seeds[c.name])) for c in suite.cases if c.name in seeds)
        out.append(bm.Suite(suite.name, suite.purpose, cases))
    return out


def _named(policy_specs: Mapping[str, Any] | Sequence[Any]) -> list[tuple[str, Any]]:
    if isinstance(policy_specs, Mapping):
        named = [(str(k), v) for k, v in policy_specs.items()]
    elif isinstance(policy_specs, (str, os.PathLike)) or not isinstance(policy_specs, Iterable):
        raise TypeError("policy_specs must be a sequence of specs or a mapping name -> spec")
    else:
        named = [(bm.spec_name(s), s) for s in policy_specs]
    names = [n for n, _ in named]
    if not named or len(set(names)) != len(names):
        raise ValueError(f"policy names must be unique and at least one, got {names}")
    return named


def run_suite_on_ray(policy_specs: Mapping[str, Any] | Sequence[Any], suite: str | bm.Suite = "test",
                     seeds: int | None = None, progress: bool = True, *, resolver: str | Callable = RESOLVER,
                     reference: str = bm.REFERENCE_POLICY, n_resamples: int = bm.BOOTSTRAP_RESAMPLES,
                     address: str | None = None, chunks_per_cpu: int = 2) -> dict:
    """:func:`svdp_gym.protocol.run_suite` with the episodes spread over the Ray cluster as tasks.

    Each task runs a share of one policy's episodes (longest first, about ``chunks_per_cpu`` tasks
    per cluster CPU and policy) through ``run_suite(..., workers=1)``, the runner the process
    pool uses; the report is built from all episodes by ``build_report``, so it is the one
    ``run_suite`` returns for the same arguments. ``address``: connect first (see :func:`connect`);
    None uses the current connection or starts a local instance.
    """
    import ray

    named = _named(policy_specs)
    if isinstance(suite, bm.Suite):
        if seeds is not None:
            raise ValueError("seeds applies to a named suite; a Suite object carries its own seeds")
        the_suite = suite
    else:
        the_suite = bm.get_suite(suite, seeds)
    bm.load_resolver(resolver)  # fail here, not in every task
    started = connect(address or LOCAL) if address is not None or not ray.is_initialized() else False
    try:
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1)(_run_chunk)
        pending = {remote.remote(name, spec, chunk, resolver): (name, chunk.episodes())
                   for name, spec in named
                   for chunk in _chunks(the_suite, math.ceil(chunks_per_cpu * cpus / len(named)))}
        total, done = the_suite.episodes() * len(named), 0
        episodes: dict[str, Episodes] = {name: {} for name, _ in named}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            name, n = pending.pop(ready[0])
            episodes[name].update(ray.get(ready[0]))
            done += n
            if progress:
                print(f"{the_suite.name} suite on Ray: {done}/{total} episodes", file=sys.stderr, flush=True)
    finally:
        if started:
            ray.shutdown()
    return combine(the_suite, [(name, spec, episodes[name]) for name, spec in named], reference=reference,
                   n_resamples=n_resamples)


# ----------------------------------------------------------------------------- sweep files


def parse_seeds(text: str | Sequence[int]) -> list[int]:
    """``"0,1,2"`` -> [0, 1, 2]: distinct training seeds (below the validation seeds)."""
    try:
        seeds = [int(s) for s in text.split(",")] if isinstance(text, str) else [int(s) for s in text]
    except ValueError:
        raise ConfigError(f"--seeds must be comma-separated integers such as 0,1,2, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds must list distinct seeds, got {text!r}")
    bad = [s for s in seeds if s not in bm.TRAINING_SEEDS]
    if bad:
        raise ConfigError(f"--seeds must lie in [0, {bm.TRAINING_SEEDS.stop}) (training seeds), got {bad}")
    return seeds


@dataclass(frozen=True)
class Sweep:
    """A sweep file: ``num_samples`` hyperparameter sets drawn (with ``seed``) from ``space``."""

    space: dict[str, dict[str, list]]
    num_samples: int = 4
    seed: int = 0
    grace_period: int | None = None
    """ASHA's first rung in agent steps (default: the run's eval_freq)."""
    reduction_factor: float = 2.0

    def samples(self) -> list[dict[str, Any]]:
        """The drawn hyperparameter sets, each a mapping SB3 constructor argument -> value."""
        import numpy as np
        from ray import tune

        rng = np.random.RandomState(self.seed)
        domains = {key: getattr(tune, kind)(*args) if kind != "choice" else tune.choice(args)
                   for key, entry in self.space.items() for kind, args in entry.items()}
        return [{key: plain(domain.sample(random_state=rng)) for key, domain in domains.items()}
                for _ in range(self.num_samples)]


def load_sweep(path: str | Path, algo: str) -> Sweep:
    """Read and check a sweep YAML file (see docs/distributed.md for the format)."""
    import inspect

    import yaml

    from .config import algo_class

    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise ConfigError(f"cannot read the sweep file {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"sweep file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or set(data) - set(SWEEP_KEYS) or "space" not in data:
        raise ConfigError(f"sweep file {path}: a mapping with 'space' and optionally {', '.join(SWEEP_KEYS[:3])}")
    accepted = set(inspect.signature(algo_class(algo).__init__).parameters) - {"self", "policy", "env", "seed",
                                                                              "device", "verbose"}
    space = data["space"]
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"sweep file {path}: 'space' must map hyperparameter names to distributions")
    for key, entry in space.items():
        if key not in accepted:
            raise ConfigError(f"sweep file {path}: {key!r} is not a {algo} hyperparameter "
                              f"(accepted: {', '.join(sorted(accepted))})")
        if not isinstance(entry, dict) or len(entry) != 1 or next(iter(entry)) not in DISTRIBUTIONS:
            kinds = ", ".join(f"{{{k}: [...]}}" for k in DISTRIBUTIONS)
            raise ConfigError(f"sweep file {path}: {key} must be one of {kinds}, got {entry!r}")
        kind, args = next(iter(entry.items()))
        ok = isinstance(args, list) and (len(args) >= 1 if kind == "choice" else len(args) == 2 and
                                         all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args)
                                         and args[0] < args[1] and (kind != "loguniform" or args[0] > 0))
        if not ok:
            raise ConfigError(f"sweep file {path}: {key}: {kind} takes "
                              f"{'a non-empty list of values' if kind == 'choice' else '[low, high] with low < high'}"
                              f"{' and low > 0' if kind == 'loguniform' else ''}, got {args!r}")
    scheduler = data.get("scheduler") or {}
    if not isinstance(scheduler, dict) or set(scheduler) - set(SCHEDULER_KEYS):
        raise ConfigError(f"sweep file {path}: 'scheduler' takes {', '.join(SCHEDULER_KEYS)}")
    sweep = Sweep(space=space, num_samples=data.get("num_samples", 4), seed=data.get("seed", 0),
                  grace_period=scheduler.get("grace_period"), reduction_factor=scheduler.get("reduction_factor", 2.0))
    if not isinstance(sweep.num_samples, int) or isinstance(sweep.num_samples, bool) or sweep.num_samples < 1:
        raise ConfigError(f"sweep file {path}: num_samples must be an integer >= 1, got {sweep.num_samples!r}")
    if sweep.grace_period is not None and (not isinstance(sweep.grace_period, int) or sweep.grace_period < 1):
        raise ConfigError(f"sweep file {path}: scheduler.grace_period must be an integer >= 1 (agent steps)")
    if not isinstance(sweep.reduction_factor, (int, float)) or sweep.reduction_factor <= 1:
        raise ConfigError(f"sweep file {path}: scheduler.reduction_factor must be > 1")
    return sweep


# ----------------------------------------------------------------------------- the trials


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

    from .training import PeriodicEvaluation, agent_metadata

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
    import ray
    from ray import tune
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    from .config import algo_class
    from .training import agent_metadata, build_model, evaluate_run, limit_reference, make_training_env, \
        write_run_files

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
    env = DummyVecEnv([functools.partial(make_training_env, config, i) for i in range(config.n_envs)])
    env.seed(config.seed)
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
    callbacks = [CheckpointCallback(max(config.checkpoint_freq // config.n_envs, 1), str(out / "checkpoints"),
                                    name_prefix="model"), evaluation]
    remaining = config.n_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(remaining, callback=CallbackList(callbacks), progress_bar=False,
                    reset_num_timesteps=resume is None)
    if not pending:  # resumed from a checkpoint at the full budget: its final evaluation
        evaluation.init_callback(model)
        evaluation.run()
    train_s = time.time() - t0
    model.save(out / "model.zip")
    meta = {**agent_metadata(config, config.label), "train_wall_s": round(train_s, 1),
            "ray_node_id": attempt["node_id"], "attempts": attempt["attempt"]}
    write_json(out / "model.json", meta)
    if (out / "best_model.zip").exists():
        write_json(out / "best_model.json",
                   {**meta, "label": config.label.replace("this run", "this run, best periodic eval")})
    env.close()
    evaluate_run(config, out, plan.episodes, plan.eval_seed)
    if resume is not None:
        shutil.rmtree(resume, ignore_errors=True)
    metrics, ckpt = pending[-1]
    tune.report({**metrics, "finished": True}, checkpoint=tune.Checkpoint.from_directory(str(ckpt)))
    shutil.rmtree(ckpt, ignore_errors=True)


def _trial_dirname(trial) -> str:
    return f"sample_{trial.config['sample']}_seed_{trial.config['seed']}"


# ----------------------------------------------------------------------------- the driver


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
    from .config import env_name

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
    validation = suite_subset("validation", config.direction, options.suite_cases, options.suite_episodes)
    test = suite_subset("test", config.direction, options.suite_cases, options.suite_episodes)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    started = connect(options.address, options.ray_cpus)
    try:
        cluster = {"address": options.address, "nodes": len([n for n in ray.nodes() if n["Alive"]]),
                   "cpus": int(ray.cluster_resources().get("CPU", 0))}
        if cluster["cpus"] < options.cpus_per_trial:
            raise ConfigError(f"--cpus-per-trial {options.cpus_per_trial} exceeds the cluster's {cluster['cpus']} CPUs")
        ref_report = run_suite_on_ray({bm.REFERENCE_POLICY: bm.REFERENCE_POLICY}, validation, progress=False)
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
            tune_config=tune.TuneConfig(scheduler=scheduler, trial_dirname_creator=_trial_dirname),
            run_config=tune.RunConfig(name="tune", storage_path=str(out), verbose=1,
                                      failure_config=tune.FailureConfig(max_failures=options.max_failures),
                                      checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
        grid = tuner.fit()
        trials = [_trial_entry(plan, result) for result in grid]
        train_s = time.time() - t0
        summary = _evaluate_and_summarise(plan, trials, validation, test, ref_report, cluster, options, sweep)
    finally:
        if started:
            ray.shutdown()
    summary["wall_s"] = {"training": round(train_s, 1), "total": round(time.time() - t0, 1)}
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_markdown(summary))
    print(summary_markdown(summary))
    print(f"wrote {out / 'summary.json'} and {out / 'summary.md'}")
    return summary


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


def selected_model(run_dir: str | Path) -> Path:
    """The model a run reports, as train.py does: ``best_model.zip`` (the checkpoint chosen on the
    periodic validation sample) where the run wrote one, else the final ``model.zip``."""
    best = Path(run_dir) / "best_model.zip"
    return best if best.exists() else Path(run_dir) / "model.zip"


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
        report = run_suite_on_ray(todo, suite, progress=False)
        have.update({name: episodes_of(report, name) for name in todo})
    return [(t["name"], str(selected_model(t["run_dir"])), have[t["name"]]) for t in trials]


def _figures(report: Mapping, names: Sequence[str]) -> dict[str, Any]:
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


def _evaluate_and_summarise(plan: Plan, trials: list[dict], validation: bm.Suite, test: bm.Suite, ref_report: dict,
                            cluster: dict, options: Options, sweep: Sweep | None) -> dict:
    finished = [t for t in trials if t["status"] == "finished"]
    summary: dict[str, Any] = {
        "mode": "sweep" if sweep else "seeds", "algo": plan.base.algo, "env_id": plan.base.env_id,
        "n_timesteps": plan.base.n_timesteps, "seeds": list(options.seeds), "ray": cluster,
        "cpus_per_trial": options.cpus_per_trial, "max_failures": options.max_failures,
        "suites": {s.name: {"cases": [c.name for c in s.cases], "episodes": s.episodes(),
                            "episodes_per_stochastic_case": options.suite_episodes or bm.DEFAULT_EPISODES}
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
    summary["validation"] = _figures(val_report, [t["name"] for t in finished])
    chosen = finished
    if sweep:
        summary["sweep"] = {"space": sweep.space, "num_samples": sweep.num_samples, "seed": sweep.seed,
                            "scheduler": {"name": "ASHA", "time_attr": "timesteps", "metric": METRIC, "mode": "min",
                                          "grace_period": sweep.grace_period or plan.base.eval_freq,
                                          "reduction_factor": sweep.reduction_factor},
                            "samples": [dict(s) for s in plan.samples]}
        summary["selection"] = _select(plan, trials, summary["validation"]["per_trial"], options.seeds)
        chosen = [t for t in finished if t["sample"] == summary["selection"]["sample"]]
    from .training import baselines_of  # the direction's baselines, so that a seed's report can ship as is

    test_report = run_suite_on_ray({**{b: b for b in baselines_of(plan.base.direction)},
                                    **{t["name"]: str(selected_model(t["run_dir"])) for t in chosen}},
                                   test, progress=False)
    bm.write_report(test_report, plan.out / "benchmark_test")
    summary["test"] = _figures(test_report, [t["name"] for t in chosen])
    summary["reports"] = {"validation": "benchmark_validation/benchmark.json", "test": "benchmark_test/benchmark.json"}
    return summary


def _select(plan: Plan, trials: Sequence[dict], validation: Mapping[str, dict], seeds: Sequence[int]) -> dict:
    """The sample with the lowest mean validation ratio over its seeds, among those whose every seed
    finished. Only the validation suite is looked at."""
    scores = {}
    for j in range(len(plan.samples)):
        mine = [t for t in trials if t["sample"] == j]
        if len(mine) == len(seeds) and all(t["status"] == "finished" for t in mine):
            scores[j] = sum(validation[t["name"]]["ratio"] for t in mine) / len(mine)
    if not scores:
        raise RuntimeError("no sample has all its seeds finished, so none can be selected")
    best = min(scores, key=scores.get)
    return {"sample": best, "hyperparams": dict(plan.samples[best]), "validation_ratio_mean_over_seeds": scores[best],
            "scores": {str(j): s for j, s in scores.items()},
            "rule": "lowest mean over seeds of the validation-suite ratio; the test suite is run on this sample only"}


def _fmt(stat: Mapping | None, digits: int = 3) -> str:
    if not stat:
        return "n/a"
    lo, hi = stat["ci95"]
    mean = f"{stat['mean']:.{digits}f}"
    return mean if stat["n"] == 1 else f"{mean} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary_markdown(summary: Mapping) -> str:
    from svdp_gym.protocol.rollout import format_table

    lines = [f"# Distributed run: {summary['algo']} on {summary['env_id']}, {summary['n_timesteps']} steps "
             f"({summary['mode']})", "",
             f"Ray: {summary['ray']['address']}, {summary['ray']['nodes']} node(s), {summary['ray']['cpus']} CPUs; "
             f"{summary['cpus_per_trial']} CPU(s) per trial; max_failures {summary['max_failures']}.", "",
             "## Trials", ""]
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
                 "ratio": "n/a" if f["ratio"] is None else _fmt(
                     {"mean": f["ratio"], "ci95": f["ratio_ci95_over_episodes"], "n": len(info["cases"])}),
                 "held": "n/a" if f["held_out_ratio"] is None else f"{f['held_out_ratio']:.3f}",
                 "term": str(f["cases_terminated"])} for name, f in summary[suite]["per_trial"].items()]
        over = summary[suite]["over_trials"]
        rows.append({"trial": "mean over trials", "ratio": _fmt(over.get("ratio")),
                     "held": _fmt(over.get("held_out_ratio")), "term": _fmt(over.get("cases_terminated"), 1)})
        lines.append(format_table(rows, [("trial", "trial"), ("ratio", "all cases"), ("held", "held-out cases"),
                                         ("term", "cases with a termination")]))
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """``train.py --seeds / --ray / --sweep``: resolve the configuration and run :func:`run_distributed`."""
    from .config import DEFAULT_ENV, direction_of, parse_kwargs

    try:
        import ray.tune  # noqa: F401
    except ImportError:
        raise ConfigError("--seeds, --sweep and --ray need Ray Tune: pip install 'svdp-gym[distributed]'") from None
    from .training import resolve_config

    seeds = parse_seeds(args.seeds) if args.seeds else [args.seed]
    env_id = args.env or DEFAULT_ENV
    direction_of(env_id)
    options = Options(seeds=tuple(seeds), address=args.ray or LOCAL, sweep=Path(args.sweep) if args.sweep else None,
                      cpus_per_trial=args.cpus_per_trial, ray_cpus=args.ray_cpus, suite_episodes=args.suite_episodes,
                      suite_cases=tuple(args.suite_cases or ()), max_failures=args.max_failures)
    config = resolve_config(args.algo, env_id, parse_kwargs(args.env_kwargs), seed=seeds[0], residual=args.residual,
                            residual_scale=args.residual_scale, n_timesteps=args.timesteps, n_envs=args.n_envs,
                            eval_freq=args.eval_freq, checkpoint_freq=args.checkpoint_freq)
    summary = run_distributed(config, options, Path(args.out) if args.out else None, episodes=args.episodes,
                              eval_seed=args.eval_seed)
    return 1 if summary["failed"] else 0
