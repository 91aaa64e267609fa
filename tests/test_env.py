"""Tests of the SvDP Gymnasium environment (svdp_gym.env.SvdpEnv)."""
from __future__ import annotations

import copy
import doctest
import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym
import svdp_gym.constants
import svdp_gym.env as env_module
from svdp_gym import plant as pl
from svdp_gym.task.observation import INDEX, SCALES
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.task.reward import RewardConfig, step_reward
from svdp_gym.task.trajectories import make_trajectory, quintic

IDS = list(svdp_gym.ENV_IDS)
POSITIVE, NEGATIVE, FULL = IDS
HARD_KWARGS = dict(trajectory="ramp", sensor_noise=True, randomize=True, action_repeat=5)

STEP_INFO_KEYS = ("piston_position_m", "piston_velocity_m_s", "reference_position_m", "reference_velocity_m_s",
                  "p_piston_bar", "p_rod_bar", "servo_speed_rpm", "valve_spool", "cost", "cost_max",
                  "reward_tracking", "reward_position", "reward_energy", "reward_action_rate", "reward_pressure",
                  "throttled_power_w", "action_clipped", "clipped_actions_total")
METRIC_KEYS = ("rms_velocity_error_mm_s", "max_velocity_error_mm_s", "rms_position_error_mm",
               "max_position_error_mm", "time_above_limit_s", "max_limit_excess_bar",
               "hydraulic_energy_j", "valve_throttled_energy_j")

# Warnings the env checkers may emit that are accepted: (category name, message regex).
# Empty: with gymnasium 1.x and stable-baselines3 2.x neither checker warns about this env
# (float32 Box spaces with finite bounds, symmetric [-1, 1] actions, plain-float infos,
# deterministic seeding, rgb_array rendering). Add an entry here only with the reason next to it.
WARNING_WHITELIST: tuple[tuple[str, str], ...] = ()

_P = SvdpParameters()
FF_GAIN = _P.piston_area_m2 / (_P.displacement_piston_m3_rev / (2.0 * math.pi)) / _P.servo_speed_limit_rad_s
"""action[0] per m/s of reference velocity: ideal piston-pump flow A_p v at 100 % efficiency."""


def feed_forward(obs: np.ndarray, gain: float = 1.0, kp: float = 0.0, valve: float = -1.0) -> np.ndarray:
    """A reference-following policy: servo feed-forward of the reference velocity (times
    ``gain``) plus ``kp`` per metre of position error, valve at ``valve``."""
    v_ref = float(obs[INDEX["reference_velocity"]]) * SCALES[INDEX["reference_velocity"]]
    e_x = float(obs[INDEX["position_error"]]) * SCALES[INDEX["position_error"]]
    return np.array([gain * FF_GAIN * v_ref + kp * e_x, valve], dtype=np.float32)


