"""Env steps per second of the batched env (svdp_gym.vector) beside the ways it replaces.

For N = 1, 8, 64, 256 envs, action_repeat 1 and 10, random and smooth actions, one table
row each with env steps/s (agent steps of all N envs per wall second) of:

- ``batched 1 core``: ``SvdpVectorEnv(num_threads=1)``, one numba call per step;
- ``batched all``: the same on all of numba's threads (``num_threads=None``);
- ``sync``: ``SyncVectorEnv`` over the single ``SvdpEnv`` (``make_vec(..., vectorization_mode="sync")``);
- ``simulate``: the plant alone, ``svdp_gym.plant.simulate`` per env on the same inputs (the
  actions mapped as the env maps them, each held ``action_repeat`` periods, no episode ends);
- ``Pendulum sync``: gymnasium's ``Pendulum-v1`` in a ``SyncVectorEnv`` of N (random actions).

Actions are pre-sampled: random = uniform in [-1, 1] every agent step; smooth = per-env
sinusoids at 0.5-2 Hz (what a trained policy sends more nearly). The envs are the default
``SvDP-Positive-v0`` (quintic reference), autoresets included in the timed loop. Each figure
is the median of ``--repeats`` runs of about ``--periods`` control periods in all, after a
warm-up. The memory line is the bytes of the batch's per-env arrays, and of its reference
table, divided by N.

    python benchmarks/vector_speed.py [--periods 60000] [--repeats 3] [--sizes 1 8 64 256]
"""
from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numba
import numpy as np

from svdp_gym.plant import rest_state, simulate
from svdp_gym.vector import SvdpVectorEnv  # importing svdp_gym registers the ids

ENV_ID = "svdp_gym/SvDP-Positive-v0"


def actions_for(kind: str, steps: int, num_envs: int, repeat: int, seed: int = 0) -> np.ndarray:
    """(steps, N, 2) float32 actions: uniform random, or smooth per-env sinusoids."""
    rng = np.random.default_rng(seed)
    if kind == "random":
        return rng.uniform(-1.0, 1.0, size=(steps, num_envs, 2)).astype(np.float32)
    t = (np.arange(steps) * repeat * 1e-3)[:, None]
    frequency = rng.uniform(0.5, 2.0, size=(1, num_envs))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(1, num_envs))
    out = np.empty((steps, num_envs, 2), dtype=np.float32)
    out[:, :, 0] = 0.6 * np.sin(2.0 * np.pi * frequency * t + phase)
    out[:, :, 1] = -0.6 + 0.3 * np.sin(2.0 * np.pi * 0.5 * frequency * t)
    return out


def _time_vector(env, actions: np.ndarray) -> float:
    """Env steps per second of a Gymnasium VectorEnv over the pre-sampled actions."""
    env.reset(seed=0)
    step = env.step
    start = time.perf_counter()
    for row in actions:
        step(row)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - start)


def _time_simulate(actions: np.ndarray, repeat: int) -> float:
    """Env steps per second of the plant alone on the same inputs (one simulate call per env)."""
    env = gym.make(ENV_ID).unwrapped
    limit = env.params.servo_speed_limit_rad_s
    x0 = rest_state(float(env.trajectory.position_m[0]))
    clipped = np.clip(actions.astype(np.float64), -1.0, 1.0)
    inputs = np.zeros((actions.shape[1], actions.shape[0] * repeat, 3))
    inputs[:, :, 0] = np.repeat(clipped[:, :, 0].T * limit, repeat, axis=1)
    inputs[:, :, 1] = np.repeat(0.5 * (clipped[:, :, 1].T + 1.0), repeat, axis=1)
    start = time.perf_counter()
    for rows in inputs:
        simulate(x0, rows)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - start)


def _median(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def bytes_per_env(env: SvdpVectorEnv) -> tuple[float, float]:
    """(bytes of the per-env arrays, bytes of the reference table) per env."""
    batch = env.batch
    n = env.num_envs
    values = [v for value in vars(batch).values() for v in (value if isinstance(value, tuple) else (value,))]
    arrays = [value for value in values if isinstance(value, np.ndarray) and value.shape[:1] == (n,)]
    return sum(a.nbytes for a in arrays) / n, batch.refs.nbytes / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--periods", type=int, default=60000, help="control periods per timed run (all envs)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per figure (median reported)")
    parser.add_argument("--sizes", type=int, nargs="*", default=[1, 8, 64, 256], help="numbers of envs N")
    parser.add_argument("--repeat-values", type=int, nargs="*", default=[1, 10], help="action_repeat values")
    parser.add_argument("--no-sync", action="store_true", help="skip the SyncVectorEnv rows (slow at large N)")
    args = parser.parse_args()
    threads = numba.config.NUMBA_NUM_THREADS
    print(f"numba threads: {threads}; env {ENV_ID}; ~{args.periods} periods per run, median of {args.repeats}")
    header = (f"{'N':>4s} {'repeat':>6s} {'actions':>7s} {'batched 1 core':>14s} {f'batched {threads}':>10s} "
              f"{'speed-up':>8s} {'sync':>8s} {'simulate':>9s} {'1 core/sim':>10s} {'Pendulum sync':>13s}")
    print(header)
    for repeat in args.repeat_values:
        for n in args.sizes:
            steps = max(args.periods // (n * repeat), 20)
            one = SvdpVectorEnv(n, action_repeat=repeat, num_threads=1)
            every = SvdpVectorEnv(n, action_repeat=repeat, num_threads=None)
            sync = None if args.no_sync else gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync",
                                                          action_repeat=repeat)
            pendulum = gym.make_vec("Pendulum-v1", num_envs=n, vectorization_mode="sync")
            pendulum_actions = np.random.default_rng(0).uniform(-2.0, 2.0, size=(max(args.periods // n, 20), n, 1))
            pendulum_actions = pendulum_actions.astype(np.float32)
            for kind in ("random", "smooth"):
                actions = actions_for(kind, steps, n, repeat)
                for env in (one, every):
                    _time_vector(env, actions[: max(steps // 5, 2)])  # warm-up (compilation, caches)
                batched_one = _median(lambda: _time_vector(one, actions), args.repeats)
                batched_all = _median(lambda: _time_vector(every, actions), args.repeats)
                synced = float("nan") if sync is None else _median(lambda: _time_vector(sync, actions), args.repeats)
                plant = _median(lambda: _time_simulate(actions, repeat), args.repeats)
                swing = _median(lambda: _time_vector(pendulum, pendulum_actions), args.repeats)
                print(f"{n:4d} {repeat:6d} {kind:>7s} {batched_one:14,.0f} {batched_all:10,.0f} "
                      f"{batched_all / batched_one:8.2f} {synced:8,.0f} {plant:9,.0f} {batched_one / plant:10.2f} "
                      f"{swing:13,.0f}", flush=True)
    arrays, references = bytes_per_env(SvdpVectorEnv(64))
    random_refs = SvdpVectorEnv(64, trajectory="random")
    random_refs.reset(seed=0)
    for _ in range(5):  # five more draws each: slots reused, moved, compacted
        random_refs.reset()
    print(f"memory per env: {arrays:,.0f} B of arrays; reference table {references:,.0f} B per env with the fixed "
          f"quintic (shared), {bytes_per_env(random_refs)[1]:,.0f} B per env with trajectory='random' (a slot "
          f"each, N = 64, after 6 draws; the references' own samples: 24 B per ms)")
    print("steps/s = agent steps of all N envs per second; speed-up = batched all / batched 1 core; "
          "1 core/sim = batched 1 core / simulate on the same inputs")


if __name__ == "__main__":
    main()
