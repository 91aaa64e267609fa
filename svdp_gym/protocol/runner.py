"""The suite runner: every (policy, case, seed) episode in a process pool, then the report.

Policies are passed as picklable specs and built inside each worker by a resolver, so this
module imports neither the baselines nor the agents.
"""
from __future__ import annotations

import importlib
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from svdp_gym.protocol.report import build_report
from svdp_gym.protocol.suites import BOOTSTRAP_RESAMPLES, METRICS, REFERENCE_POLICY, Case, Suite, get_suite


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

        from svdp_gym.protocol.rollout import rollout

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


def named_specs(policy_specs: Mapping[str, Any] | Sequence[Any]) -> list[tuple[str, Any]]:
    """(name, spec) pairs of a mapping name -> spec or of a sequence of specs (named by :func:`spec_name`);
    TypeError on a lone spec, ValueError on none or on a name given twice."""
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
    named = named_specs(policy_specs)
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
