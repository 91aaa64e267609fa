#!/usr/bin/env python
"""SAC from RLlib on an SvDP id, then the benchmark suite on the trained policy.

    python examples/rllib_sac.py                                   # embedded local Ray, 20 iterations
    python examples/rllib_sac.py --ray auto --iterations 500 --out runs/rllib_sac

Same env handling and outputs as rllib_ppo.py; runs in the RLlib venv (docs/distributed.md).
"""
from __future__ import annotations

import argparse

from rllib_policy import train_and_benchmark


def build_config(args: argparse.Namespace, env: str, env_config: dict):
    from ray.rllib.algorithms.sac import SACConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    return (SACConfig()
            .environment(env, env_config=env_config)
            .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=1,
                         rollout_fragment_length=args.fragment)
            .training(gamma=0.95, actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4, train_batch_size_per_learner=256,
                      num_steps_sampled_before_learning_starts=args.learning_starts,
                      replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": 300_000})
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[256, 256]))
            .reporting(min_sample_timesteps_per_iteration=args.fragment)
            .debugging(seed=args.seed))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--learning-starts", type=int, default=2000, help="env steps before the first update (default 2000)")
    p.add_argument("--fragment", type=int, default=1000, help="env steps sampled per iteration (default 1000)")


def main(argv=None) -> dict:
    return train_and_benchmark("sac", build_config, argv, __doc__.split("\n\n")[0], add_arguments)


if __name__ == "__main__":
    main()
