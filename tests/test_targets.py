"""svdp_app.targets on reports with known per-episode figures (built by the benchmark's own builder)."""
from __future__ import annotations

import json

import pytest

from svdp_app import targets
from svdp_gym import protocol as bm

CASES = ("positive/thesis_quintic/nominal", "positive/thesis_quintic/sensor_noise", "positive/thesis_ramp/both")
POLICIES = ("conservative", "high_performance", "agent")
FULL = ("rms_velocity_error_mm_s", "time_above_limit_s", "valve_throttled_energy_j", "max_limit_excess_bar",
        "relief_throttled_energy_j", "rms_dwell_position_error_mm", "terminated")


def _report(figures, extra=True):
    """A 3-case, 2-seed test-suite report; ``figures[policy][case]`` = (rms v err, s above 25 bar, valve J)
    or the longer tuple of :data:`FULL`; ``extra``: episodes carry relief energy and dwell error."""
    suite = bm.get_suite("test", episodes=2)
    suite = bm.Suite(suite.name, suite.purpose, tuple(c for c in suite.cases if c.name in CASES))
    results = {}
    for p, name in enumerate(figures):
        for c, case in enumerate(suite.cases):
            values = dict(zip(FULL, figures[name][case.name]))
            for k, seed in enumerate(case.seeds):
                episode = {m: 0.0 for m in bm.METRICS}
                if extra:
                    episode.update(relief_throttled_energy_j=0.0, rms_dwell_position_error_mm=1.0)
                episode.update(values)
                episode["rms_velocity_error_mm_s"] = values["rms_velocity_error_mm_s"] * (1.0 + 0.01 * k)
                results[(p, c, seed)] = episode
    report = bm.build_report(suite, [(n, n) for n in figures], results, n_resamples=200)
    return report if extra else _without(report, "relief_throttled_energy_j")  # a suite that did not record it


def _without(tree, key):
    if isinstance(tree, dict):
        return {k: _without(v, key) for k, v in tree.items() if k != key}
    if isinstance(tree, list):
        return [_without(v, key) for v in tree]
    return tree


def _uniform(v, above=0.0, valve=0.0):
    return {c: (v, above, valve) for c in CASES}


def _good():
    return {"conservative": _uniform(10.0), "high_performance": _uniform(2.0), "agent": _uniform(0.5)}


def _with_seeds(figures, seed_0, seed_2):
    """The agent as seed_1 of a three-seed run, the other seeds beside it (as svdp_app.ship writes it)."""
    report = _report({**figures, "seed_0": seed_0, "seed_2": seed_2})
    report["training_seeds"] = {"shipped": "agent", "policies": {"seed_0": "seed_0", "seed_1": "agent",
                                                                 "seed_2": "seed_2"}}
    return report


def test_an_agent_better_everywhere_meets_every_target():
    report = _with_seeds(_good(), _uniform(1.0), _uniform(5.0))
    [result] = targets.check(report, job={"default": True, "wall_s": 300.0})
    assert result["direction"] == "positive" and result["hp"] == "high_performance"
    t = result["targets"]
    assert all(x["met"] for x in t.values()), {k: x["met"] for k, x in t.items()}
    assert t["1_velocity_below_better_set"]["vs_better"]["all"]["mean"] == pytest.approx(0.25)
    assert t["1_velocity_below_better_set"]["stretch_met"]
    assert t["1_velocity_below_better_set"]["vs_better"]["held_out"] is None  # every case here is a thesis case
    four = t["4_every_seed_beats_conservative"]
    assert four["worst_seed"] == "seed_2" and four["per_seed"]["seed_2"]["vs_conservative"] == pytest.approx(0.5)
    assert four["over_seeds"]["n"] == 3


def test_the_better_set_is_chosen_case_by_case():
    figures = {**_good(), "agent": _uniform(1.5)}
    figures["high_performance"]["positive/thesis_quintic/sensor_noise"] = (30.0, 0.0, 0.0)  # noise: HP worse
    figures["agent"]["positive/thesis_quintic/sensor_noise"] = (9.0, 0.0, 0.0)              # beats conservative
    result = targets.check(_report(figures))[0]
    row = {r["case"]: r for r in result["cases"]}["positive/thesis_quintic/sensor_noise"]
    assert row["better"] == "conservative" and row["ratio_to_better"] == pytest.approx(0.9)
    one = result["targets"]["1_velocity_below_better_set"]
    assert one["met"] and not one["stretch_met"]  # (0.75 * 0.75 * 0.9)^(1/3) > 0.5
    figures["agent"]["positive/thesis_quintic/sensor_noise"] = (11.0, 0.0, 0.0)
    assert not targets.check(_report(figures))[0]["targets"]["1_velocity_below_better_set"]["met"]


