"""The batched training env's own throughput on a trained plain agent's actions.

Issue 18 asks that end-to-end training run at least half as fast as the batched env alone "on
the same actions": random actions every 10 ms are the integrator's worst input, dearer than a
policy's. This replays a plain (non-residual) agent saved by ``train.py`` on the batched env of
its run (``--n-envs`` envs of its env id and env kwargs, same-step autoreset, as
:func:`agents.batched.batched_training_env` makes it) and times the env steps alone: the
policy's actions are computed outside the timed region, so the figure is the env's agent
steps (all envs) per wall second, on one numba thread and on all of them.

    python benchmarks/policy_env_speed.py runs/<ppo run>/model.zip [--n-envs 16] [--steps 2000]
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
from gymnasium.vector import AutoresetMode

from agents.config import algo_class, build_env_kwargs
from agents.store import read_metadata, zip_path


def env_rate(model, env_id: str, env_kwargs: dict, n_envs: int, steps: int, threads: int) -> float:
    """Agent steps of all envs per wall second of ``env.step`` with the model's actions."""
    env = gym.make_vec(env_id, num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP, num_threads=threads,
                       **build_env_kwargs(env_kwargs))
    obs, _ = env.reset(seed=list(range(n_envs)))
    timed = 0.0
    for _ in range(steps):
        actions, _ = model.predict(obs, deterministic=False)
        start = time.perf_counter()
        obs, *_ = env.step(actions)
        timed += time.perf_counter() - start
    env.close()
    return steps * n_envs / timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("agent", help="a plain agent's model.zip (or its json / run folder)")
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=2000, help="batched steps per timed run")
    args = parser.parse_args()
    meta = read_metadata(args.agent)
    if meta.get("residual"):
        raise SystemExit("policy_env_speed.py: a residual agent's actions need its baseline every 1 ms; "
                         "give a plain agent")
    model = algo_class(meta["algo"]).load(str(zip_path(args.agent)), device="cpu")
    kwargs = dict(meta.get("env_kwargs", {}))
    kwargs["action_repeat"] = int(meta.get("action_repeat", kwargs.get("action_repeat", 1)))
    env_rate(model, meta["env_id"], kwargs, args.n_envs, 50, 1)  # compile and warm up
    for threads in sorted({1, numba.get_num_threads()}):
        rate = env_rate(model, meta["env_id"], kwargs, args.n_envs, args.steps, threads)
        print(f"{meta['env_id']}, {args.n_envs} envs, action repeat {kwargs['action_repeat']}, "
              f"{threads} numba thread(s): {rate:,.0f} agent steps/s (env.step alone, the policy's sampled actions)")


if __name__ == "__main__":
    main()
