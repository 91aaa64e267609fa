"""One training set-up trained to the stopping criterion, its final validation, and the vector-env overhead.

Every ``eval_every`` agent steps (and no sooner than ``eval_min_s`` training seconds after the
last evaluation) the deterministic policy runs on a fixed sample of the validation suite; its
aggregate is the geometric mean over the sample's cases of its rms velocity error over the
conservative baseline's on the same seeds (:func:`svdp_gym.protocol.ratio_geomean`). The
evaluation time is not counted as training time.
"""
from __future__ import annotations

import copy
import functools
import json
import math
import time
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np

from agents.config import RESIDUAL_WRAPPER, import_object
from agents.resolver import RESOLVER
from agents.run_config import OBSERVATION_WRAPPER
from svdp_gym import protocol as bm
from svdp_gym.constants import ENV_IDS

from .setups import DEFAULT_CASES, Setup, plain_env_kwargs

BOOTSTRAP_RESAMPLES = 500
OVERHEAD_ENV_COUNTS = (1, 8, 16)
OVERHEAD_SUBPROC_ENVS = 2


def make_env(env_id: str, kwargs: Mapping[str, Any], seed: int,
             wrappers: Sequence[tuple[str, Mapping[str, Any]]] = ()) -> gym.Env:
    """Monitor-wrapped ``gym.make(env_id, **kwargs)`` (plain mappings: the env builds its configs)
    inside ``wrappers``, seeded."""
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(env_id, **kwargs)
    for path, wrapper_kwargs in wrappers:
        env = import_object(path, "env_wrapper")(env, **wrapper_kwargs)
    env = Monitor(env)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


# ----------------------------------------------------------------------------- validation sample


def sample_suite(direction: str, cases: Sequence[str], seeds: int) -> bm.Suite:
    """The validation cases ``direction/<name>`` for ``cases`` (names as in :data:`DEFAULT_CASES`)."""
    full = bm.get_suite("validation", seeds)
    by_name = {c.name: c for c in full.cases}
    picked = []
    for name in cases:
        key = name if name.startswith(f"{direction}/") else f"{direction}/{name}"
        if key not in by_name:
            names = sorted(n.split("/", 1)[1] for n in by_name if n.startswith(f"{direction}/"))
            raise ValueError(f"--cases: no validation case {key!r}; the {direction} cases are {', '.join(names)}")
        picked.append(by_name[key])
    if not picked:
        raise ValueError("--cases must name at least one case")
    return bm.Suite("validation", full.purpose, tuple(picked))


def direction_suite(direction: str, seeds: int) -> bm.Suite:
    """Every validation case of ``direction``."""
    full = bm.get_suite("validation", seeds)
    return bm.Suite("validation", full.purpose, tuple(c for c in full.cases if c.direction == direction))


def _episodes(report: Mapping, policy: str) -> dict[str, list[dict]]:
    return {case: data["episodes"] for case, data in report["policies"][policy]["cases"].items()}


def reference_episodes(suite: bm.Suite) -> dict[str, list[dict]]:
    """Per case, the conservative baseline's per-seed metrics (seed, rms_velocity_error_mm_s, ...)."""
    report = bm.run_suite({bm.REFERENCE_POLICY: bm.REFERENCE_POLICY}, suite, workers=1, progress=False,
                          resolver=RESOLVER, n_resamples=10)
    return _episodes(report, bm.REFERENCE_POLICY)


def suite_ratio(policy: Any, suite: bm.Suite, reference: Mapping[str, list[dict]]) -> dict[str, Any]:
    """``policy`` on ``suite``: the aggregate ratio to the reference episodes, terminations, per-case rms."""
    t0 = time.perf_counter()
    report = bm.run_suite({"agent": "agent"}, suite, workers=1, progress=False,
                          resolver=lambda spec, direction: policy, n_resamples=10)
    mine = _episodes(report, "agent")
    key = "rms_velocity_error_mm_s"
    pairs = []
    for case in suite.cases:
        ours, ref = mine[case.name], reference[case.name]
        if [e["seed"] for e in ours] != [e["seed"] for e in ref]:
            raise ValueError(f"case {case.name}: the reference was run on other seeds")
        pairs.append(([e[key] for e in ours], [e[key] for e in ref]))
    if all(np.isfinite(v).all() and min(v) > 0 for values in pairs for v in values):
        ratio = bm.ratio_geomean(pairs, BOOTSTRAP_RESAMPLES)
    else:  # an episode that ends before its evaluation window has no error to compare: no ratio
        ratio = {"mean": math.inf, "ci95": [math.inf, math.inf]}
    return {
        "ratio": ratio["mean"],
        "ratio_ci95": ratio["ci95"],
        "terminated_episodes": int(sum(e["terminated"] > 0 for eps in mine.values() for e in eps)),
        "rms_velocity_error_mm_s": {c: float(np.mean([e[key] for e in eps])) for c, eps in mine.items()},
        "eval_s": round(time.perf_counter() - t0, 2),
    }


