"""LagrangianReward: reward minus lambda * cost, lambda adapted by dual ascent per episode."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym  # noqa: F401
from svdp_gym.task.wrappers import EPISODE_COST_KEY, MULTIPLIER_KEY, LagrangianReward

NEGATIVE = "svdp_gym/SvDP-Negative-v0"
ACTION_REPEAT = 20  # 287 agent steps per episode, so episodes end within a fast test
SHUT, OPEN = -1.0, 1.0


def _follow(observation: np.ndarray, valve: float) -> np.ndarray:
    """Servo feed-forward from the reference velocity (obs 6 is v_ref / 0.25 m/s, action 1 is
    3000 rpm), the piston-side valve held shut or open."""
    return np.array([observation[6], valve], dtype=np.float32)


def _episode(env: gym.Env, valve: float, seed: int | None = None, twin: gym.Env | None = None):
    """Runs one episode; returns the per-step costs, the final info and, with ``twin`` (the
    unwrapped env, same seed and actions), the largest |reward' - (reward - lambda cost)|."""
    observation, info = env.reset(seed=seed)
    if twin is not None:
        twin.reset(seed=seed)
    assert info[MULTIPLIER_KEY] == env.multiplier
    costs, worst = [], 0.0
    done = False
    while not done:
        action = _follow(observation, valve)
        observation, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        costs.append(float(info["cost"]))
        if twin is not None:
            twin_reward = twin.step(action)[1]
            worst = max(worst, abs(reward - (twin_reward - info[MULTIPLIER_KEY] * info["cost"])))
    assert not terminated, info.get("termination_reason")
    return np.array(costs), info, worst


def test_multiplier_rises_while_the_limit_is_violated_and_falls_to_zero_when_it_holds():
    limit, lr = 0.5, 1.0
    env = LagrangianReward(gym.make(NEGATIVE, action_repeat=ACTION_REPEAT), cost_limit=limit, multiplier_lr=lr)
    twin = gym.make(NEGATIVE, action_repeat=ACTION_REPEAT)
    previous = env.multiplier
    assert previous == 0.0
    for episode in range(2):  # valve shut: the flow imbalance drives p_p above 25 bar
        costs, info, worst = _episode(env, SHUT, seed=episode, twin=twin if episode == 1 else None)
        # measured mean cost 0.90 bar with the valve shut; the limit is 0.5 bar
        assert costs.mean() > limit + 0.2
        assert info[EPISODE_COST_KEY] == pytest.approx(costs.mean(), rel=1e-12)
        assert info[MULTIPLIER_KEY] == previous  # the step is weighted by the episode's multiplier
        assert env.multiplier == pytest.approx(previous + lr * (costs.mean() - limit), rel=1e-12)
        assert env.multiplier > previous
        previous = env.multiplier
    assert worst < 1e-12  # episode 2 ran at lambda = 0.4: reward' = reward - lambda * cost exactly
    for episode in range(2):  # valve open: the limit holds, lambda decays by lr * limit per episode
        costs, info, _ = _episode(env, OPEN, seed=2 + episode)
        assert costs.max() == 0.0  # measured: p_p never above 25 bar with the valve open
        assert env.multiplier == pytest.approx(max(0.0, previous - lr * limit), abs=1e-12)
        previous = env.multiplier
    assert env.multiplier == 0.0


