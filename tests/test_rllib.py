"""RLlib PPO on the SvDP env: one training iteration, configured by a plain-dict env_config.

RLlib pins its own Gymnasium, so these tests run in a venv of their own (.ci/rllib.sh); in
the project's venv, without ray[rllib], they skip. Not marked slow although a Ray start
takes a few seconds: .ci/rllib.sh runs them with ``-m "not slow"``.
"""
from __future__ import annotations

import math

import gymnasium as gym
import pytest

pytest.importorskip("ray.rllib")

pytestmark = pytest.mark.distributed
import ray  # noqa: E402
from ray.rllib.algorithms.ppo import PPOConfig  # noqa: E402
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig  # noqa: E402
from ray.tune.registry import register_env  # noqa: E402

import svdp_gym  # noqa: E402,F401

POSITIVE = "svdp_gym/SvDP-Positive-v0"
IMPORTABLE = f"svdp_gym:{POSITIVE}"
"""RLlib builds the env with gym.make_vec in its env runners: the module prefix makes that import
svdp_gym first, in whatever process it runs."""
ENV_CONFIG = {"reward": {"pressure_weight_per_bar": 0.1}, "sensor_noise": True, "action_repeat": 20}
"""Plain-dict env_config (RLlib passes it to gym.make as keyword arguments): 287 agent steps per
episode, so that the 400 sampled steps hold a whole episode."""
BATCH = 400


@pytest.fixture(scope="module")
def ray_session():
    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _ppo(env, env_runners: int) -> PPOConfig:
    """PPO with ``env_runners`` remote samplers (0: the driver samples), one small update."""
    return (PPOConfig()
            .environment(env, env_config=ENV_CONFIG)
            .env_runners(num_env_runners=env_runners, num_envs_per_env_runner=1)
            .training(train_batch_size_per_learner=BATCH, minibatch_size=100, num_epochs=1)
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[32, 32]))
            .debugging(seed=0))


def _train_once(config: PPOConfig) -> tuple[dict, list]:
    """One iteration; returns its result and, from every env runner that sampled, the
    (pressure weight, position noise, action repeat) of its envs."""
    algo = config.build_algo()
    try:
        result = algo.train()
        settings = algo.env_runner_group.foreach_env_runner(
            lambda runner: [(env.unwrapped.reward_config.pressure_weight_per_bar,
                             env.unwrapped.sensor_config.position_noise_std_m, env.unwrapped.action_repeat)
                            for env in runner.env.unwrapped.envs],
            local_env_runner=config.num_env_runners == 0)
        return result, settings
    finally:
        algo.stop()


def _check(result: dict, settings: list) -> None:
    _, info = gym.make(POSITIVE, **ENV_CONFIG).reset(seed=0)
    episode_steps = math.ceil(int(info["remaining_periods"]) / ENV_CONFIG["action_repeat"])
    assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= BATCH
    assert result["env_runners"]["episode_len_mean"] == episode_steps
    learner = result["learners"]["default_policy"]
    assert math.isfinite(learner["total_loss"]) and learner["num_module_steps_trained"] >= BATCH
    # the env_config reached the env as configuration objects
    assert len(settings) == 1 and len(settings[0]) == 1
    pressure_weight, noise_std_m, action_repeat = settings[0][0]
    assert (pressure_weight, action_repeat) == (0.1, 20) and noise_std_m > 0


def test_rllib_ppo_trains_one_iteration_on_the_module_prefixed_id(ray_session):
    """One remote env runner: a fresh Ray worker process builds the env from the string id."""
    _check(*_train_once(_ppo(IMPORTABLE, env_runners=1)))


def test_rllib_ppo_trains_one_iteration_on_a_registered_creator(ray_session):
    """The other RLlib way: ``register_env`` with a creator that receives the env_config (an
    EnvContext, a dict); the module-prefixed id keeps it valid in remote workers too."""
    register_env("svdp-positive", lambda env_config: gym.make(IMPORTABLE, **env_config))
    _check(*_train_once(_ppo("svdp-positive", env_runners=0)))
