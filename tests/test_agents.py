"""Agents: hyperparameters, residual wrapper, train.py (short real run, evaluation, errors)."""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import baselines
import svdp_gym  # noqa: F401
from agents import (ALGOS, AgentPolicy, ResidualWrapper, load_agent, load_hyperparams, parse_kwargs,
                    shipped_agents)
from agents.config import ConfigError, build_env_kwargs
from svdp_gym.constants import NOMINAL
from svdp_gym.evaluation import evaluate
from svdp_gym.observation import INDEX
from svdp_gym.reward import RewardConfig

ROOT = Path(__file__).resolve().parents[1]
POS = "svdp_gym/SvDP-Positive-v0"
NEG = "svdp_gym/SvDP-Negative-v0"

pytest.importorskip("stable_baselines3")


class _Linear:
    """A stand-in model: deterministic action = clip(W @ obs)."""

    def __init__(self, seed: int = 0) -> None:
        self.w = np.random.default_rng(seed).normal(0.0, 0.3, size=(2, 16))

    def predict(self, obs, deterministic=True):
        return np.clip(self.w @ np.asarray(obs, dtype=np.float64), -1, 1).astype(np.float32), None


@pytest.mark.parametrize("algo", ALGOS)
def test_hyperparams_have_default_and_ids(algo):
    for env_id in (POS, NEG, "svdp_gym/SvDP-Full-v0"):
        hp = load_hyperparams(algo, env_id)
        assert hp["n_timesteps"] > 0 and "env_kwargs" in hp
        build_env_kwargs(hp["env_kwargs"])  # the YAML kwargs are valid env kwargs
        gym.make(env_id, **build_env_kwargs(hp["env_kwargs"])).close()


def test_parse_kwargs():
    assert parse_kwargs(["trajectory=ramp", "action_repeat=2", "sensor_noise=true",
                         "reward={velocity_error_scale_m_s: 0.03}"]) == {
        "trajectory": "ramp", "action_repeat": 2, "sensor_noise": True, "reward": {"velocity_error_scale_m_s": 0.03}}
    assert isinstance(build_env_kwargs({"reward": {"velocity_error_scale_m_s": 0.03}})["reward"], RewardConfig)
    with pytest.raises(ConfigError):
        parse_kwargs(["no_equals_sign"])
    with pytest.raises(ConfigError):
        build_env_kwargs({"reward": {"nonsense": 1}})