# ----------------------------------------------------------------------------- one set-up


def build_model(setup: Setup, env, seed: int):
    """The SB3 or SBX model of ``setup`` on the vector env ``env`` (CPU)."""
    kwargs = copy.deepcopy(dict(setup.hyperparams))  # SB3 adds entries to policy_kwargs
    policy = kwargs.pop("policy", "MlpPolicy")
    if setup.library == "sb3":
        import stable_baselines3 as sb3

        cls = {"sac": sb3.SAC, "td3": sb3.TD3, "ppo": sb3.PPO}[setup.algo]
        return cls(policy, env, seed=seed, device="cpu", verbose=0, **kwargs)
    if setup.library == "sbx":
        import sbx

        cls = {"sac": sbx.SAC, "tqc": sbx.TQC, "crossq": sbx.CrossQ, "ppo": sbx.PPO}[setup.algo]
        return cls(policy, env, seed=seed, verbose=0, **kwargs)
    raise ValueError(f"setup.library must be 'sb3' or 'sbx', got {setup.library!r}")


def _stop_callback(evaluate, eval_every: int, eval_min_s: float, budget_s: float, on_policy: bool,
                   at_start: bool = False, target: float = 1.0):
    """An SB3 callback: evaluate every ``eval_every`` agent steps (and no sooner than
    ``eval_min_s`` training seconds after the last evaluation), stop below ratio ``target``
    (without a terminated episode) or at the budget.

    Training time is wall time since the start of ``learn`` minus the evaluations. An
    on-policy learner is evaluated at the start of a rollout (its policy has just been
    updated); an off-policy one after any env step. ``at_start``: evaluate the untrained
    policy too (at 0 steps; it may reach there, e.g. a residual on the reference itself).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtReference(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.evaluations: list[dict[str, Any]] = []
            self.reached: dict[str, Any] | None = None
            self.last = 0
            self.last_s = 0.0
            self.eval_s = 0.0
            self.t0 = time.perf_counter()
            self.stop = False
            self.learning_from: tuple[int, float] | None = None
            """(agent steps, training s) when learning started (after an off-policy learner's warm-up)."""

        def train_s(self) -> float:
            return time.perf_counter() - self.t0 - self.eval_s

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            if at_start:
                self.evaluate_now()

        def evaluate_now(self) -> dict[str, Any]:
            train_s = self.train_s()
            t = time.perf_counter()
            result = {"timesteps": int(self.num_timesteps), "train_s": round(train_s, 2),
                      "wall_s": round(t - self.t0, 2), **evaluate(self.model)}
            self.eval_s += time.perf_counter() - t
            self.last = self.num_timesteps
            self.last_s = train_s
            self.evaluations.append(result)
            print(f"  {self.num_timesteps:>8d} steps {train_s:7.1f} s: ratio {result['ratio']:.3f}, "
                  f"{result['terminated_episodes']} terminated, eval {result['eval_s']:.1f} s", flush=True)
            if self.reached is None and result["ratio"] < target and result["terminated_episodes"] == 0:
                self.reached = result
                self.stop = True
            return result

        def due(self) -> bool:
            return self.num_timesteps - self.last >= eval_every and self.train_s() - self.last_s >= eval_min_s

        def _on_rollout_start(self) -> None:
            if on_policy and self.due():
                self.evaluate_now()

        def _on_step(self) -> bool:
            if self.learning_from is None and self.num_timesteps >= getattr(self.model, "learning_starts", 0):
                self.learning_from = (int(self.num_timesteps), self.train_s())
            if not on_policy and self.due():
                self.evaluate_now()
            if self.train_s() >= budget_s:
                self.stop = True
            return not self.stop

    return StopAtReference()


def agent_policy(setup: Setup, model: Any, direction: str) -> Any:
    """``model`` behind :class:`agents.AgentPolicy` for the 1 ms env: the set-up's action repeat,
    and the residual baseline and observation entries of its wrappers."""
    from agents.residual import AgentPolicy

    kwargs: dict[str, Any] = {"action_repeat": int(setup.env_kwargs.get("action_repeat", 1)), "name": setup.name}
    for path, wrapper_kwargs in setup.wrappers:
        if path == RESIDUAL_WRAPPER:
            kwargs.update(residual=wrapper_kwargs["baseline"], residual_scale=wrapper_kwargs.get("residual_scale", 0.1),
                          action_repeat=int(wrapper_kwargs.get("action_repeat", 1)), direction=direction)
        elif path == OBSERVATION_WRAPPER:
            kwargs["observation_keys"] = list(wrapper_kwargs["keys"])
        else:
            raise ValueError(f"set-up {setup.name}: no evaluation replay for the wrapper {path}")
    return AgentPolicy(model, **kwargs)


def run_setup(setup: Setup, plan: Mapping[str, Any]) -> dict[str, Any]:
    """Train ``setup`` as ``plan`` says (see :func:`make_plan`); its result row."""
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    if setup.threads is not None:
        torch.set_num_threads(setup.threads)
    env_id, direction = plan["env_id"], ENV_IDS[plan["env_id"]]
    sample = sample_suite(direction, plan["cases"], plan["eval_seeds"])

    def evaluate(model) -> dict[str, Any]:
        return suite_ratio(agent_policy(setup, model, direction), sample, plan["reference"]["sample"])

    env = DummyVecEnv([functools.partial(make_env, env_id, setup.env_kwargs, plan["seed"] + rank, setup.wrappers)
                       for rank in range(setup.n_envs)])
    env.seed(plan["seed"])
    t_build = time.perf_counter()
    model = build_model(setup, env, plan["seed"])
    build_s = time.perf_counter() - t_build
    callback = _stop_callback(evaluate, plan["eval_every"], plan["eval_min_s"], plan["budget_s"], setup.on_policy,
                              plan.get("eval_at_start", False), plan.get("target", 1.0))
    model.learn(10**9, callback=callback, progress_bar=False)
    train_s = callback.train_s()
    steps = int(model.num_timesteps)
    if callback.reached is None and (not callback.evaluations or callback.evaluations[-1]["timesteps"] != steps):
        callback.evaluate_now()  # (a policy that reached is the one evaluated: it stops within that rollout)
    env.close()
    final = None
    if plan["final_seeds"]:
        final = suite_ratio(agent_policy(setup, model, direction),
                            direction_suite(direction, plan["final_seeds"]), plan["reference"]["final"])
    learning_steps, learning_s = callback.learning_from or (steps, train_s)
    learning_rate = (steps - learning_steps) / (train_s - learning_s) if train_s > learning_s else math.nan
    valid = [e for e in callback.evaluations if e["terminated_episodes"] == 0]
    best = min(valid or callback.evaluations, key=lambda e: e["ratio"])
    reached = callback.reached
    return {
        "setup": setup.name, "what": setup.what, "library": setup.library, "algo": setup.algo,
        "n_envs": setup.n_envs, "hyperparams": _plain(setup.hyperparams), "env_kwargs": _plain(setup.env_kwargs),
        "wrappers": _plain(setup.wrappers),
        "torch_threads": torch.get_num_threads(), "build_s": round(build_s, 2),
        "train_s": round(train_s, 1), "timesteps": steps,
        "steps_per_s": steps / train_s if train_s > 0 else math.nan,
        "learning_steps_per_s": learning_rate,
        "learning_starts": learning_steps,
        "reached": reached is not None,
        "reached_timesteps": reached["timesteps"] if reached else None,
        "reached_train_s": reached["train_s"] if reached else None,
        "reached_wall_s": reached["wall_s"] if reached else None,
        "best_ratio": best["ratio"], "best_ratio_timesteps": best["timesteps"],
        "final_sample_ratio": callback.evaluations[-1]["ratio"],
        "final_validation": final,
        "eval_s_total": round(callback.eval_s, 1),
        "evaluations": callback.evaluations,
    }


def _plain(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


# ----------------------------------------------------------------------------- vector-env overhead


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


def make_plan(env_id: str, *, cases: Sequence[str] | None = None, eval_seeds: int = 2, final_seeds: int = 3,
              eval_every: int = 2500, eval_min_s: float = 15.0, eval_at_start: bool = False, target: float = 1.0,
              budget_s: float = 300.0, seed: int = 0, with_reference: bool = True) -> dict[str, Any]:
    """What every set-up's process needs: env, sample, reference episodes (unless not
    ``with_reference``), budget (the script's options of the same names)."""
    direction = ENV_IDS[env_id]
    sample = sample_suite(direction, list(cases or DEFAULT_CASES[direction]), eval_seeds)
    reference: dict[str, Any] = {}
    if with_reference:
        t0 = time.perf_counter()
        reference["sample"] = reference_episodes(sample)
        if final_seeds:
            reference["final"] = reference_episodes(direction_suite(direction, final_seeds))
        print(f"conservative reference: {time.perf_counter() - t0:.1f} s", flush=True)
    return {"env_id": env_id, "env_kwargs": plain_env_kwargs(env_id), "cases": [c.name for c in sample.cases],
            "eval_seeds": eval_seeds, "final_seeds": final_seeds, "eval_every": eval_every,
            "eval_min_s": eval_min_s, "eval_at_start": eval_at_start, "target": target,
            "budget_s": budget_s, "seed": seed, "reference": reference}


