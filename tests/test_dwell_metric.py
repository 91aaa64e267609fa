"""The at-rest metrics (rms_dwell_position_error_mm, dwell_duration_s): what they count, the
single and batched envs' agreement on them, and issue 19's target 5 judged with them."""
from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym
from svdp_app import targets
from svdp_gym import protocol as bm
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant import ENERGY_NAMES
from svdp_gym.protocol.report import markdown as report_markdown
from svdp_gym.task import trajectories as tr
from svdp_gym.task.episode import EpisodeScore
from svdp_gym.task.reference_shapes import stroke
from svdp_gym.task.reward import RewardConfig, at_rest

POSITIVE = "svdp_gym/SvDP-Positive-v0"
SHORT_STROKE = stroke(0.100, 0.160, 0.1, blend_time_s=0.2, initial_rest_s=0.15, final_dwell_s=0.25)
"""0.15 s rest, a 60 mm stroke in 0.8 s, 0.25 s dwell; window: all of it."""


def _rest_mask(traj: tr.Trajectory) -> np.ndarray:
    """The window's periods at rest, counted from the trajectory's own arrays."""
    start, stop = traj.evaluation_window
    mask = np.zeros(len(traj), dtype=bool)
    mask[start:stop] = (traj.velocity_m_s[start:stop] == 0.0) & (traj.acceleration_m_s2[start:stop] == 0.0)
    return mask


def _score(traj: tr.Trajectory, offset_at_rest_m: float, offset_moving_m: float) -> dict[str, float]:
    """EpisodeScore fed a piston that sits ``offset_at_rest_m`` off the reference at rest, else ``offset_moving_m``."""
    x, v, a = traj.position_m.tolist(), traj.velocity_m_s.tolist(), traj.acceleration_m_s2.tolist()
    score = EpisodeScore(RewardConfig(), x, v, a, traj.evaluation_window)
    score.begin_step(0.0, np.zeros(len(ENERGY_NAMES)))
    for k in range(1, len(traj)):
        offset = offset_at_rest_m if at_rest(v[k], a[k]) else offset_moving_m
        score.period(k, [x[k] - offset, v[k], 20e5, 20e5])
    return score.summary()


def test_a_constant_offset_at_rest_gives_its_rms_and_the_rest_length():
    m = _score(SHORT_STROKE, 0.002, 0.010)
    rest = _rest_mask(SHORT_STROKE)
    rest[0] = False  # period 0 is the reset, never scored
    assert m["rms_dwell_position_error_mm"] == pytest.approx(2.0, rel=1e-12)
    assert m["dwell_duration_s"] == pytest.approx(rest.sum() * CONTROL_PERIOD_S, abs=1e-12)
    assert m["dwell_duration_s"] == pytest.approx(0.15 + 0.25, abs=2.5e-3)
    assert 2.0 < m["rms_position_error_mm"] < 10.0  # the whole window mixes in the moving periods


def test_the_thesis_strokes_dwell_is_the_dwell_after_the_stroke():
    for traj in (tr.quintic(1), tr.ramp(1), tr.quintic(-1)):
        m = _score(traj, 0.001, 0.0)
        assert m["dwell_duration_s"] == pytest.approx(_rest_mask(traj).sum() * CONTROL_PERIOD_S, abs=1e-12)
        assert m["dwell_duration_s"] == pytest.approx(tr.MIDDLE_DWELL_S, abs=2.5e-3), traj.name
        assert m["rms_dwell_position_error_mm"] == pytest.approx(1.0, rel=1e-12)
    whole = tr.full()
    expected = tr.INITIAL_DWELL_S + tr.MIDDLE_DWELL_S + tr.FINAL_DWELL_S
    assert _score(whole, 0.0, 0.0)["dwell_duration_s"] == pytest.approx(expected, abs=5e-3)


def test_a_window_without_a_dwell_reports_zero():
    t = np.arange(400) * CONTROL_PERIOD_S
    moving = tr.Trajectory(t, 0.2 + 0.05 * t, np.full(t.size, 0.05), np.zeros(t.size), (0, t.size), 1, "moving")
    m = _score(moving, 0.002, 0.003)
    assert m["dwell_duration_s"] == 0.0 and m["rms_dwell_position_error_mm"] == 0.0
    assert m["rms_position_error_mm"] == pytest.approx(3.0)


def test_the_env_reports_the_error_of_its_own_trace_at_rest():
    """Conservative on the thesis stroke: the metric is the rms of the step infos' position error at rest."""
    import baselines

    env = gym.make(POSITIVE)
    policy = baselines.make("conservative", "positive")
    obs, info = env.reset(seed=0)
    policy.set_servo_limit(env.unwrapped.servo_speed_limit_rad_s)
    traj = env.unwrapped.trajectory
    rest = _rest_mask(traj)
    errors, done, k = [], False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        k += 1
        done = terminated or truncated
        if rest[k]:
            errors.append(info["reference_position_m"] - info["piston_position_m"])
    m = info["episode_metrics"]
    assert not terminated and m["dwell_duration_s"] == pytest.approx(len(errors) * CONTROL_PERIOD_S)
    assert m["rms_dwell_position_error_mm"] == pytest.approx(1e3 * math.sqrt(np.mean(np.square(errors))), rel=1e-9)
    assert 0.0 < m["rms_dwell_position_error_mm"] < m["rms_position_error_mm"]


