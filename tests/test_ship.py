"""svdp_app.ship: the validation-selected seed goes to the destination with its reports."""
from __future__ import annotations

import json
import shutil
import sys

import pytest

from svdp_app import ship
from agents.store import load_agent, shipped_agents


def _summary(runs, ratios):
    trials = [{"name": f"seed_{s}", "seed": s, "run_dir": str(d), "status": "finished"} for s, d in runs.items()]
    per = {f"seed_{s}": {"ratio": r, "ratio_ci95_over_episodes": [r, r], "held_out_ratio": r, "cases": 1,
                         "cases_terminated": 0} for s, r in ratios.items()}
    return {"mode": "seeds", "trials": trials, "validation": {"per_trial": per, "over_trials": {}},
            "test": {"per_trial": per, "over_trials": {}}}


@pytest.fixture(scope="module")
def seeds_run(tmp_path_factory):
    """Two seed folders of one real short run of the default job (as the Ray seeds path writes them)."""
    import train

    root = tmp_path_factory.mktemp("seeds")
    first = root / "seed_0"
    assert train.main(["--timesteps", "256", "--seed", "0", "--out", str(first), "--no-progress-bar",
                       "--no-compare", "--eval-freq", "256", "--hyperparams", "learning_starts=64"]) == 0
    shutil.copytree(first, root / "seed_1")
    return root


@pytest.mark.slow
def test_ship_takes_the_lowest_validation_ratio_and_writes_the_reports(seeds_run, tmp_path):
    runs = {0: seeds_run / "seed_0", 1: seeds_run / "seed_1"}
    (seeds_run / "summary.json").write_text(json.dumps(_summary(runs, {0: 0.9, 1: 0.7})))
    dest = tmp_path / "trained"
    target = ship.ship(seeds_run, dest=dest, workers=1, episodes=1, progress=False,
                       case_globs=["positive/thesis_quintic/*"])
    assert target == dest / "sac_SvDP-Positive-v0.zip"  # plain SAC: no residual in the name
    assert shipped_agents(dest) == [target]
    meta = json.loads(target.with_suffix(".json").read_text())
    assert meta["shipped"]["seed"] == 1 and meta["shipped"]["validation_ratio"] == 0.7
    from agents.run_folder import selected_model

    assert meta["shipped"]["source"] == ship._portable(str(selected_model(runs[1])))  # seed 1's selected model
    # the command as the seed's command.txt holds it, without this machine's interpreter path
    assert meta["shipped"]["trained_by"] == ship._portable((runs[1] / "command.txt").read_text().strip())
    assert not meta["shipped"]["trained_by"].startswith(sys.executable)
    assert meta["evaluation"]["nominal"]["mean"]["rms_velocity_error_mm_s"] > 0
    report = json.loads((dest / target.stem / "benchmark.json").read_text())
    assert set(report["policies"]) == {target.stem, "conservative", "high_performance"}
    assert len(report["cases"]) == 4  # the quintic's four conditions only
    assert "every training seed beats conservative" in (dest / target.stem / "targets.md").read_text()
    policy, _ = load_agent(target)
    assert policy.action_repeat == 10


@pytest.mark.slow
def test_ship_refuses_a_summary_without_a_finished_seed(seeds_run, tmp_path):
    summary = _summary({0: seeds_run / "seed_0"}, {})
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ValueError, match="no finished trial"):
        ship.ship(tmp_path, dest=tmp_path / "trained")
    with pytest.raises(ValueError, match="must hold a summary.json"):
        ship.ship(tmp_path / "nowhere", dest=tmp_path / "trained")
    assert ship.main([str(tmp_path / "nowhere")]) == 2


