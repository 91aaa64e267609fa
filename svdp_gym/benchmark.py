"""The benchmark protocol: held-out validation and test suites, a parallel runner and the report.

Training, checkpoint selection and the reported figures must not all see the same episodes,
or evaluation cannot tell learning from memorising one trajectory. The protocol:

* **training** draws its references from :mod:`svdp_gym.references` (``trajectory="random"``)
  and seeds its environments with seeds in :data:`TRAINING_SEEDS` (below 1 000 000);
* the **validation** suite is for checkpoint selection and tuning (hyperparameters,
  controller gains, reward weights); its stochastic episodes use :data:`VALIDATION_SEEDS`;
* the **test** suite is for reported figures only; its stochastic episodes use
  :data:`TEST_SEEDS`. **Nothing is tuned or selected on the test suite**: run it once per
  finished policy and report what comes out.

Each suite holds named cases for the three ids (positive, negative, full). A case is plain
data: the env id, its kwargs (a :class:`~svdp_gym.trajectories.Trajectory` built with the
builders of :mod:`svdp_gym.references`, ``sensor_noise``, ``randomize``) and its seeds. The
trajectories: the thesis quintic and ramp (chapter 4), strokes at a quarter and half the
thesis' 187.5 mm/s over partial and shifted strokes and at the pumps' speed limit
(:func:`svdp_gym.references.speed_limit_m_s`: 203 / 213 mm/s; 1.25x, 234 mm/s, is more than
the 28 cc pump's ideal flow gives moving out, 226 mm/s, and than the plant reaches moving in
at full servo speed, 229 mm/s, see tests/test_references.py), and for the full id a sinusoid
and a multi-segment motion. The validation cases
use other speeds, positions and blends than the test cases. The **thesis trajectories are in
both suites on purpose**: they are the published comparison points, so the nominal thesis
episodes of the two suites are the same episode (deterministic), and the aggregate reports
a held-out figure over the other cases as well.

Conditions: ``nominal`` (ideal sensors, nominal plant, deterministic: one episode),
``sensor_noise`` (section 8.2 position noise and the SA2 estimate), ``randomize`` (plant
parameters drawn at reset) and ``both``; the stochastic ones run :data:`DEFAULT_EPISODES`
seeds. To keep a two-baseline test run to a few minutes on two cores, the thesis
trajectories run all four conditions and the other trajectories ``nominal`` and ``both``
(:data:`OTHER_CONDITIONS`).

:func:`run_suite` runs every (policy, case, seed) episode in a process pool and returns the
report: per policy and case the mean and 95 % bootstrap interval of the metrics in
:data:`METRICS`, and per policy the geometric mean over cases of its rms velocity error
relative to the conservative baseline's, with a bootstrap interval that resamples episodes
within cases (stratified, paired on seeds), in the spirit of rliable (Agarwal et al. 2021).
Policies are passed as picklable specs and built inside each worker by a resolver, so this
module imports neither the baselines nor the agents.
"""
from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from svdp_gym import references as ref
from svdp_gym import trajectories as tr
from svdp_gym.constants import DIRECTION_SIGNS, ENV_IDS
from svdp_gym.trajectories import Trajectory

TRAINING_SEEDS = range(0, 1_000_000)
"""Seeds training may give its environments (and nothing else uses)."""
VALIDATION_SEEDS = range(1_000_000, 2_000_000)
"""Seeds of the validation suite's stochastic episodes."""
TEST_SEEDS = range(2_000_000, 3_000_000)
"""Seeds of the test suite's stochastic episodes."""
SEED_RANGES = {"training": TRAINING_SEEDS, "validation": VALIDATION_SEEDS, "test": TEST_SEEDS}

DEFAULT_EPISODES = 10
"""Episodes (seeds) per stochastic case."""
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
REFERENCE_POLICY = "conservative"
"""The aggregate is each policy's rms velocity error relative to this policy's."""

METRICS: dict[str, str] = {
    "rms_velocity_error_mm_s": "rms velocity error [mm/s]",
    "rms_position_error_mm": "rms position error [mm]",
    "time_above_limit_s": "time above 25 bar [s]",
    "max_limit_excess_bar": "max excess over 25 bar [bar]",
    "valve_throttled_energy_j": "valve-throttled energy [J]",
    "hydraulic_energy_j": "pump hydraulic energy [J]",
    "terminated": "terminated (fraction of episodes)",
}
"""Reported per case: the env's ``episode_metrics`` keys (svdp_gym.reward) plus ``terminated``."""

