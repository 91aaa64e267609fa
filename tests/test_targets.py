"""svdp_app.targets on reports with known per-episode figures (built by the benchmark's own builder)."""
from __future__ import annotations

import json

import pytest

from svdp_app import targets
from svdp_gym import protocol as bm

CASES = ("positive/thesis_quintic/nominal", "positive/thesis_quintic/sensor_noise", "positive/thesis_ramp/both")
POLICIES = ("conservative", "high_performance", "agent")


def _report(figures):
    """A 3-case, 2-seed test-suite report; ``figures[policy][case]`` = (rms v err, s above 25 bar, valve J)."""
    suite = bm.get_suite("test", episodes=2)
    suite = bm.Suite(suite.name, suite.purpose, tuple(c for c in suite.cases if c.name in CASES))
    results = {}
    for p, name in enumerate(POLICIES):
        for c, case in enumerate(suite.cases):
            v, above, valve = figures[name][case.name]
            for k, seed in enumerate(case.seeds):
                episode = {m: 0.0 for m in bm.METRICS}
                episode.update(rms_velocity_error_mm_s=v * (1.0 + 0.01 * k), time_above_limit_s=above,
                               valve_throttled_energy_j=valve)
                results[(p, c, seed)] = episode
    return bm.build_report(suite, [(n, n) for n in POLICIES], results, n_resamples=200)


def _uniform(v, above=0.0, valve=0.0):
    return {c: (v, above, valve) for c in CASES}


def test_an_agent_better_everywhere_meets_every_target():
    report = _report({"conservative": _uniform(10.0), "high_performance": _uniform(2.0), "agent": _uniform(1.0)})
    [result] = targets.check(report)
    assert result["direction"] == "positive" and result["hp"] == "high_performance"
    assert all(t["met"] for t in result["targets"].values())
    t = result["targets"]
    assert t["beat_hp_on_noise_aggregate"]["cases"] == 2  # sensor_noise and both, not nominal
    assert t["beat_hp_on_noise_aggregate"]["ratio"]["mean"] == pytest.approx(0.5)
    assert t["beat_conservative_every_case"]["vs_conservative"]["mean"] == pytest.approx(0.1)


def test_each_target_can_fail_on_its_own():
    figures = {"conservative": _uniform(10.0), "high_performance": _uniform(2.0), "agent": _uniform(1.0)}
    figures["agent"]["positive/thesis_quintic/nominal"] = (3.1, 0.0, 0.0)       # 1.55x HP on a nominal case
    figures["agent"]["positive/thesis_ramp/both"] = (11.0, 0.002, 0.0)          # worse than conservative
    figures["high_performance"]["positive/thesis_ramp/both"] = (2.0, 0.001, 1.0)
    figures["agent"]["positive/thesis_quintic/sensor_noise"] = (1.0, 0.0, 1.6)  # HP 0 J: any throttling is over
    t = targets.check(_report(figures))[0]["targets"]
    assert not t["beat_conservative_every_case"]["met"] and t["beat_conservative_every_case"]["cases_beaten"] == 2
    assert not t["within_1.5x_hp_every_nominal_case"]["met"]
    assert t["within_1.5x_hp_every_nominal_case"]["worst_ratio"] == pytest.approx(1.55)
    assert not t["stretch_beat_hp_on_nominal_aggregate"]["met"]
    assert not t["time_above_limit_at_most_hp"]["met"] and t["time_above_limit_at_most_hp"]["cases_ok"] == 2
    assert not t["valve_energy_at_most_hp_plus_50pct"]["met"]
    assert t["beat_hp_on_noise_aggregate"]["met"] is False  # sqrt(0.5 * 5.5) > 1


def test_the_energy_target_allows_half_again_hp():
    figures = {"conservative": _uniform(10.0), "high_performance": _uniform(2.0, valve=10.0),
               "agent": _uniform(1.0, valve=15.0)}
    assert targets.check(_report(figures))[0]["targets"]["valve_energy_at_most_hp_plus_50pct"]["met"]
    figures["agent"] = _uniform(1.0, valve=15.1)
    assert not targets.check(_report(figures))[0]["targets"]["valve_energy_at_most_hp_plus_50pct"]["met"]


def test_command_line_prints_the_table_and_refuses_a_missing_agent(tmp_path, capsys):
    report = _report({"conservative": _uniform(10.0), "high_performance": _uniform(2.0), "agent": _uniform(1.0)})
    path = tmp_path / "benchmark.json"
    path.write_text(json.dumps(report))
    assert targets.main([str(path), "--json", str(tmp_path / "targets.json")]) == 0
    out = capsys.readouterr().out
    assert "| beat conservative in every case | met | 3 of 3 cases" in out
    assert json.loads((tmp_path / "targets.json").read_text())[0]["agent"] == "agent"
    assert targets.main([str(path), "--agent", "nope"]) == 2
    assert "'nope' is not in the report" in capsys.readouterr().err


def test_a_report_without_nominal_cases_still_prints():
    figures = {"conservative": _uniform(10.0), "high_performance": _uniform(2.0), "agent": _uniform(1.0)}
    report = _report(figures)
    report["cases"].pop("positive/thesis_quintic/nominal")
    [result] = targets.check(report)
    assert result["targets"]["within_1.5x_hp_every_nominal_case"]["cases"] == 0
    assert "| 0 of 0 |" in targets.markdown(result)
