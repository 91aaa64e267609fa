"""The choice of best_model.zip weighs the 25 bar limit (issue 19): constructed evaluation rows."""
from __future__ import annotations

import math

import pytest

pytest.importorskip("stable_baselines3")

import agents.validation_sample as vs  # noqa: E402
from agents.run_config import resolve_config  # noqa: E402


def _row(geomean, above_s=0.0, excess_bar=0.0, terminated=0):
    return {"rms_velocity_error_geomean_mm_s": geomean, "time_above_limit_s": above_s,
            "max_limit_excess_bar": excess_bar, "terminated": terminated}


def _selected(rows, limit_ref):
    """Index of the row PeriodicEvaluation keeps as best_model.zip (its loop), None if none."""
    best, chosen = math.inf, None
    for i, m in enumerate(rows):
        if vs.better_checkpoint(m, best, limit_ref):
            best, chosen = m["rms_velocity_error_geomean_mm_s"], i
    return chosen


def test_a_faster_checkpoint_longer_above_the_limit_is_not_better():
    rows = [_row(20.0, 0.010, 1.0), _row(12.0, 0.030, 1.0), _row(15.0, 0.010, 0.5), _row(9.0, 0.010, 2.0),
            _row(8.0, 0.0, 0.0, terminated=1)]
    assert _selected(rows, (0.010, 1.0)) == 2
    assert _selected(rows, None) == 3  # without a limit: the lowest error without termination
    assert _selected([_row(5.0, 0.011, 0.0)], (0.010, 1.0)) is None  # none within: model.zip is used


def test_plain_rl_reference_is_the_better_thesis_set(monkeypatch):
    """Plain SAC: the smallest time above the limit and excess over conservative and HP on the sample."""
    figures = {"conservative": (0.040, 3.0), "high_performance": (0.012, 4.0)}
    monkeypatch.setattr(vs.baselines, "make", lambda name, direction: name)
    monkeypatch.setattr(vs, "sample_episodes", lambda policy, sample: {
        "case": [{"rms_velocity_error_mm_s": 10.0, "time_above_limit_s": figures[policy][0],
                  "max_limit_excess_bar": figures[policy][1], "terminated": 0}]})
    plain = resolve_config("sac", "svdp_gym/SvDP-Positive-v0")
    assert plain.residual is None and vs.limit_baselines(plain) == ["conservative", "high_performance"]
    assert vs.limit_reference(plain) == (0.012, 3.0)
    residual = resolve_config("ppo", "svdp_gym/SvDP-Positive-v0")
    assert vs.limit_reference(residual) == (0.040, 3.0)  # a residual agent: its own baseline's figures
    full = resolve_config("sac", "svdp_gym/SvDP-Full-v0")
    assert vs.limit_baselines(full)[-1] == "blended"
