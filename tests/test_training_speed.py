"""benchmarks/training_speed.py (and svdp_app.training_speed): the ratio it stops on, its user
errors, and one set-up end to end.

Measured figure: on the positive id's nominal 0.9x thesis-shaped strokes of the validation suite
(quintic_0.9x, ramp_0.9x) the high-performance set's rms velocity error is 0.91 / 11.46 mm/s
against the conservative set's 13.11 / 39.35 mm/s, a geometric-mean ratio of 0.143
(``suite_ratio`` below, printed by ``python -c "...suite_ratio(baselines.make('high_performance',
'positive'), sample, reference_episodes(sample))"``); bound +-0.01. No test here checks a wall time.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from svdp_app.training_speed import measure, setups

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "training_speed.py"


def _script():
    spec = importlib.util.spec_from_file_location("training_speed", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("training_speed", module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_ratio_to_the_conservative_reference():
    import baselines

    sample = measure.sample_suite("positive", ["quintic_0.9x/nominal", "ramp_0.9x/nominal"], 1)
    reference = measure.reference_episodes(sample)
    own = measure.suite_ratio(baselines.make("conservative", "positive"), sample, reference)
    assert own["ratio"] == pytest.approx(1.0, abs=1e-12)
    fast = measure.suite_ratio(baselines.make("high_performance", "positive"), sample, reference)
    assert fast["ratio"] == pytest.approx(0.143, abs=0.01)
    assert fast["terminated_episodes"] == 0


def test_episode_without_window_gives_no_ratio(monkeypatch):
    """An episode that terminates before its evaluation window reports rms 0: no ratio, not a log error."""
    sample = measure.sample_suite("positive", ["quintic_0.9x/nominal"], 1)
    case = sample.cases[0].name
    seed = sample.cases[0].seeds[0]
    episode = {"seed": seed, "rms_velocity_error_mm_s": 0.0, "terminated": 1.0}
    monkeypatch.setattr(measure.bm, "run_suite", lambda *a, **k: {"policies": {"agent": {"cases": {
        case: {"episodes": [episode]}}}}})
    result = measure.suite_ratio(object(), sample, {case: [{"seed": seed, "rms_velocity_error_mm_s": 15.8}]})
    assert result["ratio"] == math.inf and result["terminated_episodes"] == 1


def test_unknown_case_and_setup_are_refused(capsys, tmp_path):
    ts = _script()
    with pytest.raises(SystemExit) as exc:
        ts.main(["--cases", "no_such_case", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "no validation case 'positive/no_such_case'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        ts.main(["--setups", "sb3_nothing", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "unknown set-up(s) sb3_nothing" in capsys.readouterr().err
    assert not (tmp_path / "training_speed.json").exists()


def test_both_hyperparameter_schemas_resolve(tmp_path, monkeypatch):
    """The project's former `default` + per-id override and the zoo's complete per-id entries."""
    monkeypatch.setattr(setups, "HYPERPARAMS_DIR", tmp_path)
    env_id = setups.ENV_ID_OF["positive"]
    (tmp_path / "sac.yaml").write_text(
        "default: {batch_size: 256, train_freq: 4, n_timesteps: 100, env_kwargs: {action_repeat: 5}}\n"
        f"{env_id}: {{train_freq: 8}}\n")
    assert setups._yaml("sac", env_id) == {"batch_size": 256, "train_freq": 8}
    (tmp_path / "sac.yaml").write_text(
        f"{env_id}: {{policy_kwargs: 'dict(net_arch=[64, 64])', learning_rate: lin_0.001, noise_type: normal}}\n")
    assert setups._yaml("sac", env_id) == {"policy_kwargs": {"net_arch": [64, 64]}, "learning_rate": 0.001}


def test_setups_follow_the_files():
    """The project set-up is sac.yaml in full; the plain ones share the shipped agent's env."""
    env_id = setups.ENV_ID_OF["positive"]
    entry = setups.hyperparams_entry("sac", env_id)
    shipped = json.loads((setups.SHIPPED_DIR / "sac_SvDP-Positive-v0.json").read_text())
    found = setups.setups(env_id)
    project = found["sb3_sac_project"]
    assert project.env_kwargs == entry["env_kwargs"]
    assert project.wrappers == setups.env_wrappers(entry.get("env_wrapper"))
    assert project.hyperparams["learning_rate"] == float(entry["learning_rate"])
    plain = {**shipped["env_kwargs"], "trajectory": "random", "randomize": True, "sensor_noise": True}
    for name, setup in found.items():
        if name.startswith("sb3_ppo_batched_"):  # the batched rows: the same env at the 10 ms decision period
            assert setup.env_kwargs == {**plain, "action_repeat": 10} and setup.vec_env == "batched", name
            assert setup.n_envs * setup.hyperparams["n_steps"] == 4096 and setup.wrappers == (), name
        elif name != "sb3_sac_project":
            assert setup.env_kwargs == plain and setup.wrappers == () and setup.vec_env == "dummy", name
    assert found["sb3_sac_shipped"].hyperparams["gradient_steps"] == shipped["hyperparams"]["gradient_steps"]
    assert found["sb3_sac_ratio_threads"].threads is None and found["sb3_sac_ratio_1thread"].threads == 1
    assert setups.Setup.from_plain(json.loads(json.dumps(dataclasses.asdict(project)))) == project


