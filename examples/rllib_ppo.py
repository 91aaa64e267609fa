#!/usr/bin/env python
"""PPO from RLlib on an SvDP id, then the benchmark suite on the trained policy.

    python examples/rllib_ppo.py                                   # embedded local Ray, 20 iterations
    python examples/rllib_ppo.py --ray auto --env-runners 8 --iterations 200 --out runs/rllib_ppo
    python examples/rllib_ppo.py --direction negative --env-config '{action_repeat: 5, sensor_noise: true}'

The env is given to RLlib by its module-prefixed string id with a plain-dict env_config
(see rllib_policy.py); the checkpoint goes to OUT/checkpoint, the benchmark report (the
policy beside the conservative baseline, direction cases of --suite) to OUT/benchmark.*.
Runs in the RLlib venv (docs/distributed.md).
"""
from __future__ import annotations

import argparse

from rllib_policy import train_and_benchmark


def build_config(args: argparse.Namespace, env: str, env_config: dict):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    return (PPOConfig()
            .environment(env, env_config=env_config)
            .env_runners(num_env_runners=args.env_runners, num_envs_per_env_runner=1)
            .training(lr=3e-4, gamma=0.95, lambda_=0.95, train_batch_size_per_learner=args.batch,
                      minibatch_size=min(128, args.batch), num_epochs=args.epochs)
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64]))
            .debugging(seed=args.seed))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batch", type=int, default=4000, help="env steps per iteration (default 4000)")
    p.add_argument("--epochs", type=int, default=10, help="passes over each batch (default 10)")


def main(argv=None) -> dict:
    return train_and_benchmark("ppo", build_config, argv, __doc__.split("\n\n")[0], add_arguments)


if __name__ == "__main__":
    main()
