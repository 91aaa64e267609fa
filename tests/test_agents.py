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
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.protocol.rollout import evaluate
from svdp_gym.task.observation import INDEX
from svdp_gym.task.reward import RewardConfig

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
def test_hyperparams_are_zoo_entries(algo):
    """Every id has a complete entry in rl-baselines3-zoo's schema: only zoo keys and the
    algorithm's constructor arguments, policy_kwargs as a string, env kwargs the env takes and
    wrappers that build on it."""
    import inspect

    from agents.config import ZOO_KEYS, algo_class, eval_policy_kwargs
    from agents.training import wrap

    accepted = set(ZOO_KEYS) | set(inspect.signature(algo_class(algo).__init__).parameters) - {"self", "env"}
    assert {"policy", "policy_kwargs"} <= accepted - set(ZOO_KEYS)  # constructor arguments, not consumed
    for env_id in (POS, NEG, "svdp_gym/SvDP-Full-v0", "default"):
        hp = load_hyperparams(algo, env_id)
        assert set(hp) <= accepted, set(hp) - accepted
        assert hp["n_timesteps"] > 0 and isinstance(hp["policy_kwargs"], str)
        assert eval_policy_kwargs(hp["policy_kwargs"])["net_arch"]
        assert hp["env_kwargs"]["trajectory"] == "random" and hp["env_kwargs"]["randomize"] is True
        assert hp["env_kwargs"]["sensor_noise"] is True
        if env_id == "default":
            continue
        env = wrap(gym.make(env_id, **hp["env_kwargs"]), [next(iter(w.items())) for w in hp.get("env_wrapper", [])])
        obs, _ = env.reset(seed=0)
        # SAC: plain RL on the whole observation; PPO and TD3: the reference entries only, the
        # negative PPO entry without the reference position
        expected = {"sac": 16, "ppo": 6 if env_id == NEG else 7, "td3": 7}[algo]
        assert obs.shape == env.observation_space.shape == (expected,)
        env.close()


def test_project_settings_and_their_errors(tmp_path):
    from agents.config import load_project_settings

    full = load_project_settings("svdp_gym/SvDP-Full-v0")
    assert full["validation"]["trajectories"] == ["quintic_0.9x", "sinusoid", "multi_segment"]
    assert full["test"] == load_project_settings(POS)["test"]  # merged key by key with default
    (tmp_path / "project.yaml").write_text("default: {eval_every: 3}\n")
    with pytest.raises(ConfigError, match="unknown keys"):
        load_project_settings(POS, tmp_path)
    (tmp_path / "sac.yaml").write_text("default: {n_timesteps: 10, normalize: true}\n")
    with pytest.raises(ConfigError, match="normalize"):
        load_hyperparams("sac", POS, tmp_path)
    (tmp_path / "sac.yaml").write_text("default: {n_timesteps: 10, vec_env_wrapper: x.Y}\n")
    with pytest.raises(ConfigError, match="vec_env_wrapper"):
        load_hyperparams("sac", POS, tmp_path)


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


class _Ramp7:
    """A stand-in model on the 7 reference entries: servo residual = 1.2 * reference velocity."""

    def predict(self, obs, deterministic=True):
        assert np.shape(obs) == (7,)
        return np.array([1.2 * obs[1], 0.3], np.float32), None


