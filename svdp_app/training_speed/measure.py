"""One training set-up trained to the stopping criterion, and its final validation.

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


def reference_episodes(suite: bm.Suite, policy: str = bm.REFERENCE_POLICY) -> dict[str, list[dict]]:
    """Per case, a baseline's per-seed metrics (seed, rms_velocity_error_mm_s, ...); default the conservative set."""
    report = bm.run_suite({policy: policy}, suite, workers=1, progress=False, resolver=RESOLVER, n_resamples=10)
    return _episodes(report, policy)


def _ratio(suite: bm.Suite, mine: Mapping[str, list[dict]], reference: Mapping[str, list[dict]]) -> dict[str, Any]:
    """The aggregate ratio of ``mine`` to ``reference`` (same seeds), inf where an error is missing."""
    key = "rms_velocity_error_mm_s"
    pairs = []
    for case in suite.cases:
        ours, ref = mine[case.name], reference[case.name]
        if [e["seed"] for e in ours] != [e["seed"] for e in ref]:
            raise ValueError(f"case {case.name}: the reference was run on other seeds")
        pairs.append(([e[key] for e in ours], [e[key] for e in ref]))
    if all(np.isfinite(v).all() and min(v) > 0 for values in pairs for v in values):
        return bm.ratio_geomean(pairs, BOOTSTRAP_RESAMPLES)
    return {"mean": math.inf, "ci95": [math.inf, math.inf]}  # an episode ended before its window: no ratio


def suite_ratio(policy: Any, suite: bm.Suite, reference: Mapping[str, list[dict]],
                hp_reference: Mapping[str, list[dict]] | None = None) -> dict[str, Any]:
    """``policy`` on ``suite``: the aggregate ratio to the reference episodes (and, given
    ``hp_reference``, to the high-performance set's: ``hp_ratio``), terminations, per-case rms."""
    t0 = time.perf_counter()
    report = bm.run_suite({"agent": "agent"}, suite, workers=1, progress=False,
                          resolver=lambda spec, direction: policy, n_resamples=10)
    mine = _episodes(report, "agent")
    ratio = _ratio(suite, mine, reference)
    key = "rms_velocity_error_mm_s"
    out = {
        "ratio": ratio["mean"],
        "ratio_ci95": ratio["ci95"],
        "terminated_episodes": int(sum(e["terminated"] > 0 for eps in mine.values() for e in eps)),
        "rms_velocity_error_mm_s": {c: float(np.mean([e[key] for e in eps])) for c, eps in mine.items()},
    }
    if hp_reference is not None:
        out["hp_ratio"] = _ratio(suite, mine, hp_reference)["mean"]
    out["eval_s"] = round(time.perf_counter() - t0, 2)
    return out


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
                   at_start: bool = False, target: float = 1.0, until_hp: bool = False):
    """An SB3 callback: evaluate every ``eval_every`` agent steps (and no sooner than
    ``eval_min_s`` training seconds after the last evaluation), stop below ratio ``target``
    (without a terminated episode) or at the budget.

    Training time is wall time since the start of ``learn`` minus the evaluations. An
    on-policy learner is evaluated at the start of a rollout (its policy has just been
    updated); an off-policy one after any env step. ``at_start``: evaluate the untrained
    policy too (at 0 steps; it may reach there, e.g. a residual on the reference itself).
    ``until_hp``: go on past the conservative bar until the ratio to the high-performance set
    (``hp_ratio``) is below 1 too. CPU time of this process is counted as wall time is.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtReference(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.evaluations: list[dict[str, Any]] = []
            self.reached: dict[str, Any] | None = None
            self.reached_hp: dict[str, Any] | None = None
            self.c0 = time.process_time()
            self.eval_cpu_s = 0.0
            self.last = 0
            self.last_s = 0.0
            self.eval_s = 0.0
            self.t0 = time.perf_counter()
            self.stop = False
            self.learning_from: tuple[int, float] | None = None
            """(agent steps, training s) when learning started (after an off-policy learner's warm-up)."""

        def train_s(self) -> float:
            return time.perf_counter() - self.t0 - self.eval_s

        def train_cpu_s(self) -> float:
            return time.process_time() - self.c0 - self.eval_cpu_s

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self.c0 = time.process_time()
            if at_start:
                self.evaluate_now()

        def evaluate_now(self) -> dict[str, Any]:
            train_s = self.train_s()
            t, c = time.perf_counter(), time.process_time()
            result = {"timesteps": int(self.num_timesteps), "train_s": round(train_s, 2),
                      "train_cpu_s": round(self.train_cpu_s(), 2), "wall_s": round(t - self.t0, 2),
                      **evaluate(self.model)}
            self.eval_s += time.perf_counter() - t
            self.eval_cpu_s += time.process_time() - c
            self.last = self.num_timesteps
            self.last_s = train_s
            self.evaluations.append(result)
            print(f"  {self.num_timesteps:>8d} steps {train_s:7.1f} s: ratio {result['ratio']:.3f}, "
                  f"{result['terminated_episodes']} terminated, eval {result['eval_s']:.1f} s", flush=True)
            clean = result["terminated_episodes"] == 0
            if self.reached is None and result["ratio"] < target and clean:
                self.reached = result
            if self.reached_hp is None and result.get("hp_ratio", math.inf) < 1.0 and clean:
                self.reached_hp = result
            self.stop = self.stop or (self.reached_hp if until_hp else self.reached) is not None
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
        return suite_ratio(agent_policy(setup, model, direction), sample, plan["reference"]["sample"],
                           plan["reference"].get("sample_hp"))

    env_only = None
    if setup.vec_env == "batched":
        from agents.batched import batched_training_env
        from agents.config import build_env_kwargs

        from .overhead import batched_env_rate

        env = batched_training_env(env_id, setup.n_envs, build_env_kwargs(dict(setup.env_kwargs)), setup.wrappers)
        env.seed(plan["seed"])
        env_only = batched_env_rate(env, plan.get("env_rate_s", 5.0), plan["seed"])
    else:
        env = DummyVecEnv([functools.partial(make_env, env_id, setup.env_kwargs, plan["seed"] + rank, setup.wrappers)
                           for rank in range(setup.n_envs)])
    env.seed(plan["seed"])
    t_build = time.perf_counter()
    model = build_model(setup, env, plan["seed"])
    build_s = time.perf_counter() - t_build
    callback = _stop_callback(evaluate, plan["eval_every"], plan["eval_min_s"], plan["budget_s"], setup.on_policy,
                              plan.get("eval_at_start", False), plan.get("target", 1.0), plan.get("until_hp", False))
    model.learn(10**9, callback=callback, progress_bar=False)
    train_s = callback.train_s()
    train_cpu_s = callback.train_cpu_s()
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
        "vec_env": setup.vec_env, "train_cpu_s": round(train_cpu_s, 1),
        "steps_per_s": steps / train_s if train_s > 0 else math.nan,
        "steps_per_cpu_s": steps / train_cpu_s if train_cpu_s > 0 else math.nan,
        "env_only": env_only,
        "learning_steps_per_s": learning_rate,
        "learning_starts": learning_steps,
        "reached": reached is not None,
        "reached_timesteps": reached["timesteps"] if reached else None,
        "reached_train_s": reached["train_s"] if reached else None,
        "reached_wall_s": reached["wall_s"] if reached else None,
        "reached_hp": callback.reached_hp is not None,
        "reached_hp_timesteps": callback.reached_hp["timesteps"] if callback.reached_hp else None,
        "reached_hp_train_s": callback.reached_hp["train_s"] if callback.reached_hp else None,
        "best_ratio": best["ratio"], "best_ratio_timesteps": best["timesteps"],
        "final_sample_ratio": callback.evaluations[-1]["ratio"],
        "final_validation": final,
        "eval_s_total": round(callback.eval_s, 1),
        "evaluations": callback.evaluations,
    }