ENV_ID_OF = {direction: env_id for env_id, direction in ENV_IDS.items()}


@dataclass(frozen=True)
class Condition:
    """Sensor and plant setting of a case; stochastic ones need several seeds."""

    name: str
    sensor_noise: bool
    randomize: bool

    @property
    def stochastic(self) -> bool:
        return self.sensor_noise or self.randomize


CONDITIONS = {c.name: c for c in (Condition("nominal", False, False), Condition("sensor_noise", True, False),
                                  Condition("randomize", False, True), Condition("both", True, True))}
THESIS_CONDITIONS = ("nominal", "sensor_noise", "randomize", "both")
"""Conditions of the thesis trajectories."""
OTHER_CONDITIONS = ("nominal", "both")
"""Conditions of the other trajectories (kept short so a test run takes minutes)."""


@dataclass(frozen=True)
class Case:
    """One benchmark case: an env configuration and the seeds its episodes reset with."""

    name: str
    env_id: str
    trajectory: Trajectory
    condition: str
    seeds: tuple[int, ...]
    thesis: bool = False
    """A thesis trajectory (shared by both suites); the others are held out."""

    def __post_init__(self) -> None:
        if self.env_id not in ENV_IDS:
            raise ValueError(f"env_id must be one of {sorted(ENV_IDS)}, got {self.env_id!r}")
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {sorted(CONDITIONS)}, got {self.condition!r}")
        if not self.seeds or not all(isinstance(s, int) and s >= 0 for s in self.seeds):
            raise ValueError(f"seeds must be a non-empty tuple of ints >= 0, got {self.seeds!r}")
        if self.trajectory.direction != DIRECTION_SIGNS[ENV_IDS[self.env_id]]:
            raise ValueError(f"case {self.name!r}: trajectory direction {self.trajectory.direction} does not fit {self.env_id}")

    @property
    def direction(self) -> str:
        return ENV_IDS[self.env_id]

    @property
    def env_kwargs(self) -> dict[str, Any]:
        c = CONDITIONS[self.condition]
        return {"trajectory": self.trajectory, "sensor_noise": c.sensor_noise, "randomize": c.randomize}

    @property
    def periods(self) -> int:
        """Control periods of one episode (the env runs to the end of the evaluation window)."""
        t = self.trajectory
        return len(t) if t.direction == 0 else t.evaluation_window[1]


@dataclass(frozen=True)
class Suite:
    name: str
    purpose: str
    cases: tuple[Case, ...]

    def __post_init__(self) -> None:
        names = [c.name for c in self.cases]
        if len(set(names)) != len(names):
            raise ValueError(f"suite {self.name!r} has duplicate case names")

    def episodes(self) -> int:
        return sum(len(c.seeds) for c in self.cases)


# ----------------------------------------------------------------------------- the suites

_V = tr.CRUISE_SPEED_M_S
_SHORT = dict(initial_rest_s=0.5, final_dwell_s=1.0)


def _thesis(builder: Callable[[], Trajectory], kind: str) -> Trajectory:
    t = builder()
    return dataclasses.replace(t, description={"family": "thesis", "kind": kind, "speed_m_s": tr.CRUISE_SPEED_M_S,
                                               "blend_s": tr.BLEND_TIME_S if kind == "quintic" else 0.0})