def test_the_limit_target_takes_the_set_with_less_time_above_25_bar():
    figures = _good()
    case = "positive/thesis_ramp/both"
    figures["conservative"][case] = (10.0, 0.010, 0.0, 0.5)
    figures["high_performance"][case] = (2.0, 0.002, 0.0, 3.0)   # less time above, larger excess
    figures["agent"][case] = (0.5, 0.002, 0.0, 3.0)
    two = lambda: targets.check(_report(figures))[0]["targets"]["2_limit_at_most_better_set"]  # noqa: E731
    assert two()["met"]
    figures["agent"][case] = (0.5, 0.002, 0.0, 3.1)               # excess above the chosen set's
    assert not two()["met"] and two()["cases_ok"] == 2
    figures["agent"][case] = (0.5, 0.003, 0.0, 1.0)               # time above the chosen set's
    assert not two()["met"]


def test_the_energy_target_allows_one_joule_over_hp_valve_and_relief_together():
    figures = _good()
    figures["high_performance"] = _uniform(2.0, valve=10.0)
    figures["agent"] = {c: (0.5, 0.0, 10.6, 0.0, 0.4) for c in CASES}  # 11.0 J against 10 J
    three = lambda: targets.check(_report(figures))[0]["targets"]["3_throttled_energy_at_most_hp_plus_1j"]  # noqa
    assert three()["met"] and three()["worst_excess_j"] == pytest.approx(1.0)
    figures["agent"] = {c: (0.5, 0.0, 10.6, 0.0, 0.5) for c in CASES}
    assert not three()["met"]


def test_a_seed_that_loses_one_case_to_conservative_misses_target_4():
    seed_2 = _uniform(5.0)
    seed_2["positive/thesis_ramp/both"] = (10.5, 0.0, 0.0)
    four = targets.check(_with_seeds(_good(), _uniform(1.0), seed_2))[0]["targets"]["4_every_seed_beats_conservative"]
    assert four["met"] is False and four["per_seed"]["seed_2"]["cases_beaten"] == 2
    assert four["per_seed"]["seed_1"]["cases_beaten"] == 3


def test_at_rest_a_larger_dwell_error_or_a_new_termination_misses_target_5():
    figures = _good()
    figures["agent"]["positive/thesis_ramp/both"] = (0.5, 0.0, 0.0, 0.0, 0.0, 1.2, 0.0)
    five = lambda: targets.check(_report(figures))[0]["targets"]["5_holds_at_rest"]  # noqa: E731
    assert five()["met"] is False and five()["cases_ok"] == 2
    figures["agent"]["positive/thesis_ramp/both"] = (0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    assert five()["met"] is False and five()["new_terminations"] == ["positive/thesis_ramp/both"]
    figures["conservative"]["positive/thesis_ramp/both"] = (10.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    assert five()["met"] is True  # conservative ends there too


def test_figures_the_report_lacks_leave_their_targets_not_judged():
    report = _report(_good(), extra=False)
    [result] = targets.check(report)
    t = result["targets"]
    assert t["3_throttled_energy_at_most_hp_plus_1j"]["met"] is None
    assert t["3_throttled_energy_at_most_hp_plus_1j"]["energies"] == ["valve_throttled_energy_j"]
    assert t["5_holds_at_rest"]["met"] is None and "rms_dwell_position_error_mm" in t["5_holds_at_rest"]["note"]
    assert t["4_every_seed_beats_conservative"]["met"] is None and t["6_main_job"]["met"] is None
    assert t["1_velocity_below_better_set"]["met"] is True
    md = targets.markdown(result)
    assert md.count("| not judged |") == 4


def test_the_main_job_target_reads_the_run_folder(tmp_path):
    report = _report(_good())
    report["verdict"] = {"wall_s": 120.0}
    (tmp_path / "benchmark.json").write_text(json.dumps(report))
    (tmp_path / "model.json").write_text(json.dumps({"train_wall_s": 400.0}))
    (tmp_path / "command.txt").write_text("/x/python train.py --out runs/a --no-progress-bar")
    job = targets.read_job(tmp_path)
    assert job == {"default": True, "wall_s": 520.0}
    assert targets.check(report, job=job)[0]["targets"]["6_main_job"]["met"] is True
    (tmp_path / "model.json").write_text(json.dumps({"train_wall_s": 500.0}))
    assert targets.check(report, job=targets.read_job(tmp_path))[0]["targets"]["6_main_job"]["met"] is False
    (tmp_path / "command.txt").write_text("python train.py --timesteps 100000")
    assert targets.read_job(tmp_path)["default"] is False
    assert targets.read_job(tmp_path / "nowhere") is None


def test_command_line_prints_the_table_and_refuses_a_missing_agent(tmp_path, capsys):
    path = tmp_path / "benchmark.json"
    path.write_text(json.dumps(_with_seeds(_good(), _uniform(1.0), _uniform(5.0))))
    assert targets.main([str(path), "--json", str(tmp_path / "targets.json")]) == 0  # the seeds are not agents
    out = capsys.readouterr().out
    assert "| 1 rms velocity error below the better set in every case | met | 3 of 3;" in out
    assert "worst seed_2" in out
    assert json.loads((tmp_path / "targets.json").read_text())[0]["agent"] == "agent"
    assert targets.main([str(path), "--agent", "nope"]) == 2
    assert "'nope' is not in the report" in capsys.readouterr().err