def rollout(env, policy, seed=0, max_steps=None):
    """(observations incl. the reset one, rewards, infos incl. the reset one, terminated, truncated)."""
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated) and (max_steps is None or steps < max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        steps += 1
    return np.array(observations), np.array(rewards), infos, terminated, truncated


def velocity_errors(infos):
    return np.array([i["reference_velocity_m_s"] - i["piston_velocity_m_s"] for i in infos[1:]])


@pytest.fixture(scope="module")
def ff_positive():
    """Feed-forward rollouts on the Positive id with several gains (cost stays 0 there)."""
    out = {}
    for gain in (0.8, 0.9, 1.0, 1.05, 1.15):
        env = gym.make(POSITIVE)
        out[gain] = rollout(env, lambda o, g=gain: feed_forward(o, g))
    return out


# ----------------------------------------------------------------------------- registration, kwargs


def test_ids_registered_on_import():
    for env_id in IDS:
        assert env_id in gym.registry
        env = gym.make(env_id)
        assert env.unwrapped.direction == svdp_gym.ENV_IDS[env_id]
        obs, _ = env.reset(seed=0)
        assert obs.shape == (16,)


def test_kwargs_are_forwarded():
    env = gym.make(NEGATIVE, trajectory="ramp", start="650mm", sensor_noise=True, randomize=True,
                   action_repeat=3).unwrapped
    assert env.trajectory.name == "negative_ramp"
    assert env.sensor_config.position_noise_std_m > 0 and env.randomization is not None
    assert env.action_repeat == 3
    full = gym.make(FULL, start="650mm").unwrapped
    assert full.trajectory.position_m[0] == pytest.approx(0.650)
    with pytest.raises(ValueError):
        gym.make(POSITIVE, start="650mm")
    with pytest.raises(ValueError):
        gym.make(POSITIVE, action_repeat=0)
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \['rgb_array', 'human'\]"):
        env_module.SvdpEnv(render_mode="ansi")
    with pytest.raises(TypeError):
        gym.make(POSITIVE, sensor_noise="yes")


def test_user_trajectories():
    t = np.arange(0.0, 1.0001, 0.01)
    x = 0.3 + 0.05 * t
    for spec in ({"time_s": t, "position_m": x},
                 (lambda tk: (0.3 + 0.05 * tk, 0.05, 0.0), 1.0),
                 make_trajectory({"time_s": t, "position_m": x}, 0)):
        env = gym.make(FULL, trajectory=spec)
        _, rewards, infos, terminated, truncated = rollout(env, feed_forward)
        assert truncated and not terminated
        assert len(rewards) == len(env.unwrapped.trajectory) == 1001
        assert infos[0]["reference_position_m"] == pytest.approx(0.3)
    env = gym.make(POSITIVE, trajectory=quintic(1))
    assert env.unwrapped.trajectory == quintic(1)


# ----------------------------------------------------------------------------- actions


def test_action_space():
    env = gym.make(POSITIVE)
    space = env.action_space
    assert isinstance(space, gym.spaces.Box) and space.shape == (2,) and space.dtype == np.float32
    assert np.all(space.low == -1.0) and np.all(space.high == 1.0)


def test_out_of_range_actions_are_clipped_and_counted():
    a = gym.make(NEGATIVE).unwrapped
    b = gym.make(NEGATIVE).unwrapped
    a.reset(seed=1)
    b.reset(seed=1)
    total = 0
    for action, n_clipped in (([2.0, -3.0], 2), ([0.5, 1.5], 1), ([-0.5, 0.2], 0), ([-7.0, 0.0], 1)):
        obs_a, r_a, _, _, info_a = a.step(np.array(action, dtype=np.float32))
        obs_b, r_b, _, _, info_b = b.step(np.clip(np.array(action, dtype=np.float32), -1.0, 1.0))
        total += n_clipped
        assert info_a["action_clipped"] == n_clipped and info_b["action_clipped"] == 0
        assert info_a["clipped_actions_total"] == total
        np.testing.assert_array_equal(obs_a, obs_b)
        assert r_a == r_b
    assert obs_a[14] == -1.0  # the previous-action entry holds the clipped action


def test_action_scales_by_the_episode_servo_limit():
    """action[0] = 1 commands the params' servo limit, not the observation's nominal scale."""
    import dataclasses
    limit = 0.6 * SvdpParameters().servo_speed_limit_rad_s
    env = gym.make(POSITIVE, params=dataclasses.replace(SvdpParameters(), servo_speed_limit_rad_s=limit)).unwrapped
    env.reset(seed=0)
    assert env.servo_speed_limit_rad_s == limit
    for _ in range(300):  # the servo (100 Hz, zeta 0.35) settles on its reference
        _, _, _, _, info = env.step(np.array([1.0, -1.0], dtype=np.float32))
    assert info["servo_speed_rpm"] == pytest.approx(limit * 60.0 / (2.0 * math.pi), rel=1e-3)


@pytest.mark.parametrize("bad", [
    [np.nan, 0.0], [0.0, np.inf], [-np.inf, 0.0], np.array([np.nan, 0.0], dtype=np.float32),
    [0.0, 0.0, 0.0], [[0.0, 0.0]], np.zeros((1, 2), dtype=np.float32), 0.5, [], None, "ab", [0.0, "x"],
    [1j, 0.0], {"a": 1},
])
def test_invalid_actions_raise_and_do_not_advance(bad):
    env = gym.make(NEGATIVE, sensor_noise=True, randomize=True).unwrapped
    reference = gym.make(NEGATIVE, sensor_noise=True, randomize=True).unwrapped
    env.reset(seed=3)
    reference.reset(seed=3)
    action = np.array([-0.4, 0.1], dtype=np.float32)
    env.step(action)
    reference.step(action)
    state, k, energy = env.plant.state.copy(), env._k, env.plant.energy_j.copy()
    rng_state = copy.deepcopy(env.np_random.bit_generator.state)
    with pytest.raises(ValueError):
        env.step(bad)
    np.testing.assert_array_equal(env.plant.state, state)
    np.testing.assert_array_equal(env.plant.energy_j, energy)
    assert env._k == k
    assert env.np_random.bit_generator.state == rng_state
    # and the next valid step is the one an untouched env takes
    obs, reward, _, _, info = env.step(action)
    obs_ref, reward_ref, _, _, info_ref = reference.step(action)
    np.testing.assert_array_equal(obs, obs_ref)
    assert reward == reward_ref and info == info_ref


def test_step_before_reset_and_after_end_raises():
    env = gym.make(POSITIVE).unwrapped
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2, dtype=np.float32))
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, _ = env.step(np.array([-1.0, -1.0], dtype=np.float32))
        if terminated or truncated:
            break
    with pytest.raises(RuntimeError):
        env.step(np.zeros(2, dtype=np.float32))