def test_the_batched_env_gives_the_single_envs_dwell_figures():
    """Both envs run the whole short stroke (no end stop) and end in the same step."""
    kwargs = dict(trajectory=SHORT_STROKE, sensor_noise=True, randomize=True, action_repeat=5)
    batched = gym.make_vec(POSITIVE, num_envs=2, **kwargs)
    singles = [gym.make(POSITIVE, **kwargs) for _ in range(2)]
    batched.reset(seed=[3, 4])
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
    rng = np.random.default_rng(0)
    ended = False
    while not ended:
        actions = (np.array([[0.05, 0.0], [-0.05, 0.0]]) + rng.uniform(-0.2, 0.2, (2, 2))).astype(np.float32)
        _, _, terminated, truncated, info = batched.step(actions)
        outs = [env.step(actions[i]) for i, env in enumerate(singles)]
        assert [o[3] for o in outs] == list(truncated) and not any(terminated) and not any(o[2] for o in outs)
        ended = bool(truncated.all())
    for i, out in enumerate(outs):
        single = out[4]["episode_metrics"]
        assert {key: info["episode_metrics"][key][i] for key in single} == single, i
        assert single["dwell_duration_s"] > 0.0 and single["rms_dwell_position_error_mm"] > 0.0


# ----------------------------------------------------------------------------- target 5

CASES = ("positive/thesis_quintic/nominal", "positive/thesis_ramp/both")


def _report(dwell_mm: dict[str, float], dwell_s: float = 1.0, agent_ends: bool = False) -> dict:
    """A 2-case report where every set beats nothing but the figures target 5 reads."""
    suite = bm.get_suite("test", episodes=2)
    suite = bm.Suite(suite.name, suite.purpose, tuple(c for c in suite.cases if c.name in CASES))
    velocity = {"conservative": 10.0, "high_performance": 2.0, "agent": 1.0}
    results = {}
    for p, name in enumerate(velocity):
        for c, case in enumerate(suite.cases):
            for seed in case.seeds:
                results[(p, c, seed)] = {**{m: 0.0 for m in bm.METRICS}, "rms_velocity_error_mm_s": velocity[name],
                                         "rms_dwell_position_error_mm": dwell_mm[name], "dwell_duration_s": dwell_s,
                                         "terminated": float(agent_ends and name == "agent")}
    return bm.build_report(suite, [(n, n) for n in velocity], results, n_resamples=50)


def _five(report: dict) -> dict:
    return targets.check(report, agent="agent")[0]["targets"]["5_holds_at_rest"]


def test_target_5_flips_when_the_agent_holds_worse_than_conservative_at_rest():
    assert _five(_report({"conservative": 0.9, "high_performance": 0.1, "agent": 0.8}))["met"] is True
    worse = _report({"conservative": 0.9, "high_performance": 0.1, "agent": 1.1})
    five = _five(worse)
    assert five["met"] is False and five["cases_ok"] == 0 and five["cases_with_dwell"] == 2
    md = targets.markdown(targets.check(worse, agent="agent")[0])
    assert "| **missed** | 0 of 2" in md and "rms x err at rest [mm]" in md
    ended = _five(_report({"conservative": 0.9, "high_performance": 0.1, "agent": 0.8}, agent_ends=True))
    assert ended["met"] is False and ended["new_terminations"] == list(CASES)


def test_target_5_without_a_dwell_or_without_the_key_is_not_judged():
    no_dwell = _five(_report({"conservative": 0.0, "high_performance": 0.0, "agent": 0.0}, dwell_s=0.0))
    assert no_dwell["met"] is None and no_dwell["cases_with_dwell"] == 0 and "no case has a dwell" in no_dwell["note"]
    report = _report({"conservative": 0.9, "high_performance": 0.1, "agent": 1.1})
    for entry in report["policies"].values():
        for case in entry["cases"].values():
            del case["metrics"]["rms_dwell_position_error_mm"]
            for episode in case["episodes"]:
                del episode["rms_dwell_position_error_mm"]
    lacking = _five(report)
    assert lacking["met"] is None and "the report lacks rms_dwell_position_error_mm" in lacking["note"]
    assert lacking["figure"] == "rms_position_error_mm"


def test_the_report_tables_read_a_report_written_before_the_dwell_metrics():
    report = _report({"conservative": 0.9, "high_performance": 0.1, "agent": 1.1})
    assert "at rest x err [mm]" in report_markdown(report) and re.search(r"\| +1\.10 \|", report_markdown(report))
    for entry in report["policies"].values():
        for case in entry["cases"].values():
            for key in ("rms_dwell_position_error_mm", "dwell_duration_s"):
                del case["metrics"][key]
    md = report_markdown(report)
    assert "at rest x err [mm]" in md and not re.search(r"\| +1\.10 \|", md) and re.search(r"\| n/a +\|", md)
