"""The suites of :mod:`svdp_gym.protocol` on Ray: the episodes as Ray tasks, one report as the pool gives."""
from __future__ import annotations

import dataclasses
import math
import sys
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from agents.config import ConfigError
from agents.job_report import select_cases
from agents.resolver import RESOLVER
from svdp_gym import protocol as bm

from .connect import LOCAL, connect, limit_threads

if TYPE_CHECKING:
    from agents.run_config import RunConfig


def suite_subset(name: str, direction: str | None = None, patterns: Sequence[str] = (),
                 episodes: int | None = None) -> bm.Suite:
    """The named suite with only the cases of ``direction`` whose names match one of ``patterns``
    (fnmatch globs such as ``*/thesis_*/nominal``; none: every case); ``episodes`` per stochastic case."""
    try:
        suite = bm.get_suite(name, episodes)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return select_cases(suite, patterns, None if direction is None else [direction])


SMALL_RUN_STEPS = 10_000
"""Below this budget (agent steps) a distributed run is a small one: see :func:`evaluation_suites`."""
SMALL_RUN_TEST_EPISODES = 1
"""A small run's test episodes per stochastic case (the suite's own: 10)."""


def evaluation_suites(config: RunConfig, patterns: Sequence[str] = (),
                      episodes: int | None = None) -> tuple[bm.Suite, bm.Suite, str | None]:
    """The validation and test suites the driver runs after the trials, and the note the summary
    gives when they are not the full suites of the direction.

    Why: the full suites are 95 episodes per policy each on a directional id, which a short
    (smoke) run would spend most of its time on. With neither ``patterns`` (``--suite-cases``)
    nor ``episodes`` (``--suite-episodes``), a run of fewer than :data:`SMALL_RUN_STEPS` agent
    steps uses the periodic evaluation's validation sample (:func:`agents.validation_sample.
    validation_sample`) and the test suite at :data:`SMALL_RUN_TEST_EPISODES` episode per
    stochastic case; ``--suite-episodes 10`` asks for the full suites."""
    validation = suite_subset("validation", config.direction, patterns, episodes)
    test = suite_subset("test", config.direction, patterns, episodes)
    if patterns or episodes is not None or config.n_timesteps >= SMALL_RUN_STEPS:
        return validation, test, None
    from agents.validation_sample import validation_sample

    sample = validation_sample(config)
    small_test = suite_subset("test", config.direction, (), SMALL_RUN_TEST_EPISODES)
    note = (f"a small run ({config.n_timesteps} < {SMALL_RUN_STEPS} agent steps): the validation suite is the "
            f"periodic evaluation's sample ({len(sample.cases)} of {len(validation.cases)} cases, "
            f"{sample.episodes()} of {validation.episodes()} episodes per policy) and the test suite runs "
            f"{SMALL_RUN_TEST_EPISODES} of {bm.DEFAULT_EPISODES} episodes per stochastic case ({small_test.episodes()} "
            f"of {test.episodes()} per policy); --suite-episodes {bm.DEFAULT_EPISODES} runs the full suites")
    return sample, small_test, note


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

    named = bm.named_specs(policy_specs)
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
