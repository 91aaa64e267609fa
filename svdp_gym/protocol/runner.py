"""The suite runner: every (policy, case, seed) episode in a process pool, then the report.

Policies are passed as picklable specs and built inside each worker by a resolver, so this
module imports neither the baselines nor the agents; or, with ``resolver=None``, as policy
objects (a callable ``obs -> action`` or anything with an SB3-style ``predict``), which run in
this process or in fork workers. ``batched=True`` runs all seeds of a case as one batch
(:mod:`svdp_gym.protocol.batched`). Ctrl-C cancels the queued episodes and terminates the
workers before the KeyboardInterrupt goes on.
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

    def __init__(self, cases: Sequence[Case], specs: Sequence[tuple[str, Any]], resolver: str | Callable | None) -> None:
        self.cases = tuple(cases)
        self.specs = tuple(specs)
        self.resolver = _objects if resolver is None else load_resolver(resolver)
        self._policies: dict[tuple[int, str], Any] = {}

    def policy(self, p: int, direction: str) -> Any:
        key = (p, direction)
        if key not in self._policies:
            policy = self.resolver(self.specs[p][1], direction)
            if policy is not None and not hasattr(policy, "predict"):
                raise TypeError(f"resolver returned {type(policy).__name__} for {self.specs[p][0]!r}: no predict method")
            self._policies[key] = policy
        return self._policies[key]

    def run_batch(self, p: int, c: int) -> list[tuple[int, int, int, dict | None]]:
        """All seeds of case ``c`` in one batch (a fresh policy from the resolver, so its state is its own)."""
        from svdp_gym.protocol.batched import run_case

        case = self.cases[c]
        policy = self.policy(p, case.direction)
        if policy is None:
            return [(p, c, s, None) for s in case.seeds]
        if self.resolver is not _objects:
            policy = self.resolver(self.specs[p][1], case.direction)
        return [(p, c, s, m) for s, m in zip(case.seeds, run_case(policy, case))]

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


def _objects(policy: Any, direction: str) -> Any:
    """The resolver of policy objects: the object itself (a callable wrapped), on every direction."""
    from svdp_gym.protocol.batched import as_policy

    return as_policy(policy)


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


def _run_task(task: tuple[int, ...]) -> list[tuple[int, int, int, dict | None]]:
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run_batch(*task) if len(task) == 2 else [_WORKER.run(*task)]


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

    def update(self, n: int = 1) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.enabled and (self.done == self.total or self.done % max(1, self.total // 20) < n):
            print(f"{self.label}: {self.done}/{self.total} episodes", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_suite(policy_specs: Mapping[str, Any] | Sequence[Any], suite: str | Suite = "test", seeds: int | None = None,
              workers: int | None = None, progress: bool = True, *, resolver: str | Callable | None,
              reference: str = REFERENCE_POLICY, n_resamples: int = BOOTSTRAP_RESAMPLES, batched: bool = False) -> dict:
    """Evaluate every policy on every case of ``suite`` and return the report (see :func:`write_json`).

    policy_specs: specs (names or paths; the name is the spec, or a path's stem) or a mapping
    name -> spec. ``resolver(spec, direction)`` (a module-level callable or its import string
    ``"module:function"``) builds the policy inside each worker, or returns None where the
    policy does not apply to that direction (its cases are reported as n/a). ``resolver=None``:
    the specs are policy objects (callables ``obs -> action`` or objects with ``predict``) that
    apply to every case; they run in this process or in fork workers (no pickling). seeds:
    episodes per stochastic case (default 10). workers: processes (default: the available
    cores; 1 runs in this process). batched: all seeds of a case as one batched env, one
    ``predict`` per period. Figures depend on neither ``workers`` nor ``batched``.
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
    if not isinstance(batched, bool):
        raise TypeError(f"batched must be True or False, got {batched!r}")
    import multiprocessing

    if resolver is None:
        for name, spec in named:
            _objects(spec, "")  # TypeError now on something that is no policy
        if n_workers > 1 and "fork" not in multiprocessing.get_all_start_methods():
            raise ValueError("policy objects (resolver=None) run in fork workers, which this platform lacks: "
                             "pass workers=1 or a resolver")
    else:
        load_resolver(resolver)  # fail here, not in every worker
    cases = the_suite.cases
    # longest episodes first, so the pool does not end on one long straggler
    tasks: list[tuple[int, ...]]
    if batched:
        tasks = sorted(((p, c) for p in range(len(named)) for c in range(len(cases))),
                       key=lambda t: -cases[t[1]].periods * len(cases[t[1]].seeds))
    else:
        tasks = sorted(((p, c, s) for p in range(len(named)) for c, case in enumerate(cases) for s in case.seeds),
                       key=lambda t: -cases[t[1]].periods)
    results: dict[tuple[int, int, int], dict | None] = {}
    label = f"{the_suite.name} suite"
    total = len(named) * the_suite.episodes()
    if n_workers == 1:
        runner = _Runner(cases, named, resolver)
        bar = _Progress(total, label, progress)
        try:
            for task in tasks:
                done = runner.run_batch(*task) if batched else [runner.run(*task)]
                for p, c, s, m in done:
                    results[(p, c, s)] = m
                bar.update(len(done))
        finally:
            bar.close()
    else:
        # fork: workers start at once and scripts need no __main__ guard. This process has built
        # no policy (the workers resolve them), so there are no torch threads to fork, and the
        # progress bar (a tqdm monitor thread) starts after the first submit has forked every worker.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        pool = ProcessPoolExecutor(max_workers=min(n_workers, len(tasks)), mp_context=multiprocessing.get_context(method),
                                   initializer=_init_worker, initargs=(cases, named, resolver))
        try:
            futures = [pool.submit(_run_task, t) for t in tasks]
            bar = _Progress(total, label, progress)
            try:
                for future in as_completed(futures):
                    done = future.result()
                    for p, c, s, m in done:
                        results[(p, c, s)] = m
                    bar.update(len(done))
            finally:
                bar.close()
        except BaseException:  # Ctrl-C or a failed episode: no queued episode starts, no worker outlives us
            _stop(pool)
            raise
        pool.shutdown(wait=True)
    return build_report(the_suite, named, results, reference=reference, n_resamples=n_resamples)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel the pool's queued work and terminate its workers (a SIGINT reaches them too)."""
    workers = list(getattr(pool, "_processes", {}).values())  # the executor has no public handle on them
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        if process.is_alive():
            process.terminate()
    for process in workers:
        process.join(timeout=5)