def _plain(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def make_plan(env_id: str, *, cases: Sequence[str] | None = None, eval_seeds: int = 2, final_seeds: int = 3,
              eval_every: int = 2500, eval_min_s: float = 15.0, eval_at_start: bool = False, target: float = 1.0,
              budget_s: float = 300.0, seed: int = 0, with_reference: bool = True,
              until_hp: bool = False) -> dict[str, Any]:
    """What every set-up's process needs: env, sample, reference episodes (unless not
    ``with_reference``: the conservative and the high-performance set's), budget (the script's
    options of the same names)."""
    direction = ENV_IDS[env_id]
    sample = sample_suite(direction, list(cases or DEFAULT_CASES[direction]), eval_seeds)
    reference: dict[str, Any] = {}
    if with_reference:
        t0 = time.perf_counter()
        reference["sample"] = reference_episodes(sample)
        reference["sample_hp"] = reference_episodes(sample, "blended" if direction == "full" else "high_performance")
        if final_seeds:
            reference["final"] = reference_episodes(direction_suite(direction, final_seeds))
        print(f"conservative reference: {time.perf_counter() - t0:.1f} s", flush=True)
    return {"env_id": env_id, "env_kwargs": plain_env_kwargs(env_id), "cases": [c.name for c in sample.cases],
            "eval_seeds": eval_seeds, "final_seeds": final_seeds, "eval_every": eval_every,
            "eval_min_s": eval_min_s, "eval_at_start": eval_at_start, "target": target,
            "budget_s": budget_s, "seed": seed, "until_hp": until_hp, "reference": reference}


