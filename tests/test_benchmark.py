"""The benchmark protocol (svdp_gym.protocol, svdp_app.suite_run): suites, seeds, statistics, report, runner."""
from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from svdp_gym import protocol as bm
from svdp_gym.task import references as ref
from svdp_gym.task import trajectories as tr
from svdp_gym.plant.parameters import NOMINAL

RESOLVER = "agents.resolver:resolve_policy"


@pytest.fixture(scope="module")
def suites() -> dict[str, bm.Suite]:
    return {name: bm.get_suite(name) for name in bm.SUITES}


def _trajectory_names(s: bm.Suite, direction: str) -> set[str]:
    return {c.name.split("/")[1] for c in s.cases if c.direction == direction}


# ----------------------------------------------------------------------------- suites


@pytest.mark.parametrize("name", bm.SUITES)
def test_suite_holds_every_id_family_and_condition(suites, name):
    s = suites[name]
    names = [c.name for c in s.cases]
    assert len(set(names)) == len(names)
    for direction in ("positive", "negative", "full"):
        trajs = _trajectory_names(s, direction)
        thesis_shaped = {"thesis_quintic", "thesis_ramp"} if name == "test" else {"quintic_0.9x", "ramp_0.9x"}
        assert thesis_shaped <= trajs
        for traj in trajs:
            conditions = {c.condition for c in s.cases if c.name.split("/")[:2] == [direction, traj]}
            expected = bm.THESIS_CONDITIONS if traj in thesis_shaped else bm.OTHER_CONDITIONS
            assert conditions == set(expected)
    assert {"sinusoid", "multi_segment"} <= _trajectory_names(s, "full")
    for c in s.cases:
        assert c.name.split("/")[0] == c.direction and c.name.split("/")[2] == c.condition
        assert c.env_kwargs["sensor_noise"] == (c.condition in ("sensor_noise", "both"))
        assert c.env_kwargs["randomize"] == (c.condition in ("randomize", "both"))


@pytest.mark.parametrize("direction, sign", [("positive", 1), ("negative", -1)])
def test_test_suite_speeds_and_limits(suites, direction, sign):
    speeds = set()
    for c in suites["test"].cases:
        if c.direction != direction:
            continue
        v = c.trajectory.velocity_m_s[: c.periods]  # the thesis ones run to the end of their stroke's window
        assert np.all(sign * v >= 0.0)
        assert np.abs(v).max() <= ref.speed_limit_m_s(sign) * (1 + 1e-12)
        speeds.add(round(float(np.abs(v).max()) / tr.CRUISE_SPEED_M_S, 3))
    # 0.25x, 0.5x, 1x and the pumps' limit (1.084x / 1.138x): 1.25x (234 mm/s) is beyond the pumps
    assert {0.25, 0.5, 1.0} <= speeds
    assert max(speeds) == pytest.approx(ref.speed_limit_m_s(sign) / tr.CRUISE_SPEED_M_S, abs=1e-3)
    assert 1.25 * tr.CRUISE_SPEED_M_S > ref.speed_limit_m_s(sign)


def test_every_case_stays_in_the_stroke_and_within_the_pump_limit(suites):
    for s in suites.values():
        for c in s.cases:
            t = c.trajectory
            assert 0.005 <= t.position_m.min() and t.position_m.max() <= NOMINAL.stroke_m - 0.005
            assert t.velocity_m_s.max() <= ref.speed_limit_m_s(1) * (1 + 1e-12)
            assert -t.velocity_m_s.min() <= ref.speed_limit_m_s(-1) * (1 + 1e-12)
            assert "family" in t.description


def _same_episode(a: bm.Case, b: bm.Case) -> bool:
    """Two cases share an episode: same id, reference and condition, and a common seed (a
    deterministic case's one episode does not depend on its seed)."""
    if a.env_id != b.env_id or a.condition != b.condition or a.trajectory != b.trajectory:
        return False
    return not bm.CONDITIONS[a.condition].stochastic or bool(set(a.seeds) & set(b.seeds))


def test_no_validation_episode_equals_a_test_episode(suites):
    """Selection on validation must not see a test episode: the thesis trajectories are test
    cases only, and validation's own trajectories differ from every test trajectory."""
    val, test = suites["validation"], suites["test"]
    shared = [(v.name, c.name) for v in val.cases for c in test.cases if _same_episode(v, c)]
    assert not shared
    assert not any(c.thesis for c in val.cases)
    assert {c.name.split("/")[1] for c in test.cases if c.thesis} == {"thesis_quintic", "thesis_ramp"}
    test_refs = [c.trajectory for c in test.cases]
    assert not any(v.trajectory == t for v in val.cases for t in test_refs)


