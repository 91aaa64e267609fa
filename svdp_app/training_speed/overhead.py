"""What the training envs cost alone: the vector envs' overhead per agent step, the batched env's rate."""
from __future__ import annotations

import functools
import math
import time
from typing import Any, Mapping

import numpy as np

from .measure import make_env

OVERHEAD_ENV_COUNTS = (1, 8, 16)
OVERHEAD_SUBPROC_ENVS = 2


def vec_env_overhead(env_id: str, kwargs: Mapping[str, Any], steps: int, repeats: int = 3,
                     seed: int = 0) -> dict[str, float]:
    """Microseconds per agent step with random actions: the bare env and the vector envs.

    Each figure is the fastest of ``repeats`` blocks of ``steps`` agent steps, the
    configurations taking turns, after an untimed warm-up block: on a shared machine the
    fastest block is the one least slowed by the other jobs.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    rng = np.random.default_rng(seed)
    bare = make_env(env_id, kwargs, seed).env  # without the Monitor: the bare env of gym.make

    def step_bare(block: np.ndarray) -> None:
        for action in block[:, 0]:
            _, _, terminated, truncated, _ = bare.step(action)
            if terminated or truncated:
                bare.reset()

    def makers(n: int) -> list:
        return [functools.partial(make_env, env_id, kwargs, seed + i) for i in range(n)]

    envs: dict[str, tuple[Any, int]] = {"bare_env": (step_bare, 1)}
    vecs = [DummyVecEnv(makers(n)) for n in OVERHEAD_ENV_COUNTS]
    vecs.append(SubprocVecEnv(makers(OVERHEAD_SUBPROC_ENVS), start_method="fork"))
    for vec in vecs:
        vec.reset()
        kind = "subproc" if isinstance(vec, SubprocVecEnv) else "dummy"

        def step_vec(block: np.ndarray, vec=vec) -> None:
            for actions in block:
                vec.step(actions)

        envs[f"{kind}_{vec.num_envs}"] = (step_vec, vec.num_envs)
    best = {name: math.inf for name in envs}
    try:
        for repeat in range(repeats + 1):
            for name, (run, n) in envs.items():
                block = rng.uniform(-1.0, 1.0, size=(max(steps // n, 1), n, 2)).astype(np.float32)
                t = time.perf_counter()
                run(block if repeat else block[: max(len(block) // 10, 1)])
                if repeat:
                    best[name] = min(best[name], 1e6 * (time.perf_counter() - t) / (len(block) * n))
    finally:
        bare.close()
        for vec in vecs:
            vec.close()
    return best


def batched_env_rate(env, seconds: float, seed: int) -> dict[str, float]:
    """Agent steps per wall and per CPU second of the training VecEnv alone, on uniformly random
    actions for about ``seconds`` (after one untimed step); the env is reset again afterwards."""
    rng = np.random.default_rng(seed)
    env.reset()
    env.step(rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32))
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        for actions in rng.uniform(-1, 1, (10, env.num_envs, 2)).astype(np.float32):
            env.step(actions)
        steps += 10 * env.num_envs
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.reset()
    return {"steps": steps, "steps_per_s": steps / wall, "steps_per_cpu_s": steps / cpu}