# ----------------------------------------------------------------------------- observations


def _bang_bang(rng):
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.float32)
    state = {"a": corners[0], "n": 0}

    def policy(obs):
        if state["n"] == 0:
            state["a"], state["n"] = corners[rng.integers(4)], int(rng.integers(1, 400))
        state["n"] -= 1
        return state["a"]
    return policy


@pytest.mark.parametrize("env_id", IDS)
def test_observations_lie_in_the_space(env_id):
    rng = np.random.default_rng(11)
    policies = [
        lambda o: rng.uniform(-1.0, 1.0, 2).astype(np.float32),          # random
        lambda o: rng.uniform(-3.0, 3.0, 2).astype(np.float32),          # random, out of range
        lambda o: np.array([1.0, -1.0], dtype=np.float32),               # extreme: full speed into the stop
        lambda o: np.array([-1.0, -1.0], dtype=np.float32),
        lambda o: np.array([-1.0, 1.0], dtype=np.float32),               # full speed, valve open
        _bang_bang(rng),                                                 # switching extremes
        lambda o: feed_forward(o, 1.0, 5.0, valve=-1.0),                 # tracking
    ]
    for kwargs in ({}, dict(sensor_noise=True, randomize=True)):
        env = gym.make(env_id, **kwargs)
        space = env.observation_space
        assert space.dtype == np.float32 and space.shape == (16,) and np.all(np.isfinite(space.low))
        for seed, policy in enumerate(policies):
            observations, rewards, infos, _, _ = rollout(env, policy, seed=seed, max_steps=3000)
            assert observations.dtype == np.float32
            for obs in observations:
                assert space.contains(obs), obs
            # the max entries stay well inside the bounds: they are physical signals over scales
            assert np.abs(observations).max() < 90.0


def test_ideal_sensor_gives_true_velocity_and_noise_about_5_8_mm_s():
    inv = 1.0 / SCALES
    obs, _, infos, _, _ = rollout(gym.make(POSITIVE), lambda o: feed_forward(o, 1.0, 5.0))
    for o, info in zip(obs, infos):
        assert o[1] == np.float32(info["piston_velocity_m_s"] * inv[1])
        assert o[0] == np.float32(info["piston_position_m"] * inv[0])
    obs, _, infos, _, _ = rollout(gym.make(POSITIVE, sensor_noise=True), lambda o: feed_forward(o, 1.0, 5.0))
    error = obs[:, 1].astype(np.float64) * SCALES[1] - np.array([i["piston_velocity_m_s"] for i in infos])
    rms = float(np.sqrt(np.mean(error ** 2)))
    assert 4.5e-3 < rms < 7.5e-3, rms
    assert np.mean(error != 0.0) > 0.99


def test_observation_entries_decode_to_info():
    env = gym.make(NEGATIVE)
    obs, _, infos, _, _ = rollout(env, lambda o: feed_forward(o, 1.0, 5.0), max_steps=2000)
    physical = obs.astype(np.float64) * SCALES
    for row, info in zip(physical[::97], infos[::97]):
        assert row[INDEX["p_piston"]] == pytest.approx(info["p_piston_bar"] * 1e5, rel=1e-6)
        assert row[INDEX["p_rod"]] == pytest.approx(info["p_rod_bar"] * 1e5, rel=1e-6)
        assert row[INDEX["reference_position"]] == pytest.approx(info["reference_position_m"], rel=1e-6)
        assert row[INDEX["reference_velocity"]] == pytest.approx(info["reference_velocity_m_s"], abs=1e-7)
        assert row[INDEX["servo_speed"]] * 60 / (2 * math.pi) == pytest.approx(info["servo_speed_rpm"], abs=1e-3)


# ----------------------------------------------------------------------------- rewards


TERMS = env_module.REWARD_TERM_KEYS
TRACKING_ONLY = RewardConfig(tracking_weight=1.0, position_weight=0.0, energy_weight=0.0, action_rate_weight=0.0)