def test_the_episode_check_sees_a_shared_episode():
    """_same_episode is not vacuous: the same deterministic case under two seeds is one episode."""
    traj = tr.quintic(1)
    a = bm.Case("positive/q/nominal", "svdp_gym/SvDP-Positive-v0", traj, "nominal", (1_000_000,))
    b = bm.Case("positive/q/nominal", "svdp_gym/SvDP-Positive-v0", traj, "nominal", (2_000_000,))
    c = bm.Case("positive/q/both", "svdp_gym/SvDP-Positive-v0", traj, "both", (2_000_000,))
    d = bm.Case("positive/q/both", "svdp_gym/SvDP-Positive-v0", traj, "both", (1_000_000,))
    assert _same_episode(a, b) and not _same_episode(c, d) and _same_episode(c, c)


def test_seed_ranges_are_disjoint_and_used_as_documented(suites):
    ranges = list(bm.SEED_RANGES.values())
    for i, a in enumerate(ranges):
        for b in ranges[i + 1:]:
            assert a.stop <= b.start or b.stop <= a.start
    assert bm.TRAINING_SEEDS.start == 0 and bm.TRAINING_SEEDS.stop == 1_000_000
    for name, s in suites.items():
        allowed = bm.SEED_RANGES[name]
        for c in s.cases:
            assert all(seed in allowed for seed in c.seeds)
            if bm.CONDITIONS[c.condition].stochastic:
                assert len(set(c.seeds)) == len(c.seeds) >= 10
            else:
                assert len(c.seeds) == 1
    val_seeds = {seed for c in suites["validation"].cases for seed in c.seeds}
    test_seeds = {seed for c in suites["test"].cases for seed in c.seeds}
    assert not val_seeds & test_seeds


def test_suite_size_and_seed_count():
    s = bm.get_suite("test", episodes=3)
    assert all(len(c.seeds) == (3 if bm.CONDITIONS[c.condition].stochastic else 1) for c in s.cases)
    # episodes of one policy on the default test suite: 40 cases, 274 episodes, 1.84 M control periods
    full = bm.get_suite("test")
    assert full.episodes() == 274 and len(full.cases) == 40
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="episodes"):
            bm.get_suite("test", episodes=bad)
    with pytest.raises(ValueError, match="suite"):
        bm.get_suite("training")


def test_every_case_builds_its_env(suites):
    for c in suites["test"].cases[::3] + suites["validation"].cases[1::3]:
        env = gym.make(c.env_id, **c.env_kwargs)
        _, info = env.reset(seed=c.seeds[0])
        assert info["remaining_periods"] == c.periods
        env.close()


def test_case_refuses_a_trajectory_of_the_wrong_direction():
    with pytest.raises(ValueError, match="direction"):
        bm.Case("x", "svdp_gym/SvDP-Negative-v0", tr.quintic(1), "nominal", (0,))
    with pytest.raises(ValueError, match="condition"):
        bm.Case("x", "svdp_gym/SvDP-Positive-v0", tr.quintic(1), "windy", (0,))
    with pytest.raises(ValueError, match="seeds"):
        bm.Case("x", "svdp_gym/SvDP-Positive-v0", tr.quintic(1), "nominal", ())


# ----------------------------------------------------------------------------- statistics


def test_bootstrap_interval_contains_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(0)
    widths = {}
    for n in (10, 1000):
        x = rng.normal(5.0, 1.0, n)
        lo, hi = bm.bootstrap_ci(x)
        assert lo < x.mean() < hi
        widths[n] = hi - lo
        # normal approximation 2 * 1.96 s / sqrt(n) = 0.919 and 0.121; measured 0.908 (n = 10) and 0.121 (n = 1000)
        assert widths[n] == pytest.approx(2 * 1.96 * x.std() / math.sqrt(n), rel=0.25)
    assert widths[1000] < 0.2 * widths[10]
    assert bm.bootstrap_ci([3.5]) == (3.5, 3.5)
    assert bm.bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert bm.bootstrap_ci([1.0, 2.0, 7.0]) == bm.bootstrap_ci([1.0, 2.0, 7.0])  # seeded
    x = rng.normal(0.0, 1.0, 20)
    assert bm.bootstrap_ci(x, seed=1) != bm.bootstrap_ci(x, seed=2)
    with pytest.raises(ValueError, match="values"):
        bm.bootstrap_ci([])