def _trajectories(suite: str) -> dict[str, list[tuple[str, Trajectory, bool]]]:
    """(name, trajectory, is_thesis) per direction; the two suites differ except for the thesis ones."""
    lim_p, lim_n = ref.speed_limit_m_s(1), ref.speed_limit_m_s(-1)
    out: dict[str, list[tuple[str, Trajectory, bool]]] = {
        "positive": [("thesis_quintic", _thesis(lambda: tr.quintic(1), "quintic"), True),
                     ("thesis_ramp", _thesis(lambda: tr.ramp(1), "ramp"), True)],
        "negative": [("thesis_quintic", _thesis(lambda: tr.quintic(-1), "quintic"), True),
                     ("thesis_ramp", _thesis(lambda: tr.ramp(-1), "ramp"), True)],
        "full": [("thesis_quintic", _thesis(lambda: tr.full("quintic"), "quintic"), True),
                 ("thesis_ramp", _thesis(lambda: tr.full("ramp"), "ramp"), True)],
    }
    s = ref.stroke
    if suite == "test":
        out["positive"] += [
            ("slow_partial_0.25x", s(0.30, 0.45, 0.25 * _V, blend_time_s=0.8, **_SHORT), False),
            ("half_shifted_0.5x", s(0.45, 0.80, 0.5 * _V, blend_time_s=0.8, **_SHORT), False),
            ("fast_limit", s(0.05, 0.80, lim_p, blend_time_s=1.0, **_SHORT), False),
        ]
        out["negative"] += [
            ("slow_partial_0.25x", s(0.60, 0.45, 0.25 * _V, blend_time_s=0.8, **_SHORT), False),
            ("half_shifted_0.5x", s(0.80, 0.45, 0.5 * _V, blend_time_s=0.8, **_SHORT), False),
            ("fast_limit", s(0.80, 0.05, lim_n, blend_time_s=1.0, **_SHORT), False),
        ]
        out["full"] += [
            ("sinusoid", ref.sinusoid(0.45, 0.20, 0.15, 1, start="low", **_SHORT), False),
            ("multi_segment", ref.multi_segment(0.15, [0.60, 0.35, 0.55], [0.15, 0.20, 0.06], [0.5, 0.5, 1.0],
                                                blend_time_s=0.5, initial_rest_s=0.5), False),
        ]
    elif suite == "validation":
        out["positive"] += [
            ("slow_partial_0.35x", s(0.55, 0.75, 0.35 * _V, blend_time_s=0.6, **_SHORT), False),
            ("half_shifted_0.6x", s(0.15, 0.50, 0.6 * _V, blend_time_s=0.6, **_SHORT), False),
            ("fast_1.04x", s(0.08, 0.78, 1.04 * _V, blend_time_s=0.6, **_SHORT), False),
        ]
        out["negative"] += [
            ("slow_partial_0.35x", s(0.30, 0.10, 0.35 * _V, blend_time_s=0.6, **_SHORT), False),
            ("half_shifted_0.6x", s(0.75, 0.40, 0.6 * _V, blend_time_s=0.6, **_SHORT), False),
            ("fast_1.04x", s(0.78, 0.08, 1.04 * _V, blend_time_s=0.6, **_SHORT), False),
        ]
        out["full"] += [
            ("sinusoid", ref.sinusoid(0.40, 0.15, 0.20, 1, start="high", **_SHORT), False),
            ("multi_segment", ref.multi_segment(0.70, [0.30, 0.55, 0.20], [0.18, 0.08, 0.12], [0.5, 0.5, 1.0],
                                                blend_time_s=0.6, initial_rest_s=0.5), False),
        ]
    else:
        raise ValueError(f"suite must be one of {SUITES}, got {suite!r}")
    assert lim_p > 1.04 * _V and lim_n > 1.04 * _V  # every case speed is within the pumps' limit
    return out


SUITES = ("validation", "test")
PURPOSE = {"validation": "checkpoint selection and tuning", "test": "reported figures only: nothing is tuned or selected on it"}


def get_suite(name: str = "test", episodes: int | None = None) -> Suite:
    """The named suite; ``episodes`` seeds per stochastic case (default :data:`DEFAULT_EPISODES`)."""
    if name not in SUITES:
        raise ValueError(f"suite must be one of {SUITES}, got {name!r}")
    n = DEFAULT_EPISODES if episodes is None else episodes
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    first = SEED_RANGES[name].start
    cases = []
    for direction, entries in _trajectories(name).items():
        for traj_name, traj, thesis in entries:
            for condition in (THESIS_CONDITIONS if thesis else OTHER_CONDITIONS):
                seeds = tuple(range(first, first + n)) if CONDITIONS[condition].stochastic else (first,)
                cases.append(Case(f"{direction}/{traj_name}/{condition}", ENV_ID_OF[direction], traj, condition,
                                  seeds, thesis))
    return Suite(name, PURPOSE[name], tuple(cases))


# ----------------------------------------------------------------------------- statistics