def test_step_reward_terms_match_reward_module():
    config = RewardConfig()
    env = gym.make(NEGATIVE)
    rng = np.random.default_rng(0)
    # feed-forward with the valve mostly shut, now and then flicked open: every term is active
    observations, rewards, infos, _, _ = rollout(
        env, lambda o: feed_forward(o, 1.0, 5.0, valve=float(rng.choice([-1.0] * 19 + [1.0]))), max_steps=4000)
    assert max(i["cost"] for i in infos[1:]) > 0.0  # the limit is exceeded somewhere
    assert max(i["throttled_power_w"] for i in infos[1:]) > 5.0  # measured 10.3 W
    previous = observations[:-1, INDEX["previous_servo_action"]:]
    current = observations[1:, INDEX["previous_servo_action"]:]
    rates = np.abs(current.astype(np.float64) - previous).max(axis=1) / 1e-3
    assert rates.max() > config.action_rate_scale_per_s
    for reward, info, rate in zip(rewards, infos[1:], rates):
        e = info["reference_velocity_m_s"] - info["piston_velocity_m_s"]
        e_x = info["reference_position_m"] - info["piston_position_m"]
        p_min = min(info["p_piston_bar"], info["p_rod_bar"]) * 1e5
        *terms, cost = step_reward(e, p_min, config, e_x, info["throttled_power_w"], rate)
        for key, term in zip(TERMS, terms):
            assert info[key] == pytest.approx(term, abs=1e-9), key
        assert info["cost"] == pytest.approx(cost, abs=1e-9)
        assert reward == pytest.approx(sum(info[key] for key in TERMS), abs=1e-12)


def test_throttling_at_rest_costs_reward():
    """A valve held open at standstill throttles the held load: the energy term sees it."""
    shut, open_ = gym.make(POSITIVE), gym.make(POSITIVE)
    _, _, infos_shut, _, _ = rollout(shut, lambda o: np.array([0.0, -1.0], dtype=np.float32), max_steps=500)
    _, _, infos_open, _, _ = rollout(open_, lambda o: np.array([0.0, 0.0], dtype=np.float32), max_steps=500)
    w = RewardConfig().energy_weight
    assert all(i["reward_energy"] == w for i in infos_shut[1:])
    assert np.mean([i["reward_energy"] for i in infos_open[-100:]]) < w


def test_return_is_monotone_in_rms_velocity_error(ff_positive):
    config = RewardConfig()
    e_scale = config.velocity_error_scale_m_s
    rms, tracking_returns = [], []
    for _, rewards, infos, terminated, truncated in ff_positive.values():
        assert truncated and not terminated
        errors = velocity_errors(infos)  # every period of the episode, from info
        assert np.abs(errors).max() <= e_scale and sum(i["cost"] for i in infos[1:]) == 0.0
        n = len(rewards)
        rms.append(float(np.sqrt(np.mean(errors ** 2))))
        tracking_returns.append(float(sum(i["reward_tracking"] for i in infos[1:])))
        expected = config.tracking_weight * n * (1.0 - rms[-1] ** 2 / e_scale ** 2)
        assert tracking_returns[-1] == pytest.approx(expected, rel=1e-12, abs=1e-9)
    assert len(set(rms)) == len(rms)
    assert list(np.argsort(rms)) == list(np.argsort(tracking_returns)[::-1])


def test_tracking_only_reward_is_the_velocity_rms_identity():
    env = gym.make(POSITIVE, reward=TRACKING_ONLY)
    _, rewards, infos, _, _ = rollout(env, lambda o: feed_forward(o, 0.9))
    errors = velocity_errors(infos)
    e_scale = TRACKING_ONLY.velocity_error_scale_m_s
    assert float(np.sum(rewards)) == pytest.approx(len(rewards) * (1.0 - np.mean(errors ** 2) / e_scale ** 2), rel=1e-12)


def test_step_rewards_lie_in_minus_one_one():
    rng = np.random.default_rng(5)
    for env_id in (NEGATIVE, FULL):
        env = gym.make(env_id)
        for policy in (lambda o: rng.uniform(-1.0, 1.0, 2).astype(np.float32),
                       lambda o: np.array([-1.0, -1.0], dtype=np.float32),
                       lambda o: feed_forward(o, 1.0, 5.0, valve=-1.0)):
            _, rewards, infos, terminated, _ = rollout(env, policy, max_steps=3000)
            base = np.array([sum(i[key] for key in TERMS) for i in infos[1:]])
            assert np.all(base >= -1.0) and np.all(base <= 1.0)
            config = RewardConfig()
            weights = (config.tracking_weight, config.position_weight, config.energy_weight, config.action_rate_weight)
            for info in infos[1:]:
                assert all(0.0 <= info[key] <= w for key, w in zip(TERMS, weights))
                assert -1.0 <= info["reward_pressure"] <= 0.0
            if not terminated:
                np.testing.assert_array_equal(rewards, base)