def test_an_episode_cut_short_by_reset_updates_the_multiplier():
    """An outer TimeLimit ends the episode without the wrapper seeing it: the reset updates."""
    limit, lr, start = 0.2, 0.5, 1.0
    inner = LagrangianReward(gym.make(NEGATIVE, action_repeat=ACTION_REPEAT), cost_limit=limit,
                             multiplier_lr=lr, initial_multiplier=start)
    env = gym.wrappers.TimeLimit(inner, max_episode_steps=230)  # p_p passes 25 bar at step 209
    observation, _ = env.reset(seed=0)
    costs = []
    truncated = False
    while not truncated:
        observation, _, terminated, truncated, info = env.step(_follow(observation, SHUT))
        assert not terminated
        costs.append(float(info["cost"]))
        assert EPISODE_COST_KEY not in info
    assert len(costs) == 230 and max(costs) > 0.0
    assert inner.multiplier == start
    _, info = env.reset(seed=1)
    expected = start + lr * (np.mean(costs) - limit)
    assert inner.multiplier == pytest.approx(expected, rel=1e-12)
    assert info[MULTIPLIER_KEY] == inner.multiplier


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    (dict(cost_limit=-0.1), ValueError, r"cost_limit must be a finite number >= 0, got -0.1"),
    (dict(cost_limit=math.nan), ValueError, "cost_limit must be a finite number >= 0"),
    (dict(cost_limit=True), TypeError, "cost_limit must be a real number, got bool"),
    (dict(cost_limit="1"), TypeError, "cost_limit must be a real number, got str"),
    (dict(cost_limit=0.1, multiplier_lr=0.0), ValueError, "multiplier_lr must be a finite number > 0, got 0.0"),
    (dict(cost_limit=0.1, multiplier_lr=math.inf), ValueError, "multiplier_lr must be a finite number > 0"),
    (dict(cost_limit=0.1, initial_multiplier=-1), ValueError, "initial_multiplier must be a finite number >= 0"),
    (dict(cost_limit=0.1, cost_key=""), TypeError, "cost_key must be a non-empty str"),
])
def test_bad_arguments_are_refused_by_name(kwargs, error, match):
    with pytest.raises(error, match=match):
        LagrangianReward(gym.make(NEGATIVE), **kwargs)


def test_numpy_numbers_are_accepted():
    env = LagrangianReward(gym.make(NEGATIVE), cost_limit=np.float32(0.5), multiplier_lr=np.int64(2),
                           initial_multiplier=np.float64(0.25))
    assert (env.cost_limit, env.multiplier_lr, env.multiplier) == (0.5, 2.0, 0.25)


def test_an_env_without_the_cost_key_is_refused_at_the_first_step():
    with pytest.raises(TypeError, match="env must be a gymnasium.Env, got str"):
        LagrangianReward(NEGATIVE, cost_limit=0.1)
    env = LagrangianReward(gym.make(NEGATIVE), cost_limit=0.1, cost_key="pressure_cost")
    env.reset(seed=0)
    with pytest.raises(KeyError, match=r"needs info\['pressure_cost'\] at every step; the wrapped env's info has \[.*'cost'"):
        env.step(np.zeros(2, dtype=np.float32))


@pytest.mark.slow
def test_sb3_sac_trains_on_the_wrapped_env_and_logs_the_episode_cost():
    """300 SAC steps (an episode of 287 steps ends inside them); a callback reads info["cost"]."""
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    class CostLog(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.costs: list[float] = []

        def _on_step(self) -> bool:
            self.costs.append(float(self.locals["infos"][0]["cost"]))
            return True

    limit, lr = 0.05, 0.5
    lagrangian = LagrangianReward(gym.make(NEGATIVE, action_repeat=ACTION_REPEAT), cost_limit=limit, multiplier_lr=lr)
    env = Monitor(lagrangian, info_keywords=(EPISODE_COST_KEY,))
    model = sb3.SAC("MlpPolicy", env, learning_starts=200, batch_size=64, buffer_size=1000,
                    policy_kwargs=dict(net_arch=[32, 32]), seed=0, device="cpu")
    log = CostLog()
    model.learn(300, callback=log)
    assert model.num_timesteps == 300 and len(log.costs) == 300
    first_episode = np.array(log.costs[:287])
    assert len(model.ep_info_buffer) == 1
    assert model.ep_info_buffer[0][EPISODE_COST_KEY] == pytest.approx(first_episode.mean(), rel=1e-12)
    assert lagrangian.multiplier == pytest.approx(max(0.0, lr * (first_episode.mean() - limit)), rel=1e-12)


class _CostEnv(gym.Env):
    """Two-step episodes whose every step costs ``cost``."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
    action_space = gym.spaces.Box(-1.0, 1.0, (1,))

    def __init__(self, cost: float) -> None:
        self.cost = cost
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        self._t += 1
        return np.zeros(1, dtype=np.float32), 0.0, False, self._t >= 2, {"cost": self.cost}


def test_cost_free_episodes_lower_the_multiplier_by_lr_times_the_limit_as_documented():
    env = LagrangianReward(_CostEnv(0.0), cost_limit=0.05, multiplier_lr=0.1, initial_multiplier=1.0)
    values = []
    for _ in range(3):
        env.reset()
        env.step(np.zeros(1))
        env.step(np.zeros(1))
        values.append(env.multiplier)
    assert values == pytest.approx([1.0 - 0.005, 1.0 - 0.010, 1.0 - 0.015], abs=1e-12)
    assert "multiplier_lr * cost_limit" in LagrangianReward.__doc__