def bootstrap_ci(values: Sequence[float], n_resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED,
                 confidence: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``values``; [x, x] for a single value."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"values must be a non-empty 1-D sequence, got shape {x.shape}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(n_resamples), x.size))].mean(axis=1)
    alpha = 0.5 * (1.0 - confidence)
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def summarize(values: Sequence[float], n_resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> dict:
    """{"mean", "ci95", "n"} of one metric over a case's episodes."""
    lo, hi = bootstrap_ci(values, n_resamples, seed)
    return {"mean": float(np.mean(values)), "ci95": [lo, hi], "n": len(values)}


def ratio_geomean(pairs: Sequence[tuple[Sequence[float], Sequence[float]]], n_resamples: int = BOOTSTRAP_RESAMPLES,
                  seed: int = BOOTSTRAP_SEED) -> dict:
    """Geometric mean over cases of mean(policy) / mean(reference), with a stratified bootstrap.

    ``pairs``: per case the policy's and the reference's per-seed values on the same seeds.
    Each resample draws seed indices with replacement within every case (the same indices
    for both, so the pairing by seed is kept) and recomputes the geometric mean.
    """
    if not pairs:
        raise ValueError("pairs must not be empty")
    rng = np.random.default_rng(seed)
    logs = np.zeros(int(n_resamples))
    point = 0.0
    for policy_values, reference_values in pairs:
        p = np.asarray(policy_values, dtype=np.float64)
        r = np.asarray(reference_values, dtype=np.float64)
        if p.shape != r.shape or p.ndim != 1 or p.size == 0:
            raise ValueError(f"each pair must hold two equal-length 1-D value lists, got {p.shape} and {r.shape}")
        point += math.log(p.mean() / r.mean())
        idx = rng.integers(0, p.size, size=(int(n_resamples), p.size))
        logs += np.log(p[idx].mean(axis=1) / r[idx].mean(axis=1))
    k = len(pairs)
    lo, hi = np.quantile(np.exp(logs / k), [0.025, 0.975])
    return {"mean": math.exp(point / k), "ci95": [float(lo), float(hi)], "n": k}


# ----------------------------------------------------------------------------- the runner


def load_resolver(resolver: str | Callable) -> Callable:
    """A resolver callable from itself or an import string ``"package.module:function"``."""
    if callable(resolver):
        return resolver
    if not isinstance(resolver, str) or resolver.count(":") != 1:
        raise TypeError(f"resolver must be a callable or 'module:function', got {resolver!r}")
    module, name = resolver.split(":")
    fn = getattr(importlib.import_module(module), name, None)
    if not callable(fn):
        raise ValueError(f"resolver {resolver!r}: {module} has no callable {name!r}")
    return fn


class _Runner:
    """Runs episodes of (policy, case, seed) tasks; policies resolved once per direction."""

    def __init__(self, cases: Sequence[Case], specs: Sequence[tuple[str, Any]], resolver: str | Callable) -> None:
        self.cases = tuple(cases)
        self.specs = tuple(specs)
        self.resolver = load_resolver(resolver)
        self._policies: dict[tuple[int, str], Any] = {}

    def policy(self, p: int, direction: str) -> Any:
        key = (p, direction)
        if key not in self._policies:
            policy = self.resolver(self.specs[p][1], direction)
            if policy is not None and not hasattr(policy, "predict"):
                raise TypeError(f"resolver returned {type(policy).__name__} for {self.specs[p][0]!r}: no predict method")
            self._policies[key] = policy
        return self._policies[key]

    def run(self, p: int, c: int, seed: int) -> tuple[int, int, int, dict | None]:
        import gymnasium as gym

        from svdp_gym.evaluation import rollout

        case = self.cases[c]
        policy = self.policy(p, case.direction)
        if policy is None:
            return p, c, seed, None
        env = gym.make(case.env_id, **case.env_kwargs)
        try:
            result = rollout(policy, env, seed)
        finally:
            env.close()
        metrics = {k: float(result.metrics.get(k, math.nan)) for k in METRICS if k != "terminated"}
        metrics["terminated"] = float(result.terminated)
        return p, c, seed, metrics


_WORKER: _Runner | None = None
"""The runner of a pool worker process, set once by :func:`_init_worker` (one per process)."""


def _init_worker(cases: Sequence[Case], specs: Sequence[tuple[str, Any]], resolver: str | Callable) -> None:
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass
    try:
        import numba
        numba.set_num_threads(1)
    except (ImportError, ValueError):
        pass
    global _WORKER
    _WORKER = _Runner(cases, specs, resolver)


def _run_task(task: tuple[int, int, int]) -> tuple[int, int, int, dict | None]:
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run(*task)


def spec_name(spec: Any) -> str:
    if isinstance(spec, (str, os.PathLike)):
        text = os.fspath(spec)
        path = Path(text)
        return path.stem if path.suffix in (".zip", ".json") else (path.name if os.sep in text else text)
    raise TypeError(f"policy specs without a name must be str or paths, got {type(spec).__name__}; pass a dict name -> spec")


def _named_specs(policy_specs: Mapping[str, Any] | Sequence[Any]) -> list[tuple[str, Any]]:
    if isinstance(policy_specs, Mapping):
        named = [(str(k), v) for k, v in policy_specs.items()]
    elif isinstance(policy_specs, (str, os.PathLike)) or not isinstance(policy_specs, Iterable):
        raise TypeError("policy_specs must be a sequence of specs or a mapping name -> spec")
    else:
        named = [(spec_name(s), s) for s in policy_specs]
    if not named:
        raise ValueError("policy_specs must not be empty")
    names = [n for n, _ in named]
    if len(set(names)) != len(names):
        raise ValueError(f"policy names must be unique, got {names}")
    return named


class _Progress:
    """tqdm when installed, else a counter on stderr every 5 %."""

    def __init__(self, total: int, label: str, enabled: bool) -> None:
        self.total, self.done, self.label, self.bar = total, 0, label, None
        self.enabled = enabled
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, desc=label, unit="ep", file=sys.stderr)
            except ImportError:
                pass

    def update(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        elif self.enabled and (self.done == self.total or self.done % max(1, self.total // 20) == 0):
            print(f"{self.label}: {self.done}/{self.total} episodes", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_suite(policy_specs: Mapping[str, Any] | Sequence[Any], suite: str | Suite = "test", seeds: int | None = None,
              workers: int | None = None, progress: bool = True, *, resolver: str | Callable,
              reference: str = REFERENCE_POLICY, n_resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """Evaluate every policy on every case of ``suite`` and return the report (see :func:`write_json`).

    policy_specs: specs (names or paths; the name is the spec, or a path's stem) or a mapping
    name -> spec. ``resolver(spec, direction)`` (a module-level callable or its import string
    ``"module:function"``) builds the policy inside each worker, or returns None where the
    policy does not apply to that direction (its cases are reported as n/a). seeds: episodes
    per stochastic case (default 10). workers: processes (default: the available cores; 1 runs
    in this process). Figures do not depend on ``workers``.
    """
    named = _named_specs(policy_specs)
    if isinstance(suite, Suite):
        if seeds is not None:
            raise ValueError("seeds applies to a named suite; a Suite object carries its own seeds")
        the_suite = suite
    else:
        the_suite = get_suite(suite, seeds)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n_workers = cores if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"workers must be an integer >= 1 or None, got {workers!r}")
    cases = the_suite.cases
    # longest episodes first, so the pool does not end on one long straggler
    tasks = sorted(((p, c, s) for p in range(len(named)) for c, case in enumerate(cases) for s in case.seeds),
                   key=lambda t: -cases[t[1]].periods)
    results: dict[tuple[int, int, int], dict | None] = {}
    label = f"{the_suite.name} suite"
    if n_workers == 1:
        runner = _Runner(cases, named, resolver)
        bar = _Progress(len(tasks), label, progress)
        try:
            for task in tasks:
                p, c, s, m = runner.run(*task)
                results[(p, c, s)] = m
                bar.update()
        finally:
            bar.close()
    else:
        load_resolver(resolver)  # fail here, not in every worker
        import multiprocessing

        # fork: workers start at once and scripts need no __main__ guard. This process has built
        # no policy (the workers resolve them), so there are no torch threads to fork, and the
        # progress bar (a tqdm monitor thread) starts after the first submit has forked every worker.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        with ProcessPoolExecutor(max_workers=min(n_workers, len(tasks)), mp_context=multiprocessing.get_context(method),
                                 initializer=_init_worker, initargs=(cases, named, resolver)) as pool:
            futures = [pool.submit(_run_task, t) for t in tasks]
            bar = _Progress(len(tasks), label, progress)
            try:
                for future in as_completed(futures):
                    p, c, s, m = future.result()
                    results[(p, c, s)] = m
                    bar.update()
            finally:
                bar.close()
    return build_report(the_suite, named, results, reference=reference, n_resamples=n_resamples)


def build_report(the_suite: Suite, named: Sequence[tuple[str, Any]], results: Mapping[tuple[int, int, int], dict | None],
                 reference: str = REFERENCE_POLICY, n_resamples: int = BOOTSTRAP_RESAMPLES) -> dict:
    """The JSON-ready report from per-episode metrics keyed by (policy index, case index, seed)."""
    cases = the_suite.cases
    report: dict[str, Any] = {
        "suite": the_suite.name,
        "purpose": the_suite.purpose,
        "protocol": {
            "seed_ranges": {k: [r.start, r.stop] for k, r in SEED_RANGES.items()},
            "bootstrap": {"resamples": int(n_resamples), "seed": BOOTSTRAP_SEED, "interval": "percentile, 95 %"},
            "aggregate": f"geometric mean over cases of mean rms velocity error / {reference}'s",
        },
        "cases": {c.name: {"env_id": c.env_id, "condition": c.condition, "thesis": c.thesis, "seeds": list(c.seeds),
                           "trajectory": {"name": c.trajectory.name, **c.trajectory.description}} for c in cases},
        "policies": {},
    }
    per_seed: dict[str, dict[str, list[dict] | None]] = {}
    for p, (name, spec) in enumerate(named):
        entry: dict[str, Any] = {"spec": os.fspath(spec) if isinstance(spec, (str, os.PathLike)) else repr(spec),
                                 "cases": {}}
        per_seed[name] = {}
        for c, case in enumerate(cases):
            episodes = [results[(p, c, s)] for s in case.seeds]
            if any(e is None for e in episodes):
                entry["cases"][case.name] = {"metrics": None, "applicable": False}
                per_seed[name][case.name] = None
                continue
            metrics = {k: summarize([e[k] for e in episodes], n_resamples) for k in METRICS}
            entry["cases"][case.name] = {
                "metrics": metrics,
                "any_terminated": any(e["terminated"] > 0 for e in episodes),
                "episodes": [{"seed": s, **e} for s, e in zip(case.seeds, episodes)],
            }
            per_seed[name][case.name] = episodes
        report["policies"][name] = entry
    for name in report["policies"]:
        report["policies"][name]["aggregate"] = _aggregate(name, per_seed, cases, reference, n_resamples)
    return report


def _aggregate(name: str, per_seed: Mapping[str, Mapping[str, list[dict] | None]], cases: Sequence[Case],
               reference: str, n_resamples: int) -> dict:
    mine = per_seed[name]
    applicable = [c for c in cases if mine[c.name] is not None]
    out: dict[str, Any] = {
        "reference": reference,
        "cases": len(applicable),
        "cases_terminated": sum(any(e["terminated"] > 0 for e in mine[c.name]) for c in applicable),
        "rms_velocity_error_ratio_geomean": None,
        "held_out_rms_velocity_error_ratio_geomean": None,
    }
    if reference not in per_seed:
        out["note"] = f"{reference!r} was not run, so there is no ratio"
        return out
    key = "rms_velocity_error_mm_s"
    both = [c for c in applicable if per_seed[reference][c.name] is not None]
    pairs = {c.name: ([e[key] for e in mine[c.name]], [e[key] for e in per_seed[reference][c.name]]) for c in both}
    if pairs:
        out["rms_velocity_error_ratio_geomean"] = ratio_geomean(list(pairs.values()), n_resamples)
    held_out = [pairs[c.name] for c in both if not c.thesis]
    if held_out:
        out["held_out_rms_velocity_error_ratio_geomean"] = ratio_geomean(held_out, n_resamples)
    return out


# ----------------------------------------------------------------------------- writers


def write_json(report: Mapping, path: str | os.PathLike) -> Path:
    """``{"suite", "policies": {name: {"cases": {case: {"metrics": {metric: {"mean", "ci95", "n"}}}},
    "aggregate"}}}`` plus the case definitions and the protocol, indented."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    return path


def _fmt(stat: Mapping | None, digits: int = 2) -> str:
    if stat is None:
        return "n/a"
    lo, hi = stat["ci95"]
    if stat["n"] == 1 or lo == hi:
        return f"{stat['mean']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


_COLUMNS = (("rms_velocity_error_mm_s", "rms v err [mm/s]", 2), ("rms_position_error_mm", "rms x err [mm]", 2),
            ("time_above_limit_s", "t > 25 bar [s]", 3), ("max_limit_excess_bar", "max excess [bar]", 2),
            ("valve_throttled_energy_j", "valve E [J]", 0), ("hydraulic_energy_j", "pump E [J]", 0))


def markdown(report: Mapping) -> str:
    """Readable tables: the aggregate, rms velocity error per case and policy, then per-policy details."""
    from svdp_gym.evaluation import format_table

    policies = report["policies"]
    purpose = report.get("purpose")
    lines = [f"# Benchmark: {report['suite']} suite" + (f", for {purpose}" if purpose else ""), "",
             "Mean over the case's episodes with the 95 % bootstrap interval in brackets (none for a single, "
             "deterministic episode); n/a: the policy does not exist for that id.", "", "## Aggregate", ""]
    rows = []
    for name, entry in policies.items():
        agg = entry["aggregate"]
        rows.append({"policy": name, "all": _fmt(agg["rms_velocity_error_ratio_geomean"], 3),
                     "held": _fmt(agg["held_out_rms_velocity_error_ratio_geomean"], 3),
                     "cases": str(agg["cases"]), "term": str(agg["cases_terminated"])})
    ref_name = next(iter(policies.values()))["aggregate"]["reference"] if policies else REFERENCE_POLICY
    lines.append(format_table(rows, [("policy", "policy"), ("all", f"rms v err / {ref_name} (geo. mean, all cases)"),
                                     ("held", "same, held-out cases"), ("cases", "cases"),
                                     ("term", "cases with a termination")]))
    lines += ["", "## rms velocity error [mm/s] per case", ""]
    rows = []
    for case in report["cases"]:
        row = {"case": case}
        for name, entry in policies.items():
            row[name] = _fmt(entry["cases"][case]["metrics"] and entry["cases"][case]["metrics"]["rms_velocity_error_mm_s"])
        rows.append(row)
    lines.append(format_table(rows, [("case", "case")] + [(n, n) for n in policies]))
    for name, entry in policies.items():
        lines += ["", f"## {name}", ""]
        rows = []
        for case, data in entry["cases"].items():
            m = data["metrics"]
            row = {"case": case, "term": "n/a" if m is None else ("yes" if data["any_terminated"] else "no")}
            for key, _, digits in _COLUMNS:
                row[key] = "n/a" if m is None else _fmt(m[key], digits)
            rows.append(row)
        lines.append(format_table(rows, [("case", "case")] + [(k, h) for k, h, _ in _COLUMNS] + [("term", "terminated")]))
    return "\n".join(lines) + "\n"


def write_markdown(report: Mapping, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(markdown(report))
    return path


def plot_report(report: Mapping, path: str | os.PathLike) -> Path:
    """Per-case rms velocity error (log scale) with its 95 % interval, one marker series per policy."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cases = list(report["cases"])
    policies = report["policies"]
    fig = Figure(figsize=(9, 1.5 + 0.26 * len(cases)), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    k = max(len(policies), 1)
    for i, (name, entry) in enumerate(policies.items()):
        ys, xs, lo, hi = [], [], [], []
        for j, case in enumerate(cases):
            m = entry["cases"][case]["metrics"]
            if m is None:
                continue
            stat = m["rms_velocity_error_mm_s"]
            ys.append(j + (i - (k - 1) / 2) * 0.8 / k)
            xs.append(stat["mean"])
            lo.append(stat["mean"] - stat["ci95"][0])
            hi.append(stat["ci95"][1] - stat["mean"])
        ax.errorbar(xs, ys, xerr=[lo, hi], fmt="o", ms=3.5, lw=1, capsize=2, color=f"C{i % 10}", label=name)
    ax.set_yticks(range(len(cases)), cases, fontsize=7)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("rms velocity error [mm/s] (mean, 95 % bootstrap interval)")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{report['suite']} suite")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def write_report(report: Mapping, out_dir: str | os.PathLike) -> dict[str, Path]:
    """benchmark.json, benchmark.md and benchmark.png in ``out_dir``."""
    out = Path(out_dir)
    return {"json": write_json(report, out / "benchmark.json"), "md": write_markdown(report, out / "benchmark.md"),
            "png": plot_report(report, out / "benchmark.png")}
