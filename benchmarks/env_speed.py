"""Env steps per second of the SvDP ids with random actions, next to gymnasium's Pendulum-v1.

Every env is built with ``gymnasium.make`` (so the default wrappers are included) and run on
one core in this process. Actions come from a block pre-sampled with a seeded numpy
Generator, so that sampling is not measured; a second figure uses ``action_space.sample()``
per step. Episode resets are part of the timed loop. Each figure is the median of
``--repeats`` timed runs after a warm-up.

For reference the plant alone (``SvdpPlant.advance_period`` on the same actions, mapped the
way the env maps them, restarted where the env would end the episode) is timed too; the
difference of the per-step times is the env's own overhead (validation, reward, sensor,
observation, info, wrappers).

    python benchmarks/env_speed.py [--steps 20000] [--repeats 3] [--ids ...]
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import svdp_gym

PENDULUM = "Pendulum-v1"


def _run(env: gym.Env, actions: np.ndarray | None, steps: int) -> float:
    """Steps per second over ``steps`` steps (pre-sampled ``actions`` or action_space.sample())."""
    step = env.step
    reset = env.reset
    sample = env.action_space.sample
    start = time.perf_counter()
    if actions is not None:
        for action in actions[:steps]:
            _, _, terminated, truncated, _ = step(action)
            if terminated or truncated:
                reset()
    else:
        for _ in range(steps):
            _, _, terminated, truncated, _ = step(sample())
            if terminated or truncated:
                reset()
    return steps / (time.perf_counter() - start)


def _run_plant(env: gym.Env, actions: np.ndarray, steps: int) -> float:
    """Steps per second of the bare plant on the env's action mapping, same episode ends."""
    from svdp_gym.env import END_STOP_TOLERANCE_M
    inner = env.unwrapped
    plant = inner.plant
    advance = plant.advance_period
    limit = plant.params.servo_speed_limit_rad_s
    low, high = END_STOP_TOLERANCE_M, plant.params.stroke_m - END_STOP_TOLERANCE_M
    x0 = float(inner.trajectory.position_m[0])
    periods = inner._episode_periods
    rows = np.clip(actions[:steps], -1.0, 1.0).astype(np.float64)
    servo = (rows[:, 0] * limit).tolist()
    spool = (0.5 * (rows[:, 1] + 1.0)).tolist()
    plant.reset(position_m=x0)
    state = plant.state
    k = 0
    start = time.perf_counter()
    for i in range(steps):
        finite = advance(servo[i], spool[i], 0.0)
        k += 1
        x = state[0]
        if not finite or x <= low or x >= high or k >= periods:
            plant.reset(position_m=x0)
            state = plant.state
            k = 0
    return steps / (time.perf_counter() - start)


def measure(env_id: str, steps: int, repeats: int, seed: int = 0,
            **kwargs) -> tuple[float, float, float | None]:
    """Median steps/s (pre-sampled actions, action_space.sample(), bare plant or None)."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    space = env.action_space
    rng = np.random.default_rng(seed)
    actions = rng.uniform(space.low, space.high, size=(steps, *space.shape)).astype(space.dtype)
    _run(env, actions, min(steps, 2000))  # warm-up: numba dispatch, caches
    block = statistics.median(_run(env, actions, steps) for _ in range(repeats))
    sampled = statistics.median(_run(env, None, steps) for _ in range(repeats))
    plant = None
    if hasattr(env.unwrapped, "plant"):
        plant = statistics.median(_run_plant(env, actions, steps) for _ in range(repeats))
    env.close()
    return block, sampled, plant


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000, help="timed steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (median reported)")
    parser.add_argument("--ids", nargs="*", default=list(svdp_gym.ENV_IDS), help="SvDP ids to time")
    args = parser.parse_args()

    pendulum, pendulum_sampled, _ = measure(PENDULUM, args.steps, args.repeats)
    print(f"{'env id':28s} {'steps/s (block)':>16s} {'(sample())':>11s} {'ratio':>6s} {'us/step':>8s}"
          f" {'plant steps/s':>14s} {'env overhead':>13s}")
    print(f"{PENDULUM:28s} {pendulum:16,.0f} {pendulum_sampled:11,.0f} {1.0:6.2f} {1e6 / pendulum:8.1f}")
    for env_id in args.ids:
        block, sampled, plant = measure(env_id, args.steps, args.repeats)
        print(f"{env_id:28s} {block:16,.0f} {sampled:11,.0f} {block / pendulum:6.2f} {1e6 / block:8.1f}"
              f" {plant:14,.0f} {1e6 / block - 1e6 / plant:10.1f} us")
    print(f"ratio = SvDP steps/s / {PENDULUM} steps/s, both with pre-sampled actions; env overhead ="
          " us/step of the env - us/step of the bare plant")


if __name__ == "__main__":
    main()