def test_observation_subset_is_replayed_by_agent_policy():
    """The agent sees the named entries only, the baseline all of them; AgentPolicy selects the
    same entries and reproduces the wrapped episode."""
    from agents.residual import ObservationSubset

    keys = ["reference_position", "reference_velocity", "reference_acceleration",
            "reference_velocity_preview_10ms", "reference_velocity_preview_25ms",
            "reference_velocity_preview_50ms", "reference_velocity_preview_100ms"]
    env = ObservationSubset(ResidualWrapper(gym.make(POS, trajectory="ramp"), "conservative", [1.0, 0.0], 10), keys)
    model = _Ramp7()
    obs, _ = env.reset(seed=0)
    done, info = False, {}
    while not done:
        obs, _, term, trunc, info = env.step(model.predict(obs)[0])
        done = term or trunc
    policy = AgentPolicy(model, 10, "conservative", [1.0, 0.0], "positive", observation_keys=keys)
    replayed = evaluate(policy, POS, {"trajectory": "ramp"}).episodes[0].metrics
    for key, value in replayed.items():
        assert info["episode_metrics"][key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    with pytest.raises(ValueError, match="unknown observation entries"):
        ObservationSubset(gym.make(POS), ["reference_velocity", "speed"])


def test_resolve_config_reads_the_zoo_entry_and_the_command_line():
    from agents.training import resolve_config

    config = resolve_config("ppo", NEG, {"trajectory": "ramp", "action_repeat": 4})
    assert (config.residual, config.residual_scale, config.action_repeat) == ("conservative", [1.0, 0.0], 4)
    assert "action_repeat" not in config.env_kwargs  # the residual wrapper repeats, the env runs at 1 ms
    assert config.env_kwargs["trajectory"] == "ramp" and config.env_kwargs["randomize"] is True
    assert config.hyperparams["gamma"] == 0.9 and "env_wrapper" not in config.hyperparams
    # reaches the constructor
    assert config.hyperparams["policy_kwargs"] == "dict(net_arch=[64, 64], log_std_init=-2.0)"
    assert config.eval_freq == config.n_timesteps // 8  # project.yaml n_evaluations
    plain_sac = resolve_config("sac", NEG, {"trajectory": "ramp"}, n_timesteps=10)  # the default: plain SAC
    assert (plain_sac.residual, plain_sac.observation_keys, plain_sac.action_repeat) == (None, None, 10)
    assert plain_sac.env_kwargs["action_repeat"] == 10 and plain_sac.env_kwargs["trajectory"] == "ramp"
    assert plain_sac.hyperparams["policy_kwargs"] == "dict(net_arch=[64, 64])" and plain_sac.n_timesteps == 10
    plain_rl = resolve_config("ppo", NEG, residual="none", n_timesteps=10)
    assert (plain_rl.residual, plain_rl.observation_keys, plain_rl.action_repeat) == (None, None, 10)
    assert plain_rl.env_kwargs["action_repeat"] == 10 and plain_rl.n_timesteps == 10
    td3 = resolve_config("td3", NEG, residual="high_performance", residual_scale=[0.5])
    assert (td3.residual, td3.residual_scale, td3.action_noise) == ("high_performance", 0.5, {"type": "normal", "std": 0.2})
    with pytest.raises(ConfigError, match="residual_scale"):
        resolve_config("ppo", NEG, residual_scale=[-1.0])
    with pytest.raises(ConfigError, match="residual_scale needs a residual baseline"):
        resolve_config("sac", NEG, residual_scale=[0.5])  # plain SAC: a scale would be ignored


@pytest.mark.parametrize("env_kwargs,expected", [
    ({}, ["positive/quintic_0.9x/nominal", "positive/ramp_0.9x/nominal", "positive/fast_1.04x/nominal"]),
    ({"sensor_noise": True}, ["positive/quintic_0.9x/sensor_noise", "positive/ramp_0.9x/sensor_noise",
                              "positive/fast_1.04x/both"]),
    ({"sensor_noise": True, "randomize": True}, ["positive/quintic_0.9x/both", "positive/ramp_0.9x/both",
                                                 "positive/fast_1.04x/both"]),
])
def test_validation_sample_follows_the_run_conditions(env_kwargs, expected):
    """The periodic evaluation runs validation-suite cases (validation seeds) of the run's id under
    its conditions, never test cases."""
    from agents.training import resolve_config, validation_sample
    from svdp_gym import protocol as bm

    config = dataclasses.replace(resolve_config("sac", POS), env_kwargs=env_kwargs)
    sample = validation_sample(config)
    assert sample.name == "validation" and [c.name for c in sample.cases] == expected
    assert all(s in bm.VALIDATION_SEEDS for c in sample.cases for s in c.seeds)
    with pytest.raises(ConfigError, match="validation.trajectories"):
        validation_sample(dataclasses.replace(config, validation={"trajectories": ["fast_limit"], "seeds": 1}))


@pytest.mark.slow
@pytest.mark.compat
def test_periodic_evaluation_logs_the_validation_sample_and_keeps_the_best_model(tmp_path):
    """Each evaluation appends a CSV row, records eval/* in the SB3 logger (here TensorBoard too);
    best_model.zip only when the pressure limit is kept no worse than the reference."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from agents.training import PeriodicEvaluation, build_model, make_logger, make_training_env, resolve_config
    from stable_baselines3.common.vec_env import DummyVecEnv

    # the residual job (ppo.yaml): an untrained actor sits on the conservative set
    config = resolve_config("ppo", NEG, {"sensor_noise": False, "randomize": False}, n_timesteps=10)
    config = dataclasses.replace(config, validation={"trajectories": ["quintic_0.9x"], "seeds": 1})
    model = build_model(config, DummyVecEnv([lambda: make_training_env(config, 0)]))
    for name, limit in (("strict", (-1.0, -1.0)), ("loose", (math.inf, math.inf))):
        (tmp_path / name).mkdir()
        model.set_logger(make_logger(tmp_path / name, tmp_path / "tb", name))
        callback = PeriodicEvaluation(config, tmp_path / name, limit)
        callback.init_callback(model)
        m = callback.run()
        model.logger.close()
    rows = list(csv.DictReader(open(tmp_path / "loose" / "evaluations.csv")))
    assert len(rows) == 1 and float(rows[0]["rms_velocity_error_geomean_mm_s"]) == pytest.approx(
        m["rms_velocity_error_geomean_mm_s"])
    # an untrained actor on the conservative set: the ratio is the sample's figure against conservative
    assert float(rows[0]["rms_velocity_error_mm_s:negative/quintic_0.9x/nominal"]) == pytest.approx(
        m["rms_velocity_error_ratio"] * 4.48, rel=0.02)  # conservative: 4.48 mm/s (tests/test_training_speed.py's
    # reference_episodes on this case)
    assert m["time_above_limit_s"] > 0  # the negative stroke exceeds 25 bar with the conservative set underneath
    assert (tmp_path / "loose" / "best_model.zip").is_file() and rows[0]["best"] == "1"
    assert not (tmp_path / "strict" / "best_model.zip").exists()
    events = EventAccumulator(str(tmp_path / "tb" / "loose"))
    events.Reload()
    assert {"eval/rms_velocity_error_ratio", "eval/rms_velocity_error_geomean_mm_s"} <= set(events.Tags()["scalars"])


def _report(values: dict[str, list[float]]) -> dict:
    from svdp_gym import protocol as bm
    from svdp_gym.task import references as ref

    traj = ref.stroke(0.30, 0.38, 0.1, blend_time_s=0.3, initial_rest_s=0.1, final_dwell_s=0.2)
    cases = tuple(bm.Case(f"positive/t{i}/both", POS, traj, "both", (2_000_000, 2_000_001)) for i in range(2))
    suite = bm.Suite("test", "test", cases)
    named = [(name, name) for name in values]
    results = {}
    for p, name in enumerate(values):
        for c in range(2):
            for k, s in enumerate(cases[c].seeds):
                v = values[name][2 * c + k]
                results[(p, c, s)] = {**{key: 0.0 for key in bm.METRICS}, "rms_velocity_error_mm_s": v}
    return bm.build_report(suite, named, results, n_resamples=200)


def test_verdict_names_ratios_wins_and_copies():
    from agents.training import verdict

    report = _report({"conservative": [10, 12, 8, 8], "high_performance": [2, 2, 20, 20], "agent": [5, 6, 4, 4]})
    line, figures = verdict(report, "agent", "2 positive cases")
    assert figures["vs"]["conservative"]["ratio"]["mean"] == pytest.approx(0.5)
    assert figures["vs"]["high_performance"]["ratio"]["mean"] == pytest.approx(math.sqrt(2.75 * 0.2))
    assert figures["vs"]["conservative"]["cases_better"] == 2 and "differ from every baseline" in line
    assert line.startswith("agent vs conservative 0.50")
    copy = _report({"conservative": [10, 12, 8, 8], "agent": [10, 12, 8, 8]})
    assert "IDENTICAL to conservative" in verdict(copy, "agent", "x")[0]


def test_command_line_keeps_its_options():
    from svdp_app.cli import parser

    options = {s for action in parser()._actions for s in action.option_strings}
    assert options >= {
        "-h", "--help", "--algo", "--env", "--env-kwargs", "--timesteps", "--seed", "--n-envs", "--residual",
        "--residual-scale", "--eval-freq", "--checkpoint-freq", "--out", "--evaluate", "--compare", "--agent",
        "--no-shipped", "--directions", "--trajectories", "--plot-dir", "--plot-prefix", "--episodes",
        "--eval-seed", "--no-compare", "--no-progress-bar", "--threads", "--benchmark", "--suite", "--seeds",
        "--workers", "--tensorboard", "--suite-episodes", "--suite-cases"}
    assert parser().parse_args([]).directions == ["positive", "negative", "full"]
    assert parser().parse_args([]).algo == "sac"


def _run(*args, timeout=1200):
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.slow
def test_short_training_run_writes_everything_and_reports(tmp_path):
    """A real (short) run of the default configuration: the run files, two validation-sample
    evaluations in the CSV and TensorBoard, the test report on one case, --evaluate reproducing
    the final evaluation."""
    out = tmp_path / "run"
    proc = _run("--timesteps", "1024", "--seed", "3", "--out", str(out), "--no-progress-bar", "--checkpoint-freq", "512",
                "--eval-freq", "512", "--tensorboard", str(tmp_path / "tb"),
                "--suite-cases", "positive/thesis_quintic/nominal")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("config.yaml", "command.txt", "seed.txt", "progress.csv", "evaluations.csv", "model.zip",
                 "model.json", "evaluation.json", "benchmark.json", "benchmark.md", "benchmark.png"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert (out / "seed.txt").read_text().strip() == "3"
    assert "--timesteps 1024" in (out / "command.txt").read_text()
    rows = list(csv.DictReader(open(out / "evaluations.csv")))
    assert [int(r["timesteps"]) for r in rows] == [512, 1024] and float(rows[-1]["rms_velocity_error_ratio"]) > 0
    assert list((tmp_path / "tb" / "run").glob("events.out.tfevents.*"))
    meta = json.loads((out / "model.json").read_text())
    assert (meta["residual"], meta["action_repeat"], meta["algo"]) == (None, 10, "sac")  # plain SAC, 10 ms
    assert meta["observation_keys"] is None  # the whole observation
    policy, _ = load_agent(out / "model.zip")
    assert policy.baseline is None and policy.action_repeat == 10
    report = json.loads((out / "benchmark.json").read_text())
    assert report["suite"] == "test" and list(report["cases"]) == ["positive/thesis_quintic/nominal"]
    assert set(report["policies"]) == {"conservative", "high_performance", "agent"}
    assert report["verdict"]["line"] in proc.stdout and "agent vs conservative" in report["verdict"]["line"]
    assert "target 1 (rms velocity error below the better thesis set in every case):" in proc.stdout  # issue 19
    # --evaluate needs the path only and reproduces the run's own final evaluation
    proc = _run("--evaluate", str(out / "model.zip"), "--out", str(tmp_path / "ev"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = json.loads((tmp_path / "ev" / "evaluation.json").read_text())["mean"]
    first = json.loads((out / "evaluation.json").read_text())["mean"]
    assert again["rms_velocity_error_mm_s"] == pytest.approx(first["rms_velocity_error_mm_s"], rel=1e-6)


@pytest.mark.slow
def test_benchmark_command_writes_the_suite_report(tmp_path):
    """--benchmark on one validation case: the high-performance set tracks the 0.9x quintic stroke
    at 0.91 mm/s against the conservative set's 13.11 (measured with svdp_app.training_speed.measure.
    suite_ratio on the same case, see tests/test_training_speed.py): ratio 0.070, bound +-0.005."""
    import train

    out = tmp_path / "b"
    assert train.main(["--benchmark", "high_performance", "--suite", "validation", "--suite-episodes", "1", "--suite-cases",
                       "positive/quintic_0.9x/nominal", "--out", str(out), "--workers", "1",
                       "--no-progress-bar"]) == 0
    report = json.loads((out / "benchmark.json").read_text())
    assert report["suite"] == "validation" and set(report["policies"]) == {"conservative", "high_performance"}
    ratio = report["policies"]["high_performance"]["aggregate"]["rms_velocity_error_ratio_geomean"]["mean"]
    assert ratio == pytest.approx(0.914 / 13.106, abs=0.005)
    assert (out / "benchmark.md").is_file() and (out / "benchmark.png").is_file()


@pytest.mark.slow
def test_compare_is_the_suite_report_of_baselines_and_shipped_agents(tmp_path):
    import train

    out = tmp_path / "c"
    assert train.main(["--compare", "--suite-cases", "*/thesis_quintic/nominal", "--directions", "positive",
                       "--out", str(out), "--workers", "1", "--no-progress-bar"]) == 0
    report = json.loads((out / "benchmark.json").read_text())
    positive_agents = {p.stem for p in shipped_agents() if "Positive" in p.stem}
    assert set(report["policies"]) >= {"conservative", "high_performance", "blended"} | positive_agents
    assert report["policies"]["blended"]["cases"]["positive/thesis_quintic/nominal"]["metrics"] is None  # n/a
    assert list(report["cases"]) == ["positive/thesis_quintic/nominal"]


@pytest.mark.slow
@pytest.mark.compat
def test_rl_zoo_trains_from_the_projects_conf_file(tmp_path):
    """rl-baselines3-zoo reads agents/hyperparams/sac.yaml as it is (the env kwargs of the
    default job: training distribution, 10 ms action repeat, reward scale) and trains 600 agent steps."""
    pytest.importorskip("rl_zoo3")
    proc = subprocess.run([sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", POS, "--conf-file",
                           "agents/hyperparams/sac.yaml", "--gym-packages", "svdp_gym", "-n", "600", "--eval-freq",
                           "-1", "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run_dir = tmp_path / "sac" / "svdp_gym-SvDP-Positive-v0_1"
    assert (run_dir / "svdp_gym-SvDP-Positive-v0.zip").is_file()
    from stable_baselines3 import SAC

    model = SAC.load(run_dir / "svdp_gym-SvDP-Positive-v0.zip", device="cpu")
    assert model.observation_space.shape == (16,) and model.num_timesteps == 600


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
    # rel 1e-4, not 1e-6: the figure was recorded on another CPU, and numba and torch compile for
    # the host (FMA contraction, SIMD widths); on an AMD EPYC the same commit gives 3.6e-6 off
    assert result["rms_velocity_error_mm_s"] == pytest.approx(recorded["rms_velocity_error_mm_s"], rel=1e-4)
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
    (["--benchmark", "no_such_policy"], "neither a baseline"),
    (["--benchmark", "conservative", "--seeds", "3"], "are --suite-episodes N"),
    (["--compare", "--seeds", "0,1"], "are --suite-episodes N"),
    (["--benchmark", "conservative", "--suite-episodes", "0"], "--suite-episodes must be an integer >= 1, got 0"),
    (["--benchmark", "conservative", "--suite-cases", "nowhere/*"], "no test-suite case matches"),
    (["--benchmark", "conservative", "--compare"], "exclusive"),
    (["--compare", "--env-kwargs", "sensor_noise=true"], "suite's own conditions"),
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
def test_default_job_beats_the_conservative_baseline_on_the_test_suite(tmp_path):
    """``python train.py`` (the main job) beats the conservative set on its test report and differs
    from every baseline. Its wall time is measured with /usr/bin/time (docs/agents.md), not here."""
    proc = _run("--out", str(tmp_path / "main"), "--no-progress-bar", timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    verdict = json.loads((tmp_path / "main" / "benchmark.json").read_text())["verdict"]
    assert verdict["vs"]["conservative"]["ratio"]["ci95"][1] < 1.0
    assert not any(f["identical"] for f in verdict["vs"].values())
    assert "agent vs conservative" in proc.stdout


def test_the_resolver_string_names_the_one_resolver():
    """Every suite run passes agents.resolver.RESOLVER; it must load the resolver defined beside it."""
    from agents.resolver import RESOLVER, resolve_policy
    from svdp_gym import protocol as bm

    assert bm.load_resolver(RESOLVER) is resolve_policy