@pytest.mark.parametrize("direction,env_id", [("positive", POS), ("negative", NEG)])
def test_zero_residual_is_the_baseline(direction, env_id):
    """With a zero residual the wrapped env reproduces the baseline exactly (it runs every 1 ms)."""
    ref = evaluate(baselines.make("conservative", direction), env_id).episodes[0]
    env = ResidualWrapper(gym.make(env_id), "conservative", [0.8, 0.2], action_repeat=5)
    env.reset(seed=0)
    done, n, info = False, 0, {}
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        done = term or trunc
        n += 1
    assert n == -(-ref.length // 5)
    for key, value in ref.metrics.items():
        assert info["episode_metrics"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


class _Zero:
    def predict(self, obs, deterministic=True):
        return np.zeros(2, np.float32), None


@pytest.mark.slow
def test_residual_baseline_uses_the_env_servo_limit():
    """On an env whose servo limit is 0.8 of nominal, the zero-residual wrapper and AgentPolicy
    still reproduce the baseline told that limit (the nominal-limit baseline differs)."""
    params = dataclasses.replace(NOMINAL, servo_speed_limit_rad_s=0.8 * NOMINAL.servo_speed_limit_rad_s)
    kwargs = {"params": params}
    ref = evaluate(baselines.make("high_performance", "positive"), POS, kwargs).episodes[0].metrics
    env = ResidualWrapper(gym.make(POS, **kwargs), "high_performance", 0.5, action_repeat=1)
    env.reset(seed=0)
    done, info = False, {}
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        done = term or trunc
    replayed = evaluate(AgentPolicy(_Zero(), 1, "high_performance", 0.5, "positive"), POS, kwargs).episodes[0].metrics
    for key, value in ref.items():
        assert info["episode_metrics"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        assert replayed[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    untold = baselines.make("high_performance", "positive")
    untold.set_servo_limit = lambda limit: None  # keeps the nominal limit
    nominal_limit = evaluate(untold, POS, kwargs).mean()
    assert abs(nominal_limit["rms_velocity_error_mm_s"] - ref["rms_velocity_error_mm_s"]) > 1e-3


def test_agent_policy_replays_the_wrapper():
    """AgentPolicy on a plain 1 ms env gives the same episode as the model in the ResidualWrapper."""
    model = _Linear(1)
    env = ResidualWrapper(gym.make(NEG, trajectory="ramp"), "conservative", [0.5, 0.2], action_repeat=3)
    obs, _ = env.reset(seed=0)
    done, info, ret, n = False, {}, 0.0, 0
    while not done:
        obs, r, term, trunc, info = env.step(model.predict(obs)[0])
        done = term or trunc
        ret += r
        n += 1
    policy = AgentPolicy(model, 3, "conservative", [0.5, 0.2], "negative")
    res = evaluate(policy, NEG, {"trajectory": "ramp"}).episodes[0]
    for key, value in res.metrics.items():
        assert info["episode_metrics"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_wrapper_reward_is_the_native_repeat_reward():
    """Agent reward = mean dense reward over the repeated periods (as the env's own action_repeat)."""
    env = ResidualWrapper(gym.make(POS), "conservative", 0.0, action_repeat=4)
    env.reset(seed=0)
    raw = gym.make(POS)
    raw.reset(seed=0)
    policy = baselines.make("conservative", "positive")
    obs, _ = raw.reset(seed=0)
    start = True
    for _ in range(50):
        rewards = []
        for _ in range(4):
            a, _ = policy.predict(obs, episode_start=[start])
            start = False
            obs, r, *_ = raw.step(a)
            rewards.append(r)
        _, r_agent, *_ = env.step(np.zeros(2, np.float32))
        assert r_agent == pytest.approx(np.mean(rewards), rel=1e-12)


def test_wrapper_termination_penalty_counts_agent_steps():
    """On an end stop the wrapper adds -ceil(remaining periods / action_repeat), as the env's own
    action_repeat: a saturating residual holds action (1, -1) like the native env (measured: both
    hit the end stop at agent step 862 with reward -571.27)."""
    env = ResidualWrapper(gym.make(POS), "conservative", [2.0, 2.0], action_repeat=4)
    native = gym.make(POS, action_repeat=4)
    env.reset(seed=0)
    native.reset(seed=0)
    action = np.array([1.0, -1.0], np.float32)
    for n in range(1, 10_000):
        _, r_wrapped, term_wrapped, trunc_wrapped, _ = env.step(action)
        _, r_native, term_native, trunc_native, info = native.step(action)
        assert (term_wrapped, trunc_wrapped) == (term_native, trunc_native), n
        if term_native or trunc_native:
            break
    assert term_native and info["termination_reason"] == "end_stop"
    assert r_native < -100  # the penalty dominates: hundreds of agent steps were left
    assert r_wrapped == pytest.approx(r_native, rel=1e-9)


class _FeedForward:
    """A stand-in model: servo residual = gain * the reference-velocity observation, valve 0."""

    def __init__(self, gain: float) -> None:
        self.gain = gain

    def predict(self, obs, deterministic=True):
        return np.array([self.gain * obs[INDEX["reference_velocity"]], 0.0], np.float32), None


@pytest.mark.parametrize("direction,env_id,measured", [("positive", POS, 1.94), ("negative", NEG, 1.82)])
def test_feed_forward_residual_on_conservative(direction, env_id, measured):
    """The correction residual RL on the conservative set has to find exists: a linear velocity
    feed-forward (gain 1.2, residual scale 1 on the servo) takes the conservative quintic error
    from 15.79 / 5.49 mm/s to 1.94 / 1.82 mm/s (measured; bound: within 0.3 mm/s)."""
    policy = AgentPolicy(_FeedForward(1.2), 1, "conservative", [1.0, 0.0], direction)
    rms = evaluate(policy, env_id).mean()["rms_velocity_error_mm_s"]
    conservative = evaluate(baselines.make("conservative", direction), env_id).mean()["rms_velocity_error_mm_s"]
    assert rms == pytest.approx(measured, abs=0.3)
    assert rms < conservative / 2.5


def test_resolve_config_merges_yaml_and_command_line():
    from agents.training import resolve_config

    config = resolve_config("td3", NEG, {"trajectory": "ramp"})
    assert (config.n_timesteps, config.residual, config.residual_scale) == (80_000, "high_performance", [0.1, 0.1])
    assert config.env_kwargs["trajectory"] == "ramp" and config.env_kwargs["action_repeat"] == 5
    assert "action_noise" not in config.hyperparams and config.hyperparams["gamma"] == 0.98
    plain_rl = resolve_config("td3", NEG, residual="none", residual_scale=[0.5], n_timesteps=10)
    assert (plain_rl.residual, plain_rl.residual_scale, plain_rl.n_timesteps) == (None, 0.0, 10)
    assert resolve_config("td3", NEG, residual_scale=[0.5]).residual_scale == 0.5
    with pytest.raises(ConfigError, match="residual_scale"):
        resolve_config("td3", NEG, residual_scale=[-1.0])


@pytest.mark.slow
def test_periodic_evaluation_keeps_the_best_model_within_the_limit(tmp_path):
    """Every run appends a row of the env's metrics; best_model.zip only when the pressure limit
    is kept no worse than the reference (here: any excess allowed, then none)."""
    from agents.training import PeriodicEvaluation, build_model, make_training_env, resolve_config
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = resolve_config("td3", NEG, {"action_repeat": 10}, n_timesteps=10)
    model = build_model(config, DummyVecEnv([lambda: make_training_env(config, 0)]))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    (tmp_path / "strict").mkdir()
    (tmp_path / "loose").mkdir()
    strict = PeriodicEvaluation(config, tmp_path / "strict", limit_ref=(-1.0, -1.0))
    loose = PeriodicEvaluation(config, tmp_path / "loose", limit_ref=(math.inf, math.inf))
    for callback in (strict, loose):
        callback.init_callback(model)
        m = callback.run()
    rows = list(csv.DictReader(open(tmp_path / "loose" / "evaluations.csv")))
    assert len(rows) == 1 and float(rows[0]["rms_velocity_error_mm_s"]) == pytest.approx(m["rms_velocity_error_mm_s"])
    assert m["time_above_limit_s"] > 0  # the negative stroke exceeds 25 bar with the HP set underneath
    assert (tmp_path / "loose" / "best_model.zip").is_file()
    assert not (tmp_path / "strict" / "best_model.zip").exists()


def test_command_line_keeps_its_options():
    from agents.cli import parser

    options = {s for action in parser()._actions for s in action.option_strings}
    assert options >= {
        "-h", "--help", "--algo", "--env", "--env-kwargs", "--timesteps", "--seed", "--n-envs", "--residual",
        "--residual-scale", "--eval-freq", "--checkpoint-freq", "--out", "--evaluate", "--compare", "--agent",
        "--no-shipped", "--directions", "--trajectories", "--plot-dir", "--plot-prefix", "--episodes",
        "--eval-seed", "--no-compare", "--compare-own-direction", "--no-progress-bar", "--threads"}
    assert parser().parse_args([]).directions == ["positive", "negative", "full"]


def _run(*args, timeout=240):
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.slow
def test_short_training_run_writes_everything_and_evaluates(tmp_path):
    """A real (short) training run: outputs beside the model, then --evaluate rebuilds the residual policy."""
    out = tmp_path / "run"
    proc = _run("--algo", "sac", "--env", NEG, "--residual", "high_performance", "--timesteps", "1500", "--seed", "3", "--out", str(out),
                "--no-compare", "--no-progress-bar", "--checkpoint-freq", "1000", "--eval-freq", "1000",
                "--env-kwargs", "action_repeat=10")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("config.yaml", "command.txt", "seed.txt", "progress.csv", "evaluations.csv", "model.zip",
                 "model.json", "evaluation.json"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert (out / "seed.txt").read_text().strip() == "3"
    assert "--timesteps 1500" in (out / "command.txt").read_text()
    rows = list(csv.DictReader(open(out / "evaluations.csv")))
    assert rows and float(rows[-1]["rms_velocity_error_mm_s"]) > 0
    meta = json.loads((out / "model.json").read_text())
    assert meta["residual"] == "high_performance" and meta["action_repeat"] == 10 and meta["algo"] == "sac"
    policy, _ = load_agent(out / "model.zip")
    assert policy.baseline is not None and policy.action_repeat == 10
    # --evaluate needs the path only and reproduces the run's own final evaluation
    proc = _run("--evaluate", str(out / "model.zip"), "--out", str(tmp_path / "ev"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["mean"]
    first = json.loads((out / "evaluation.json").read_text())["mean"]
    # same policy, same deterministic env: the same figure
    assert again["rms_velocity_error_mm_s"] == pytest.approx(first["rms_velocity_error_mm_s"], rel=1e-6)


@pytest.mark.slow
def test_shipped_agents_evaluate():
    """Each shipped agent loads from its zip alone; one is evaluated and matches its json figures."""
    zips = shipped_agents()
    assert zips, "no shipped agents in agents/trained/"
    for z in zips:
        assert z.stat().st_size < 5e6
        meta = json.loads(z.with_suffix(".json").read_text())
        assert {"algo", "env_id", "residual", "action_repeat", "evaluation"} <= set(meta)
    z = zips[0]
    policy, meta = load_agent(z)
    result = evaluate(policy, meta["env_id"], {}, 1, seed=0).mean()
    recorded = meta["evaluation"]["nominal"]["mean"]
    assert result["rms_velocity_error_mm_s"] == pytest.approx(recorded["rms_velocity_error_mm_s"], rel=1e-6)
    proc = _run("--evaluate", str(z), "--episodes", "1")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "v rms" in proc.stdout


def test_evaluate_a_baseline_on_a_variant(capsys):
    import train

    assert train.main(["--evaluate", "conservative", "--env", NEG, "--env-kwargs", "trajectory=ramp"]) == 0
    assert "conservative on svdp_gym/SvDP-Negative-v0" in capsys.readouterr().out


@pytest.mark.parametrize("argv,needle", [
    (["--env", "svdp_gym/SvDP-Nope-v0"], "unknown env id"),
    (["--env-kwargs", "bogus=1", "--timesteps", "10"], "cannot make"),
    (["--env-kwargs", "trajectory=zigzag", "--timesteps", "10"], "cannot make"),
    (["--env-kwargs", "novalue", "--timesteps", "10"], "key=value"),
    (["--residual", "nonsense", "--timesteps", "10"], "unknown baseline"),
    (["--residual", "blended", "--timesteps", "10"], "cannot run on this env"),
    (["--evaluate", "does/not/exist.zip"], "no saved agent"),
    (["--evaluate", "conservative", "--env", "foo/Bar-v0"], "unknown env id"),
])
def test_user_errors_exit_2_with_one_message(argv, needle, capsys, tmp_path):
    import train

    assert train.main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_unknown_algo_exits_2():
    proc = _run("--algo", "dqn", "--timesteps", "10")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.training
@pytest.mark.slow
def test_default_job_beats_the_conservative_baseline(tmp_path):
    """``python train.py`` (the main job) within 15 minutes, beating conservative on its env."""
    import time

    t0 = time.time()
    proc = _run("--out", str(tmp_path / "main"), timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert time.time() - t0 < 15 * 60
    agent = json.loads((tmp_path / "main" / "evaluation.json").read_text())["mean"]
    cons = evaluate(baselines.make("conservative", "positive"), POS).mean()
    assert agent["rms_velocity_error_mm_s"] < cons["rms_velocity_error_mm_s"]
    assert agent["max_limit_excess_bar"] <= cons["max_limit_excess_bar"] + 1e-6