def test_residual_setup_is_replayed_as_trained():
    """AgentPolicy gets the wrappers' baseline, scale, action repeat and observation entries."""
    setup = setups.Setup("r", "sb3", "sac", "residual", {}, {"trajectory": "random"},
                         ((measure.RESIDUAL_WRAPPER, {"baseline": "conservative", "residual_scale": [1.0, 0.0],
                                                      "action_repeat": 10}),
                          (measure.OBSERVATION_WRAPPER, {"keys": ["reference_velocity"]})))
    policy = measure.agent_policy(setup, model=None, direction="positive")
    assert (policy.residual, policy.action_repeat, list(policy.residual_scale)) == ("conservative", 10, [1.0, 0.0])
    assert policy.observation_keys == ["reference_velocity"]
    odd = setups.Setup("o", "sb3", "sac", "odd", {}, {}, (("gymnasium.wrappers.ClipAction", {}),))
    with pytest.raises(ValueError, match="no evaluation replay for the wrapper gymnasium.wrappers.ClipAction"):
        measure.agent_policy(odd, model=None, direction="positive")


@pytest.mark.slow
def test_one_setup_end_to_end(tmp_path):
    budget = 20
    command = [sys.executable, str(SCRIPT), "--setups", "sb3_sac_shipped", "--budget-s", str(budget),
               "--eval-every", "1000", "--eval-min-s", "0", "--eval-seeds", "1", "--final-seeds", "0",
               "--cases", "quintic_0.9x/nominal", "--overhead-steps", "200", "--out", str(tmp_path)]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads((tmp_path / "training_speed.json").read_text())
    assert report["cases"] == ["positive/quintic_0.9x/nominal"]
    assert report["env_kwargs"]["trajectory"] == "random"
    assert set(report["vec_env_overhead"]) == {"bare_env", "dummy_1", "dummy_8", "dummy_16", "subproc_2"}
    (row,) = report["setups"]
    assert "error" not in row, row
    assert row["setup"] == "sb3_sac_shipped" and row["reached"] in (True, False)
    shipped = setups.shipped_sac(report["env_id"])["hyperparams"]
    assert row["hyperparams"] == shipped and row["torch_threads"] == 1
    steps = [e["timesteps"] for e in row["evaluations"]]
    assert steps == sorted(steps) and steps[0] >= 1000 and steps[-1] == row["timesteps"]
    assert all(math.isfinite(e["ratio"]) and e["ratio"] > 0 for e in row["evaluations"])
    if not row["reached"]:  # the budget stopped it: training time is measured without the evaluations
        assert row["train_s"] >= budget
    assert row["final_validation"] is None
    assert "sb3_sac_shipped" in (tmp_path / "training_speed.md").read_text()


def test_stop_callback_counts_both_bars_and_cpu_time():
    """The conservative bar and the HP bar are reached at their first clean evaluation; with
    until_hp the run goes on past the first; training CPU time excludes the evaluations."""
    for until_hp, stops_after in ((False, 2), (True, 3)):
        results = iter([{"ratio": 0.9, "hp_ratio": 3.0, "terminated_episodes": 1, "eval_s": 0.0},
                        {"ratio": 0.8, "hp_ratio": 2.0, "terminated_episodes": 0, "eval_s": 0.0},
                        {"ratio": 0.5, "hp_ratio": 0.9, "terminated_episodes": 0, "eval_s": 0.0}])
        callback = measure._stop_callback(lambda model: next(results), 1, 0.0, 1e9, True, until_hp=until_hp)
        callback.model = None
        callback.num_timesteps = 0
        for k in range(3):
            callback.num_timesteps = 100 * (k + 1)
            callback.evaluate_now()
            if callback.stop:
                break
        assert len(callback.evaluations) == stops_after
        assert callback.reached["timesteps"] == 200
        assert (callback.reached_hp["timesteps"] if callback.reached_hp else None) == (300 if until_hp else None)
        assert 0 <= callback.train_cpu_s() <= callback.evaluations[-1]["train_cpu_s"] + 1.0