def test_the_runs_test_report_is_reused_for_the_chosen_seed(tmp_path):
    """ship takes the chosen seed's episodes and the baselines from OUT/benchmark_test as they are."""
    from tests.test_targets import CASES, _report

    report = _report({"conservative": {c: (10.0, 0.0, 0.0) for c in CASES},
                      "high_performance": {c: (2.0, 0.0, 0.0) for c in CASES},
                      "agent": {c: (1.0, 0.0, 0.0) for c in CASES}})
    report["policies"]["seed_1"] = report["policies"].pop("agent")
    (tmp_path / "benchmark_test").mkdir()
    (tmp_path / "benchmark_test" / "benchmark.json").write_text(json.dumps(report))
    reused = ship._reuse_test_report(tmp_path, "seed_1", "sac_x", "agents/trained/sac_x.zip",
                                     ["conservative", "high_performance"])
    assert list(reused["policies"]) == ["conservative", "high_performance", "sac_x"]
    assert reused["policies"]["sac_x"]["spec"] == "agents/trained/sac_x.zip"
    assert reused["policies"]["sac_x"]["aggregate"] == report["policies"]["seed_1"]["aggregate"]
    assert reused["training_seeds"] == {"shipped": "sac_x", "policies": {"seed_1": "sac_x"}}
    assert ship._reuse_test_report(tmp_path, "seed_1", "x", "x.zip", ["conservative", "blended"]) is None
    assert ship._reuse_test_report(tmp_path, "seed_0", "x", "x.zip", ["conservative"]) is None


def test_the_other_seeds_stay_in_the_shipped_report_for_the_every_seed_target(tmp_path):
    from svdp_app import targets
    from tests.test_targets import CASES, _report

    worse = {c: (10.5 if c == CASES[0] else 5.0, 0.0, 0.0) for c in CASES}  # seed_0 loses one case
    report = _report({"conservative": {c: (10.0, 0.0, 0.0) for c in CASES},
                      "high_performance": {c: (2.0, 0.0, 0.0) for c in CASES},
                      "seed_0": worse, "seed_1": {c: (1.0, 0.0, 0.0) for c in CASES}})
    (tmp_path / "benchmark_test").mkdir()
    (tmp_path / "benchmark_test" / "benchmark.json").write_text(json.dumps(report))
    reused = ship._reuse_test_report(tmp_path, "seed_1", "sac_x", "sac_x.zip", ["conservative", "high_performance"])
    assert list(reused["policies"]) == ["conservative", "high_performance", "sac_x", "seed_0"]
    assert reused["training_seeds"]["policies"] == {"seed_0": "seed_0", "seed_1": "sac_x"}
    [result] = targets.check(reused)  # the shipped agent is the report's only agent
    four = result["targets"]["4_every_seed_beats_conservative"]
    assert result["agent"] == "sac_x" and four["met"] is False and four["worst_seed"] == "seed_0"


@pytest.mark.slow
def test_refresh_runs_the_shipped_report_again_with_todays_metrics(seeds_run, tmp_path):
    """A report from before a metric existed gains it; its figures, cases, episodes and
    training seeds stay as they were."""
    runs = {0: seeds_run / "seed_0", 1: seeds_run / "seed_1"}
    (seeds_run / "summary.json").write_text(json.dumps(_summary(runs, {0: 0.9, 1: 0.7})))
    dest = tmp_path / "trained"
    target = ship.ship(seeds_run, dest=dest, workers=1, episodes=2, progress=False,
                       case_globs=["positive/thesis_quintic/nominal", "positive/thesis_ramp/both"])
    folder = dest / target.stem
    report = json.loads((folder / "benchmark.json").read_text())
    report["training_seeds"] = {"shipped": target.stem, "policies": {"seed_1": target.stem}}
    for entry in report["policies"].values():  # as a report written before the dwell metric
        for case in entry["cases"].values():
            case["metrics"].pop("rms_dwell_position_error_mm")
            for episode in case["episodes"]:
                episode.pop("rms_dwell_position_error_mm")
    (folder / "benchmark.json").write_text(json.dumps(report))
    refreshed = ship.refresh(folder, workers=1, progress=False)
    assert json.loads((folder / "benchmark.json").read_text()) == json.loads(json.dumps(refreshed))
    assert refreshed["training_seeds"] == report["training_seeds"]
    assert list(refreshed["cases"]) == list(report["cases"])
    for name, entry in report["policies"].items():
        for case, old in entry["cases"].items():
            new = refreshed["policies"][name]["cases"][case]
            assert len(new["episodes"]) == len(old["episodes"])
            assert "rms_dwell_position_error_mm" in new["metrics"]
            for key, stat in old["metrics"].items():
                assert new["metrics"][key]["mean"] == stat["mean"], (name, case, key)
    assert "5 at rest" in (folder / "targets.md").read_text()
    with pytest.raises(ValueError, match="benchmark.json"):
        ship.refresh(tmp_path / "nowhere")