@pytest.mark.parametrize("action_repeat", [1, 5])
def test_end_stop_terminates_and_never_pays(action_repeat):
    env = gym.make(NEGATIVE, action_repeat=action_repeat)
    periods = env.unwrapped._episode_periods
    _, rewards, infos, terminated, truncated = rollout(env, lambda o: np.array([-1.0, -1.0], dtype=np.float32))
    last = infos[-1]
    assert terminated and not truncated
    assert last["termination_reason"] == "end_stop"
    assert last["piston_position_m"] <= env_module.END_STOP_TOLERANCE_M  # full speed retraction reaches 0 mm
    assert "episode_metrics" in last
    steps = len(rewards)
    assert steps < math.ceil(periods / action_repeat)
    remaining_agent_steps = math.ceil((periods - env.unwrapped._k) / action_repeat)
    assert remaining_agent_steps > 0
    penalty = rewards[-1] - sum(last[key] for key in TERMS)
    assert penalty == pytest.approx(-remaining_agent_steps, abs=1e-9)
    # any non-terminated continuation of the same prefix earns at least -1 per remaining step
    best_without_termination_lower_bound = float(np.sum(rewards[:-1])) + sum(
        last[key] for key in TERMS) - remaining_agent_steps
    assert float(np.sum(rewards)) <= best_without_termination_lower_bound + 1e-9
    if action_repeat == 1:
        assert steps + remaining_agent_steps == periods


def test_non_finite_state_terminates_and_keeps_last_finite_state():
    env = gym.make(NEGATIVE).unwrapped
    env.reset(seed=0)
    action = np.array([-0.3, 0.0], dtype=np.float32)
    obs_before = None
    for _ in range(50):
        obs_before, *_ = env.step(action)
    state = env.plant.state.copy()
    plant = env.plant

    def diverge(servo, spool, rod):
        plant.state[:] = np.nan
        plant.energy_j[:] = np.nan
        return False
    plant.advance_period = diverge
    obs, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and info["termination_reason"] == "non_finite_state"
    np.testing.assert_array_equal(env.plant.state, state)
    assert np.all(np.isfinite(env.plant.energy_j)) and np.all(np.isfinite(obs))
    np.testing.assert_array_equal(obs[:14], obs_before[:14])
    assert reward == pytest.approx(-(env._episode_periods - 50))
    assert all(math.isfinite(v) for v in info["episode_metrics"].values())


# ----------------------------------------------------------------------------- info, episode end


def _plain(value):
    """A Python number that is also a numpy scalar (TorchRL's info reader needs the dtype), or a str."""
    return type(value) in (np.float64, np.int64) or type(value) is str


def test_info_keys_and_plain_python_types():
    for env_id, kwargs in ((NEGATIVE, {}), (FULL, HARD_KWARGS)):
        env = gym.make(env_id, **kwargs)
        _, _, infos, terminated, truncated = rollout(env, lambda o: feed_forward(o, 1.0, 5.0), max_steps=None)
        assert truncated and not terminated
        assert type(infos[0]["remaining_periods"]) is np.int64
        assert set(infos[0]) == set(infos[1]), "reset and step infos hold the same keys (TorchRL's batched envs)"
        assert set(STEP_INFO_KEYS) <= set(infos[0]), "the reset info holds every per-step key"
        for info in infos[1:]:
            for key in STEP_INFO_KEYS:
                assert key in info, key
            for key, value in info.items():
                if key != "episode_metrics":
                    assert _plain(value), (key, type(value))
        metrics = infos[-1]["episode_metrics"]
        assert all("episode_metrics" not in i for i in infos[:-1])
        for key in METRIC_KEYS:
            assert key in metrics
        assert all(type(v) is float for v in metrics.values()), {k: type(v) for k, v in metrics.items()}
        assert all(_plain(v) for v in infos[0].values())