def evaluate_policy(policy: Any, suite: str | Suite = "validation", env_id: str | None = None,
                    episodes: int | None = None, cases: Sequence[str] | None = None, *,
                    others: Mapping[str, Any] | None = None, name: str = "policy", workers: int = 1,
                    batched: bool = True, progress: bool = False) -> dict:
    """The suite report of one's own ``policy`` (a callable ``obs -> action`` or an object with an
    SB3-style ``predict``) on the cases of ``env_id`` (None: every id; a policy acts on one id's
    observations, so pass its id), ``episodes`` per stochastic case, only the cases whose name
    matches one of the fnmatch globs ``cases``. ``others``: more policies by name, e.g.
    ``{"conservative": baselines.make("conservative", "positive")}`` for the ratio column."""
    import fnmatch

    from svdp_gym.constants import ENV_IDS

    the_suite = suite if isinstance(suite, Suite) else get_suite(suite, episodes)
    if isinstance(suite, Suite) and episodes is not None:
        raise ValueError("episodes applies to a named suite; a Suite object carries its own seeds")
    if env_id is not None and env_id not in ENV_IDS:
        raise ValueError(f"env_id must be one of {sorted(ENV_IDS)} or None, got {env_id!r}")
    if isinstance(cases, str):
        cases = [cases]
    chosen = tuple(c for c in the_suite.cases if (env_id is None or c.env_id == env_id)
                   and (not cases or any(fnmatch.fnmatchcase(c.name, g) for g in cases)))
    if not chosen:
        raise ValueError(f"cases: no {the_suite.name}-suite case of {env_id or 'any id'} matches {list(cases or [])}; "
                         f"names look like {the_suite.cases[0].name!r}")
    import dataclasses

    policies = {name: policy, **dict(others or {})}
    return run_suite(policies, dataclasses.replace(the_suite, cases=chosen), workers=workers, progress=progress,
                     resolver=None, batched=batched)
