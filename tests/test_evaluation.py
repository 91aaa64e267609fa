"""svdp_gym.protocol.rollout: rollout / evaluate semantics, format_table, plot_traces."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
from svdp_gym.protocol.rollout import (
    TRACE_KEYS,
    EpisodeResult,
    EvaluationResult,
    evaluate,
    format_table,
    plot_run,
    plot_traces,
    rollout,
)

ENV_ID = "svdp_gym/SvDP-Positive-v0"
_T = np.arange(0.0, 0.3, 1e-3)
SHORT = {"time_s": _T, "position_m": 0.1 + 0.05 * _T ** 2}
"""A 300-period user trajectory (its evaluation window is the whole trajectory)."""


class RecordingPolicy:
    """Constant action; records what ``rollout`` passes to it."""

    def __init__(self, action=(0.01, -1.0)) -> None:
        self.action = np.asarray(action, dtype=np.float32)
        self.resets = 0
        self.starts: list[bool] = []
        self.states: list = []

    def reset(self) -> None:
        self.resets += 1

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        assert deterministic is True
        assert np.shape(observation) == (16,)
        self.starts.append(bool(np.asarray(episode_start).reshape(-1)[0]))
        self.states.append(state)
        return self.action.copy(), len(self.starts)


def test_rollout_passes_episode_start_state_and_reset():
    policy = RecordingPolicy()
    env = gym.make(ENV_ID, trajectory=SHORT)
    result = rollout(policy, env, seed=0)
    env.close()
    assert policy.resets == 1
    assert policy.starts[0] is True and not any(policy.starts[1:])
    assert policy.states[0] is None and policy.states[1:4] == [1, 2, 3]  # state fed back
    assert isinstance(result, EpisodeResult)
    assert result.length == len(SHORT["time_s"]) == len(policy.starts)
    assert result.trace is None and not result.terminated
    assert math.isfinite(result.episode_return)
    assert set(result.metrics) >= {"rms_velocity_error_mm_s", "rms_position_error_mm", "time_above_limit_s"}


def test_rollout_rejects_non_policy():
    env = gym.make(ENV_ID, trajectory=SHORT)
    with pytest.raises(TypeError):
        rollout(object(), env, seed=0)
    env.close()


def test_record_arrays_have_one_entry_per_step():
    env = gym.make(ENV_ID, trajectory=SHORT)
    result = rollout(RecordingPolicy((0.5, 0.0)), env, seed=0, record=True)
    env.close()
    assert set(result.trace) == set(TRACE_KEYS)
    for key, arr in result.trace.items():
        assert arr.shape == (result.length,), key
        assert np.all(np.isfinite(arr)), key
    np.testing.assert_allclose(result.trace["time_s"], 1e-3 * np.arange(1, result.length + 1))
    np.testing.assert_allclose(result.trace["servo_command_rpm"], 1500.0)
    np.testing.assert_allclose(result.trace["valve_command"], 0.5)
    assert result.trace["servo_speed_rpm"][-1] > 1000.0  # the servo follows the command
    np.testing.assert_allclose(result.trace["reward"].sum(), result.episode_return, rtol=1e-9)


def test_seeded_determinism_and_episode_seeds():
    policy = baselines.make("conservative", "positive")
    kwargs = {"trajectory": SHORT, "sensor_noise": True}
    a = evaluate(policy, ENV_ID, kwargs, n_episodes=2, seed=5, record_first=True)
    b = evaluate(policy, ENV_ID, kwargs, n_episodes=2, seed=5, record_first=True)
    c = evaluate(policy, ENV_ID, kwargs, n_episodes=1, seed=6)
    assert isinstance(a, EvaluationResult) and a.env_id == ENV_ID and a.env_kwargs == kwargs
    assert len(a.episodes) == 2
    assert a.episodes[0].trace is not None and a.episodes[1].trace is None
    for x, y in zip(a.episodes, b.episodes):
        assert x.metrics == y.metrics and x.episode_return == y.episode_return
    np.testing.assert_array_equal(a.episodes[0].trace["measured_position_m"], b.episodes[0].trace["measured_position_m"])
    assert a.episodes[1].metrics == c.episodes[0].metrics  # episode i uses seed + i
    assert a.episodes[0].metrics != a.episodes[1].metrics  # noise differs between seeds


def test_mean_and_std():
    eps = tuple(EpisodeResult({"m": v}, float(v), 10, v > 2, None) for v in (1.0, 3.0))
    res = EvaluationResult("x", {}, eps)
    assert res.mean()["m"] == 2.0 and res.std()["m"] == 1.0
    assert res.mean()["episode_return"] == 2.0 and res.mean()["terminated"] == 0.5
    assert res.mean()["length"] == 10.0 and res.std()["length"] == 0.0
    assert EvaluationResult("x", {}, ()).mean() == {}


def test_evaluate_validates_n_episodes():
    with pytest.raises(ValueError):
        evaluate(RecordingPolicy(), ENV_ID, {"trajectory": SHORT}, n_episodes=0)


def test_format_table():
    rows = [{"a": "cons+", "b": 1.23456, "c": float("nan")}, {"a": "HP-", "b": 10.0, "c": None}]
    text = format_table(rows, [("a", "set"), ("b", "value"), ("c", "other"), ("d", "missing")], floatfmt=".2f")
    lines = text.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith("| set") and "value" in lines[0] and "missing" in lines[0]
    assert set(lines[1]) <= set("|-: ")
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    assert cells == [["cons+", "1.23", "-", ""], ["HP-", "10.00", "", ""]]
    assert len({len(line) for line in lines}) == 1  # padded to common widths
    per_key = format_table(rows, [("b", "value")], floatfmt={"b": ".1f"})
    assert "1.2 |" in per_key
    with pytest.raises(ValueError):
        format_table(rows, [])


def test_plot_traces_and_plot_run_write_png(tmp_path):
    env = gym.make(ENV_ID, trajectory=SHORT)
    traces = {name: rollout(baselines.make(name, "positive"), env, seed=0, record=True).trace
              for name in ("conservative", "high_performance")}
    env.close()
    path = tmp_path / "sub" / "overlay.png"
    plot_traces(traces, path, "overlay")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run_path = tmp_path / "run.png"
    plot_run(traces["conservative"], run_path, "run")
    assert run_path.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError):
        plot_traces({}, tmp_path / "empty.png", "empty")
