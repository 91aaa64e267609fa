"""The periodic evaluation's fixed sample of the validation suite, and its figures.

The sample is fixed before training (``project.yaml`` names its trajectories and seeds); the
choice of ``best_model.zip`` looks at it only, never at the test suite.
"""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

import baselines
from svdp_gym import protocol as bm

from .config import SENSOR_MIX_WRAPPER, ConfigError

if TYPE_CHECKING:
    from .run_config import RunConfig


def run_condition(env_kwargs: Mapping[str, Any]) -> str:
    """The benchmark condition of a run's env kwargs: nominal, sensor_noise, randomize or both."""
    noise = bool(env_kwargs.get("sensor_noise"))
    randomize = bool(env_kwargs.get("randomize"))
    return {(False, False): "nominal", (True, False): "sensor_noise", (False, True): "randomize",
            (True, True): "both"}[(noise, randomize)]


def run_conditions(config: RunConfig) -> list[str]:
    """The run's benchmark conditions: its env kwargs' one, and with the sensor mix
    (:class:`agents.sensor_mix.SensorMix`) the same with the other sensor, clean first."""
    own = run_condition(config.env_kwargs)
    if not any(path == SENSOR_MIX_WRAPPER for path, _ in config.env_wrapper):
        return [own]
    randomize = bool(config.env_kwargs.get("randomize"))
    return [run_condition({"sensor_noise": False, "randomize": randomize}),
            run_condition({"sensor_noise": True, "randomize": randomize})]


def validation_sample(config: RunConfig) -> bm.Suite:
    """The periodic evaluation's fixed sample of the validation suite: the run's env id, the
    trajectories named in ``project.yaml`` (``validation.trajectories``) under the run's
    condition (the suite runs its non-thesis trajectories nominal and ``both`` only: a noisy
    or randomised run gets their ``both`` case), ``validation.seeds`` seeds per stochastic case.
    A run that trains on both sensors gets the cases of both (:func:`run_conditions`);
    ``validation.conditions`` (optional) names the conditions instead."""
    settings = config.validation
    seeds = int(settings.get("seeds", 1))
    names = list(settings.get("trajectories") or [])
    try:
        suite = bm.get_suite("validation", seeds)
    except ValueError as exc:
        raise ConfigError(f"project.yaml validation.seeds: {exc}") from None
    mine = [c for c in suite.cases if c.env_id == config.env_id]
    available = sorted({c.name.split("/")[1] for c in mine})
    unknown = [n for n in names if n not in available]
    if not names or unknown:
        raise ConfigError(f"project.yaml validation.trajectories for {config.env_id} must name some of "
                          f"{', '.join(available)}; got {names}")
    conditions = list(settings.get("conditions") or run_conditions(config))
    unknown = [c for c in conditions if c not in bm.CONDITIONS]
    if unknown or len(set(conditions)) != len(conditions):
        raise ConfigError(f"project.yaml validation.conditions must name distinct ones of {', '.join(bm.CONDITIONS)}; "
                          f"got {conditions}")
    cases = []
    for name in names:
        of_name = {c.condition: c for c in mine if c.name.split("/")[1] == name}
        for condition in conditions:
            case = of_name.get(condition) or of_name["nominal" if condition == "nominal" else "both"]
            if case not in cases:
                cases.append(case)
    return dataclasses.replace(suite, cases=tuple(cases))


def sample_episodes(policy: Any, sample: bm.Suite) -> dict[str, list[dict[str, float]]]:
    """Per case of ``sample``, the episode metrics of ``policy`` (run in this process)."""
    report = bm.run_suite({"policy": "policy"}, sample, workers=1, progress=False,
                          resolver=lambda spec, direction: policy, n_resamples=1)
    return {name: [{k: v for k, v in e.items() if k != "seed"} for e in data["episodes"]]
            for name, data in report["policies"]["policy"]["cases"].items()}


def summarise_sample(episodes: Mapping[str, list[dict[str, float]]],
                     reference: Mapping[str, list[dict[str, float]]] | None = None) -> dict[str, float]:
    """Means over every episode of the sample, the geometric mean over cases of the case-mean rms
    velocity error and, given the reference's episodes, its ratio to the reference's (the
    benchmark aggregate restricted to the sample)."""
    every = [e for eps in episodes.values() for e in eps]
    out = {k: float(np.mean([e[k] for e in every])) for k in every[0]}
    out["max_limit_excess_bar"] = float(max(e["max_limit_excess_bar"] for e in every))
    key = "rms_velocity_error_mm_s"
    case_means = {c: float(np.mean([e[key] for e in eps])) for c, eps in episodes.items()}
    out["rms_velocity_error_geomean_mm_s"] = float(np.exp(np.mean(np.log(list(case_means.values())))))
    if reference is not None:
        logs = [math.log(case_means[c] / np.mean([e[key] for e in reference[c]])) for c in case_means]
        out["rms_velocity_error_ratio"] = float(math.exp(np.mean(logs)))
    for c, value in case_means.items():
        out[f"rms_velocity_error_mm_s:{c}"] = value
    return out


LIMIT_TOLERANCE_S = 1e-9
LIMIT_TOLERANCE_BAR = 1e-6
"""Rounding allowed above the reference's time above the limit and maximum excess."""


def limit_baselines(config: RunConfig) -> list[str]:
    """The policies whose pressure-limit figures a checkpoint must not exceed: a residual agent's
    own baseline; for plain RL the thesis sets the targets compare with (conservative, high
    performance and, on the full id, the blend)."""
    if config.residual:
        return [config.residual]
    return ["conservative", "high_performance"] + (["blended"] if config.direction == "full" else [])


def limit_reference(config: RunConfig, conservative: Mapping[str, list[dict[str, float]]] | None = None
                    ) -> tuple[float, float]:
    """(mean time above the limit, max excess) on the validation sample that a checkpoint may
    reach: the smallest of each over :func:`limit_baselines` (issue 19's target 2, the better
    baseline, on the sample's aggregate); ``conservative``: that set's episodes on the sample
    where already run."""
    figures = []
    for name in limit_baselines(config):
        episodes = conservative if conservative is not None and name == bm.REFERENCE_POLICY else \
            sample_episodes(baselines.make(name, config.direction), validation_sample(config))
        m = summarise_sample(episodes)
        figures.append((m["time_above_limit_s"], m["max_limit_excess_bar"]))
    return min(t for t, _ in figures), min(e for _, e in figures)


def within_limit(metrics: Mapping[str, float], limit_ref: tuple[float, float] | None) -> bool:
    """Whether an evaluation's time above the limit and maximum excess are no worse than
    ``limit_ref`` (:func:`limit_reference`; None: no limit)."""
    if limit_ref is None:
        return True
    return (metrics["time_above_limit_s"] <= limit_ref[0] + LIMIT_TOLERANCE_S
            and metrics["max_limit_excess_bar"] <= limit_ref[1] + LIMIT_TOLERANCE_BAR)


def better_checkpoint(metrics: Mapping[str, float], best_geomean_mm_s: float,
                      limit_ref: tuple[float, float] | None) -> bool:
    """The choice of ``best_model.zip``: no termination, within the pressure limit's reference
    (:func:`within_limit`) and a lower geometric-mean rms velocity error than the best so far."""
    return (within_limit(metrics, limit_ref) and metrics["terminated"] == 0
            and metrics["rms_velocity_error_geomean_mm_s"] < best_geomean_mm_s)