def test_cost_is_the_limit_excess_in_bar():
    env = gym.make(NEGATIVE)
    _, _, infos, _, _ = rollout(env, lambda o: feed_forward(o, 1.0, 5.0, valve=-1.0))
    costs = np.array([i["cost"] for i in infos[1:]])
    excess = np.array([max(min(i["p_piston_bar"], i["p_rod_bar"]) - 25.0, 0.0) for i in infos[1:]])
    np.testing.assert_allclose(costs, excess, atol=1e-9)
    assert costs.max() > 1.0  # the negative stroke with the valve closed breaks the limit


@pytest.mark.parametrize("env_id", [POSITIVE, NEGATIVE])
def test_truncated_at_trajectory_end_and_metrics_over_window(env_id):
    env = gym.make(env_id)
    _, rewards, infos, terminated, truncated = rollout(env, lambda o: feed_forward(o, 1.0, 5.0, valve=-0.8))
    traj = env.unwrapped.trajectory
    start, stop = traj.evaluation_window
    assert truncated and not terminated and len(rewards) == stop
    metrics = infos[-1]["episode_metrics"]
    window = infos[start:stop]  # infos[k] is the state after k periods
    e_v = np.array([i["reference_velocity_m_s"] - i["piston_velocity_m_s"] for i in window])
    e_x = np.array([i["reference_position_m"] - i["piston_position_m"] for i in window])
    cost = np.array([i["cost"] for i in window])
    assert metrics["rms_velocity_error_mm_s"] == pytest.approx(1e3 * np.sqrt(np.mean(e_v ** 2)), rel=1e-9)
    assert metrics["max_velocity_error_mm_s"] == pytest.approx(1e3 * np.abs(e_v).max(), rel=1e-9)
    assert metrics["rms_position_error_mm"] == pytest.approx(1e3 * np.sqrt(np.mean(e_x ** 2)), rel=1e-6)
    assert metrics["max_position_error_mm"] == pytest.approx(1e3 * np.abs(e_x).max(), rel=1e-6)
    assert metrics["time_above_limit_s"] == pytest.approx(1e-3 * np.count_nonzero(cost > 0))
    assert metrics["max_limit_excess_bar"] == pytest.approx(cost.max(), abs=1e-9)
    assert metrics["window_duration_s"] == pytest.approx(1e-3 * (stop - start))
    assert metrics["hydraulic_energy_j"] > 100.0 and metrics["valve_throttled_energy_j"] >= 0.0


def test_full_id_runs_both_strokes():
    env = gym.make(FULL)
    _, rewards, infos, _, truncated = rollout(env, lambda o: feed_forward(o, 1.0, 5.0))
    assert truncated and len(rewards) == len(env.unwrapped.trajectory)
    positions = np.array([i["piston_position_m"] for i in infos])
    assert positions.max() > 0.64 and positions[-1] < 0.11


# ----------------------------------------------------------------------------- action repeat


def test_action_repeat_steps_and_mean_reward():
    def constant_policy(o):
        return np.array([0.3, 0.0], dtype=np.float32)  # from the initial previous action (0, 0): servo changes
    one = gym.make(POSITIVE)
    five = gym.make(POSITIVE, action_repeat=5)
    _, r1, i1, _, tr1 = rollout(one, feed_forward)
    _, r5, i5, _, tr5 = rollout(five, feed_forward)
    assert tr1 and tr5
    assert len(r5) == math.ceil(len(r1) / 5)
    assert abs(np.sum(r5) * 5 - np.sum(r1)) / np.sum(r1) < 0.01  # same task, ~same mean reward
    # with the same actions held, the k=5 reward is the mean of the five 1 ms rewards
    _, r1, i1, _, _ = rollout(one, constant_policy, max_steps=500)
    _, r5, i5, _, _ = rollout(five, constant_policy, max_steps=100)
    np.testing.assert_allclose(r5[1:], r1[5:].reshape(99, 5).mean(axis=1), rtol=0, atol=1e-12)
    # the first step's action change is a rate over the agent step: 0.3 in 5 ms vs in 1 ms
    config = RewardConfig()
    rate_term = [config.action_rate_weight * (1.0 - min((float(np.float32(0.3)) / (k * 1e-3) / config.action_rate_scale_per_s) ** 2, 1.0))
                 for k in (5, 1)]
    assert i5[1]["reward_action_rate"] == pytest.approx(rate_term[0], abs=1e-9)
    assert i1[1]["reward_action_rate"] == pytest.approx(rate_term[1], abs=1e-9)
    assert i5[-1]["piston_position_m"] == i1[-1]["piston_position_m"]
    assert i5[-1]["cost_max"] == max(i["cost"] for i in i1[-5:])
    assert i5[-1]["cost"] == pytest.approx(np.mean([i["cost"] for i in i1[-5:]]), abs=1e-12)