def test_summarize_layout():
    s = bm.summarize([1.0, 2.0, 3.0])
    assert set(s) == {"mean", "ci95", "n"} and s["mean"] == 2.0 and s["n"] == 3
    assert 1.0 <= s["ci95"][0] < 2.0 < s["ci95"][1] <= 3.0


def test_ratio_geomean_is_paired_and_stratified():
    # ratios 2 and 8 on every seed: geometric mean 4, no spread although the values vary
    reference = [np.array([1.0, 3.0, 10.0]), np.array([0.5, 2.0])]
    policy = [2.0 * reference[0], 8.0 * reference[1]]
    g = bm.ratio_geomean(list(zip(policy, reference)))
    assert g["mean"] == pytest.approx(4.0) and g["ci95"] == pytest.approx([4.0, 4.0]) and g["n"] == 2
    noisy = bm.ratio_geomean([(np.array([1.0, 2.0, 3.0, 4.0]), np.full(4, 2.5)), ([1.0], [1.0])])
    assert noisy["mean"] == pytest.approx(1.0)
    assert noisy["ci95"][0] < 1.0 < noisy["ci95"][1]
    with pytest.raises(ValueError, match="pair"):
        bm.ratio_geomean([([1.0, 2.0], [1.0])])


# ----------------------------------------------------------------------------- report layout


def _synthetic_report() -> dict:
    cases = (
        bm.Case("positive/a/both", "svdp_gym/SvDP-Positive-v0", tr.quintic(1), "both", (2_000_000, 2_000_001, 2_000_002)),
        bm.Case("full/b/nominal", "svdp_gym/SvDP-Full-v0", tr.full("quintic"), "nominal", (2_000_000,), thesis=True),
    )
    s = bm.Suite("test", "reported figures", cases)
    named = [("conservative", "conservative"), ("blended", "blended")]
    results = {}
    for c, case in enumerate(cases):
        for k, seed in enumerate(case.seeds):
            base = {key: 1.0 + k + c for key in bm.METRICS}
            base["terminated"] = 0.0
            results[(0, c, seed)] = base
            results[(1, c, seed)] = None if c == 0 else {**base, "rms_velocity_error_mm_s": 0.25 * base["rms_velocity_error_mm_s"]}
    return bm.build_report(s, named, results)


def test_report_json_layout(tmp_path):
    report = _synthetic_report()
    path = bm.write_json(report, tmp_path / "benchmark.json")
    loaded = json.loads(path.read_text())
    assert loaded == json.loads(json.dumps(report))
    assert loaded["suite"] == "test" and set(loaded["policies"]) == {"conservative", "blended"}
    cons = loaded["policies"]["conservative"]
    stat = cons["cases"]["positive/a/both"]["metrics"]["rms_velocity_error_mm_s"]
    assert stat == {"mean": 2.0, "ci95": stat["ci95"], "n": 3} and stat["ci95"][0] < 2.0 < stat["ci95"][1]
    assert set(cons["cases"]["positive/a/both"]["metrics"]) == set(bm.METRICS)
    assert cons["cases"]["full/b/nominal"]["metrics"]["hydraulic_energy_j"] == {"mean": 2.0, "ci95": [2.0, 2.0], "n": 1}
    assert [e["seed"] for e in cons["cases"]["positive/a/both"]["episodes"]] == [2_000_000, 2_000_001, 2_000_002]
    blended = loaded["policies"]["blended"]
    assert blended["cases"]["positive/a/both"]["metrics"] is None  # n/a
    assert blended["aggregate"]["rms_velocity_error_ratio_geomean"]["mean"] == pytest.approx(0.25)
    assert blended["aggregate"]["held_out_rms_velocity_error_ratio_geomean"] is None  # its one case is a thesis case
    assert blended["aggregate"]["thesis_rms_velocity_error_ratio_geomean"]["mean"] == pytest.approx(0.25)
    assert cons["aggregate"]["held_out_rms_velocity_error_ratio_geomean"]["mean"] == pytest.approx(1.0)
    assert cons["aggregate"]["rms_velocity_error_ratio_geomean"]["mean"] == pytest.approx(1.0)
    assert loaded["cases"]["full/b/nominal"]["thesis"] is True


def test_markdown_and_plot(tmp_path):
    report = _synthetic_report()
    paths = bm.write_report(report, tmp_path)
    text = paths["md"].read_text()
    assert "positive/a/both" in text and "n/a" in text and "0.250" in text
    assert "2.00 [" in text  # mean with its interval
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "**Reduced run**: 2 of the suite's 26 cases" in text  # two made-up cases of the test suite