# ----------------------------------------------------------------------------- checkers


def _check_without_warnings(env):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    unexpected = [w for w in caught if not any(
        w.category.__name__ == cat and re.search(pattern, str(w.message)) for cat, pattern in WARNING_WHITELIST)]
    assert not unexpected, [f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in unexpected]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("kwargs", [{}, HARD_KWARGS], ids=["default", "ramp-noise-random-repeat5"])
def test_env_checkers_pass_without_warnings(env_id, kwargs):
    pytest.importorskip("stable_baselines3")
    _check_without_warnings(gym.make(env_id, **kwargs))


# ----------------------------------------------------------------------------- seeding


def _random_policy(seed):
    rng = np.random.default_rng(seed)
    return lambda o: rng.uniform(-1.0, 1.0, 2).astype(np.float32)


def _episodes(env, seed, n_episodes=3, max_steps=300):
    """First episode reset with seed, the following ones unseeded."""
    out = []
    policy = _random_policy(99)
    for e in range(n_episodes):
        obs, info = env.reset(seed=seed if e == 0 else None)
        obs_list, rewards = [obs], []
        for _ in range(max_steps):
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            obs_list.append(obs)
            rewards.append(reward)
            if terminated or truncated:
                break
        out.append((np.array(obs_list), np.array(rewards), info))
    return out


def _same(a, b):
    return all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) and x[2] == y[2] for x, y in zip(a, b))


@pytest.mark.parametrize("kwargs", [dict(sensor_noise=True), dict(randomize=True), HARD_KWARGS])
def test_seeding_is_deterministic_and_seeds_matter(kwargs):
    env = gym.make(NEGATIVE, **kwargs)
    first = _episodes(env, seed=7)
    np.random.seed(123)  # global numpy state must not matter
    again = _episodes(env, seed=7)
    assert _same(first, again)
    other_env = gym.make(NEGATIVE, **kwargs)
    global_state = np.random.get_state()[1].copy()
    assert _same(first, _episodes(other_env, seed=7))
    np.testing.assert_array_equal(np.random.get_state()[1], global_state)  # the global RNG is not used
    different = _episodes(env, seed=8)
    assert not np.array_equal(first[0][0], different[0][0])
    # the unseeded resets continue the seeded stream: their episodes differ from the first one
    assert not np.array_equal(first[0][0], first[1][0])


def test_without_noise_or_randomisation_the_seed_does_not_matter():
    env = gym.make(NEGATIVE)
    assert _same(_episodes(env, seed=1, n_episodes=1), _episodes(env, seed=2, n_episodes=1))


def test_randomize_changes_params_across_resets():
    env = gym.make(POSITIVE, randomize=True)
    params = []
    for seed in (0, None, None, None):
        env.reset(seed=seed)
        params.append(env.unwrapped.params)
    assert len({p.servo_natural_frequency_rad_s for p in params}) == 4
    assert len({p.equivalent_mass_scale for p in params}) == 4
    env.reset(seed=0)
    assert env.unwrapped.params == params[0]
    plain = gym.make(POSITIVE).unwrapped
    plain.reset(seed=0)
    first = plain.params
    plain.reset(seed=1)
    assert first == plain.params == SvdpParameters()


# ----------------------------------------------------------------------------- copies, vector envs


@pytest.mark.parametrize("make_copy", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy],
                         ids=["pickle", "deepcopy"])
def test_copy_mid_episode_gives_identical_next_step(make_copy):
    env = gym.make(FULL, sensor_noise=True, randomize=True, action_repeat=2).unwrapped
    env.reset(seed=4)
    policy = _random_policy(4)
    for _ in range(200):
        env.step(policy(None))
    clone = make_copy(env)
    action = np.array([0.4, -0.2], dtype=np.float32)
    for _ in range(3):
        a = env.step(action)
        b = clone.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]


def test_async_vector_env():
    envs = gym.make_vec(NEGATIVE, num_envs=2, vectorization_mode="async", sensor_noise=True)
    try:
        obs, _ = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 16) and obs.dtype == np.float32
        for _ in range(5):
            obs, reward, terminated, truncated, info = envs.step(np.zeros((2, 2), dtype=np.float32))
        assert reward.shape == (2,) and not np.array_equal(obs[0], obs[1])
        assert "p_piston_bar" in info
    finally:
        envs.close()


def test_sb3_subproc_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import SubprocVecEnv
    envs = SubprocVecEnv([lambda: gym.make(POSITIVE)] * 2, start_method="fork")
    try:
        envs.seed(0)
        obs = envs.reset()
        assert obs.shape == (2, 16)
        obs, rewards, dones, infos = envs.step(np.zeros((2, 2), dtype=np.float32))
        assert rewards.shape == (2,) and "cost" in infos[0]
    finally:
        envs.close()


# ----------------------------------------------------------------------------- rendering, docs


def test_render_rgb_array():
    env = gym.make(NEGATIVE, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(300):
        env.step(np.array([-0.5, -1.0], dtype=np.float32))
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    assert image.shape[0] > 200 and image.shape[1] > 200
    assert image.std() > 10  # not blank
    assert len(env.unwrapped._history) == 301 and len(env.unwrapped._history[0]) == 9
    plain = gym.make(NEGATIVE)
    plain.reset(seed=0)
    plain.step(np.zeros(2, dtype=np.float32))
    assert plain.unwrapped.render() is None and plain.unwrapped._history == []


def test_render_history_function():
    from svdp_gym.task.rendering import render_history
    empty = render_history(np.zeros((0, 9)), 25.0)
    assert empty.dtype == np.uint8 and empty.shape[2] == 3
    with pytest.raises(ValueError):
        render_history(np.zeros((5, 4)), 25.0)


def test_class_docstring_doctest():
    result = doctest.testmod(env_module, verbose=False)
    assert result.attempted > 0 and result.failed == 0


def test_docstring_matches_spaces_and_reward_defaults():
    doc = env_module.SvdpEnv.__doc__
    env = gym.make(POSITIVE).unwrapped
    bound = env_module._OBS_BOUND
    assert f"Box(-{bound:g}, {bound:g}, ({env.observation_space.shape[0]},), float32)" in doc
    assert np.all(env.observation_space.high == bound) and np.all(env.observation_space.low == -bound)
    assert "Box(-1, 1, (2,), float32)" in doc
    config = RewardConfig()
    assert f"e_scale = {config.velocity_error_scale_m_s:g} m/s" in doc
    assert f"w = {config.pressure_weight_per_bar:g} / bar" in doc
    weights = (config.tracking_weight, config.position_weight, config.energy_weight, config.action_rate_weight)
    assert "(w_v, w_x, w_E, w_u) = ({:g}, {:g}, {:g}, {:g})".format(*weights) in doc
    assert f"e_x / {config.position_error_scale_m * 1e3:g} mm" in doc
    assert f"P / {config.throttled_power_scale_w:g} W" in doc
    assert f"|da/dt| / {config.action_rate_scale_per_s:g} /s" in doc


# ----------------------------------------------------------------------------- trajectory="random"


@pytest.mark.parametrize("env_id", IDS)
def test_random_reference_is_drawn_per_reset_and_reproduced_by_the_seed(env_id):
    env = gym.make(env_id, trajectory="random")
    _, first = env.reset(seed=7)
    ref_first = env.unwrapped.trajectory
    description = dict(ref_first.description)
    _, second = env.reset()
    assert env.unwrapped.trajectory.description != description
    assert second["reference_duration_s"] != first["reference_duration_s"]
    _, again = env.reset(seed=7)
    assert env.unwrapped.trajectory == ref_first and env.unwrapped.trajectory.description == description
    assert all(type(v) in (float, int, str) for v in description.values())
    assert first["reference_start_m"] == ref_first.position_m[0]
    assert env_module.REFERENCE_FAMILIES[first["reference_family"]] == description["family"]
    step_info = env.step(np.zeros(2, dtype=np.float32))[4]
    assert {k: step_info[k] for k in first if k.startswith("reference_") and k not in STEP_INFO_KEYS} == {
        k: again[k] for k in first if k.startswith("reference_") and k not in STEP_INFO_KEYS}
    sign = svdp_gym.constants.DIRECTION_SIGNS[svdp_gym.ENV_IDS[env_id]]
    velocity = ref_first.velocity_m_s
    if sign:
        assert np.all(sign * velocity >= 0.0) and np.max(np.abs(velocity)) > 0.0
    else:
        assert velocity.min() < 0.0 < velocity.max()
    # the episode runs the whole drawn reference, and the metrics window is all of it
    assert env.unwrapped._episode_periods == len(ref_first) and ref_first.evaluation_window == (0, len(ref_first))


def test_random_reference_refuses_a_start():
    with pytest.raises(ValueError, match="start must be None with trajectory='random'"):
        gym.make(POSITIVE, trajectory="random", start="100mm")