def _fake_report(the_suite: bm.Suite) -> dict:
    results = {(0, c, s): {**{k: 1.0 for k in bm.METRICS}, "terminated": 0.0}
               for c, case in enumerate(the_suite.cases) for s in case.seeds}
    return bm.build_report(the_suite, [("conservative", "conservative")], results, n_resamples=10)


def test_a_reduced_run_says_so_and_a_whole_id_does_not():
    whole = bm.get_suite("test", episodes=2)
    one_id = bm.Suite("test", whole.purpose, tuple(c for c in whole.cases if c.direction == "negative"))
    assert bm.reduction(_fake_report(one_id)) == "2 of 10 seeds per stochastic case"
    full_seeds = bm.get_suite("test")
    negative = bm.Suite("test", full_seeds.purpose, tuple(c for c in full_seeds.cases if c.direction == "negative"))
    assert bm.reduction(_fake_report(negative)) is None
    fewer = bm.Suite("test", full_seeds.purpose, negative.cases[:3])
    assert bm.reduction(_fake_report(fewer)) == "3 of the suite's 14 cases of svdp_gym/SvDP-Negative-v0"
    assert "Reduced run" not in bm.markdown(_fake_report(negative))


# ----------------------------------------------------------------------------- runner


def _tiny_suite() -> bm.Suite:
    traj = ref.stroke(0.30, 0.38, 0.1, kind="quintic", blend_time_s=0.3, initial_rest_s=0.1, final_dwell_s=0.2)
    case = bm.Case("positive/tiny/both", "svdp_gym/SvDP-Positive-v0", traj, "both", (2_000_000, 2_000_001))
    return bm.Suite("tiny", "test", (case,))


@pytest.mark.slow
def test_tiny_run_gives_the_same_figures_with_one_or_two_workers():
    one = bm.run_suite(["conservative"], _tiny_suite(), workers=1, progress=False, resolver=RESOLVER)
    two = bm.run_suite(["conservative"], _tiny_suite(), workers=2, progress=False, resolver=RESOLVER)
    assert one == two
    case = one["policies"]["conservative"]["cases"]["positive/tiny/both"]
    rms = [e["rms_velocity_error_mm_s"] for e in case["episodes"]]
    assert rms[0] != rms[1]  # the seeds change the noise and the plant
    assert case["metrics"]["rms_velocity_error_mm_s"]["n"] == 2 and not case["any_terminated"]


def test_runner_refuses_bad_arguments():
    with pytest.raises(ValueError, match="workers"):
        bm.run_suite(["conservative"], _tiny_suite(), workers=0, progress=False, resolver=RESOLVER)
    with pytest.raises(ValueError, match="seeds"):
        bm.run_suite(["conservative"], _tiny_suite(), seeds=3, progress=False, resolver=RESOLVER)
    with pytest.raises(ValueError, match="unique"):
        bm.run_suite(["conservative", "conservative"], _tiny_suite(), progress=False, resolver=RESOLVER)
    with pytest.raises(TypeError, match="resolver"):
        bm.run_suite(["conservative"], _tiny_suite(), progress=False, resolver="no_colon")
    with pytest.raises(ValueError, match="resolver"):
        bm.load_resolver("agents.resolver:missing")
    with pytest.raises(TypeError, match="predict"):
        bm.run_suite(["conservative"], _tiny_suite(), workers=1, progress=False, resolver=lambda spec, d: object())


@pytest.mark.slow  # importing the baselines (scipy.signal) takes a few seconds
def test_resolve_policy():
    import baselines
    from agents.resolver import resolve_policy
    from agents.store import TRAINED_DIR

    policy = resolve_policy("conservative", "negative")
    assert isinstance(policy, baselines.BaselinePolicy) and policy.direction == "negative"
    assert resolve_policy("blended", "positive") is None
    assert resolve_policy("blended", "full").name == "blended"
    # an agent applies to the id it was trained on only (decided from its json, no model load)
    assert resolve_policy(str(TRAINED_DIR / "legacy" / "sac_SvDP-Positive-v0.zip"), "negative") is None
    with pytest.raises(ValueError, match="direction"):
        resolve_policy("conservative", "sideways")


@pytest.mark.slow
def test_cli_refuses_an_unknown_policy(capsys):
    from svdp_app.suite_run import main

    assert main(["--benchmark", "no_such_policy", "--out", "unused"]) == 2
    assert "neither a baseline" in capsys.readouterr().err
