"""Wall time to reach the conservative baseline's validation aggregate, per training set-up.

Training on this machine is bound by the learner, not by the simulator, so the set-up that
gets a policy past the conservative baseline soonest is a matter of update ratio, threads,
vectorisation and library. Every set-up trains on the chosen id with ``trajectory="random",
randomize=True, sensor_noise=True``. All but the first are plain RL on the env of the shipped
plain-SAC agents (``env_kwargs`` of ``agents/trained/sac_<id>.json``: 5 ms agent step, their
reward scale), so that they differ only in learner; the first is the project's current
``sac.yaml`` in full, residual wrappers and its own env kwargs included.

Every ``--eval-every`` agent steps (and no sooner than ``--eval-min-s`` training seconds after
the last evaluation) the deterministic policy runs on a fixed sample of the validation suite
(``--cases``, ``--eval-seeds`` seeds per stochastic case); the evaluation time is not counted
as training time. Its aggregate is the geometric mean over the sample's cases of its rms
velocity error over the conservative baseline's on the same seeds
(:func:`svdp_gym.protocol.ratio_geomean`); the conservative figures are computed once. A
set-up *reaches* the conservative aggregate at the first evaluation with a ratio below 1
(``--target``) and no terminated episode, and stops there, or at ``--budget-s`` seconds of
training (``--eval-at-start`` evaluates the untrained policy too). Its last policy then runs
on every validation case of the id (``--final-seeds`` seeds per stochastic case): the final
validation ratio.

Set-ups (``--setups``; each runs in its own process, one after the other; the hyperparameter
files are read once, at the start, so that an edit during a run cannot split it):

* ``sb3_sac_project``: SB3 SAC with ``agents/hyperparams/sac.yaml`` as train.py reads it
  (its ``env_kwargs`` and ``env_wrapper``: see that file), 1 torch thread as train.py;
* ``sb3_sac_yaml_args``: SB3 SAC with the algorithm arguments of ``sac.yaml`` on the plain env;
* ``sb3_sac_shipped``: SB3 SAC with the hyperparameters of the shipped plain-SAC agents
  (``hyperparams`` of their json; 1 gradient step of batch 256 per agent step);
* ``sb3_sac_ratio_1thread`` / ``sb3_sac_ratio_threads``: the shipped ones with a quarter of
  the gradient steps per agent step (train_freq 8, gradient_steps 2) on a batch of 512,
  with 1 torch thread / torch's default thread count;
* ``sb3_ppo_16envs``: SB3 PPO with the algorithm arguments of ``ppo.yaml`` on 16 plain envs
  in a DummyVecEnv, 256 steps per env per rollout, batch 512;
* ``sbx_sac`` / ``sbx_tqc`` / ``sbx_crossq``: the JAX port (``sbx-rl``) with the algorithm
  arguments of ``sac.yaml`` (CrossQ: learning rate 1e-3, no target network, a 512-wide
  critic). They run under ``--sbx-python`` (default: this interpreter), e.g. a separate
  venv; where sbx does not import there the row says so.

Before the set-ups the per-env cost of the vector envs is measured (random actions, agent
steps of the plain env): the bare env, a DummyVecEnv of 1, 8 and 16 Monitor-wrapped envs and
a SubprocVecEnv of 2.

    nice -n 10 python benchmarks/training_speed.py --budget-s 130 --eval-seeds 1 --final-seeds 1
    python benchmarks/training_speed.py --setups sb3_sac_shipped --budget-s 20 --out /tmp/ts

Writes ``OUT/training_speed.json`` and ``OUT/training_speed.md`` (default
``runs/training_speed/``) and prints the table.
"""
from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import importlib
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np

import svdp_gym  # noqa: F401  (registers the ids)
from svdp_gym import protocol as bm
from svdp_gym.constants import ENV_ID_OF, ENV_IDS

DEFAULT_OUT = Path("runs") / "training_speed"
TRAINING_CONDITIONS = {"trajectory": "random", "randomize": True, "sensor_noise": True}
DEFAULT_CASES = {
    "positive": ("thesis_quintic/both", "thesis_ramp/nominal", "half_shifted_0.6x/both", "fast_1.04x/nominal"),
    "negative": ("thesis_quintic/both", "thesis_ramp/nominal", "half_shifted_0.6x/both", "fast_1.04x/nominal"),
    "full": ("thesis_quintic/both", "thesis_ramp/nominal", "sinusoid/both", "multi_segment/nominal"),
}
"""Validation cases (without the direction prefix) of the stopping criterion, per direction."""
REFERENCE_RESOLVER = "agents.benchmark:resolve_policy"
AGENTS_DIR = Path(__file__).resolve().parent.parent / "agents"
HYPERPARAMS_DIR = AGENTS_DIR / "hyperparams"
SHIPPED_DIR = AGENTS_DIR / "trained" / "legacy"
RESIDUAL_WRAPPER = "agents.residual.ResidualWrapper"
OBSERVATION_SUBSET = "agents.residual.ObservationSubset"
BOOTSTRAP_RESAMPLES = 500
OVERHEAD_ENV_COUNTS = (1, 8, 16)
OVERHEAD_SUBPROC_ENVS = 2
CHILD_GRACE_S = 600.0
"""Seconds a set-up's process may run beyond ``2 * budget`` (evaluations, JIT, final suite)."""


@dataclass(frozen=True)
class Setup:
    """One training configuration: library, algorithm, constructor kwargs, envs, torch threads."""

    name: str
    library: str
    algo: str
    what: str
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Plain kwargs of ``gym.make``."""
    wrappers: tuple[tuple[str, Mapping[str, Any]], ...] = ()
    """(class path, kwargs) applied in order around the env (the zoo's ``env_wrapper``)."""
    n_envs: int = 1
    threads: int | None = 1
    """torch threads; None keeps torch's default."""

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> "Setup":
        """The inverse of ``dataclasses.asdict`` through JSON (lists back to tuples)."""
        return cls(**{**data, "wrappers": tuple((path, dict(kw)) for path, kw in data.get("wrappers", ()))})

    @property
    def on_policy(self) -> bool:
        return self.algo == "ppo"


NON_CONSTRUCTOR_KEYS = ("n_timesteps", "n_envs", "env_kwargs", "residual", "residual_scale", "action_noise",
                        "eval_freq", "eval_episodes", "checkpoint_freq", "normalize", "env_wrapper", "callback",
                        "frame_stack", "noise_type", "noise_std")
"""Keys of the hyperparameter files that are not algorithm arguments (both the project's older
schema and rl-baselines3-zoo's); residual wrappers and action noise are left out on purpose."""


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def hyperparams_entry(algo: str, env_id: str) -> dict[str, Any]:
    """The entry of ``env_id`` in ``agents/hyperparams/<algo>.yaml`` over its ``default`` entry.

    Read here rather than through the training package, whose schema is being moved to
    rl-baselines3-zoo's: this reads both (a per-id override of ``default``, or a complete
    per-id entry).
    """
    import yaml

    path = HYPERPARAMS_DIR / f"{algo}.yaml"
    table = yaml.safe_load(path.read_text()) or {}
    default, entry = table.get("default") or {}, table.get(env_id) or {}
    if not isinstance(default, dict) or not isinstance(entry, dict):
        raise ValueError(f"{path}: the entries of 'default' and {env_id!r} must be mappings")
    return _merge(default, entry)


def _yaml(algo: str, env_id: str) -> dict[str, Any]:
    """The algorithm arguments of :func:`hyperparams_entry`.

    A zoo-style ``policy_kwargs`` string (``"dict(net_arch=[64, 64])"``) becomes its dict and
    a ``lin_<x>`` learning rate its initial value (the budget here is open-ended, so SB3's
    progress would stay at ~1 anyway).
    """
    out = {k: v for k, v in hyperparams_entry(algo, env_id).items() if k not in NON_CONSTRUCTOR_KEYS}
    if isinstance(out.get("policy_kwargs"), str):
        out["policy_kwargs"] = eval(out["policy_kwargs"], {"__builtins__": {}}, {"dict": dict})  # noqa: S307
    rate = out.get("learning_rate")
    if isinstance(rate, str):
        out["learning_rate"] = float(rate[4:] if rate.startswith("lin_") else rate)
    return out


def env_wrappers(value: Any) -> tuple[tuple[str, dict[str, Any]], ...]:
    """The zoo's ``env_wrapper`` (a class path, ``{path: kwargs}``, or a list of them) as pairs,
    parsed as train.py parses it."""
    from agents.config import class_entries

    return tuple(class_entries(value or None, "env_wrapper"))


def shipped_sac(env_id: str) -> dict[str, Any]:
    """``env_kwargs`` and ``hyperparams`` of the shipped plain-SAC agent of ``env_id``."""
    path = SHIPPED_DIR / f"sac_{env_id.split('/')[-1]}.json"
    meta = json.loads(path.read_text())
    if meta.get("residual"):
        raise ValueError(f"{path} is not a plain-RL agent (residual {meta['residual']!r})")
    hyperparams = json.loads(json.dumps(meta["hyperparams"]))
    hyperparams.get("policy_kwargs", {}).pop("use_sde", None)  # SB3's own addition on save
    return {"env_kwargs": meta["env_kwargs"], "hyperparams": hyperparams}


def plain_env_kwargs(env_id: str) -> dict[str, Any]:
    """The plain-RL training env: the shipped SAC agent's ``env_kwargs`` and :data:`TRAINING_CONDITIONS`."""
    return {**shipped_sac(env_id)["env_kwargs"], **TRAINING_CONDITIONS}


def setups(env_id: str) -> dict[str, Setup]:
    """The benchmarked set-ups, with the hyperparameter files read now."""
    plain = plain_env_kwargs(env_id)
    project = hyperparams_entry("sac", env_id)
    project_env = dict(project.get("env_kwargs") or {})
    sac = _yaml("sac", env_id)
    shipped = shipped_sac(env_id)["hyperparams"]
    ratio = {**shipped, "train_freq": 8, "gradient_steps": 2, "batch_size": 512}
    ratio_what = "train_freq 8, gradient_steps 2, batch 512"
    ppo = {**_yaml("ppo", env_id), "n_steps": 256, "batch_size": 512}
    sbx_sac = {k: v for k, v in sac.items() if k != "policy"}
    crossq = {k: v for k, v in sbx_sac.items() if k != "tau"}
    crossq.update(learning_rate=1e-3, policy_kwargs={**crossq.get("policy_kwargs", {}),
                                                     "net_arch": {"pi": [256, 256], "qf": [512, 512]}})

    def args(hp: Mapping[str, Any]) -> str:
        net = (hp.get("policy_kwargs") or {}).get("net_arch")
        return (f"net {net}, lr {hp.get('learning_rate')}, gamma {hp.get('gamma')}, batch {hp.get('batch_size')}, "
                f"train_freq {hp.get('train_freq')}, gradient_steps {hp.get('gradient_steps')}")

    wrappers = env_wrappers(project.get("env_wrapper"))
    wrapped = " + ".join(path.rsplit(".", 1)[-1] for path, _ in wrappers) or "no wrapper"
    out = [
        Setup("sb3_sac_project", "sb3", "sac", f"SB3 SAC, sac.yaml in full ({wrapped}; {args(sac)}), 1 thread",
              sac, project_env, wrappers),
        Setup("sb3_sac_yaml_args", "sb3", "sac", f"SB3 SAC, plain env, sac.yaml's arguments ({args(sac)}), 1 thread",
              sac, plain),
        Setup("sb3_sac_shipped", "sb3", "sac", f"SB3 SAC, plain env, shipped agents' ({args(shipped)}), 1 thread",
              shipped, plain),
        Setup("sb3_sac_ratio_1thread", "sb3", "sac", f"SB3 SAC, plain env, shipped with {ratio_what}, 1 thread",
              ratio, plain),
        Setup("sb3_sac_ratio_threads", "sb3", "sac", f"SB3 SAC, plain env, shipped with {ratio_what}, "
              "torch default threads", ratio, plain, threads=None),
        Setup("sb3_ppo_16envs", "sb3", "ppo", "SB3 PPO, plain env x 16 (DummyVecEnv), ppo.yaml's arguments "
              f"(net {(ppo.get('policy_kwargs') or {}).get('net_arch')}, gamma {ppo.get('gamma')}), "
              "n_steps 256, batch 512", ppo, plain, n_envs=16),
        Setup("sbx_sac", "sbx", "sac", "SBX SAC, plain env, sac.yaml's arguments", sbx_sac, plain),
        Setup("sbx_tqc", "sbx", "tqc", "SBX TQC, plain env, sac.yaml's arguments", sbx_sac, plain),
        Setup("sbx_crossq", "sbx", "crossq", "SBX CrossQ, plain env, sac.yaml's arguments, lr 1e-3, critic 512x512",
              crossq, plain),
    ]
    return {s.name: s for s in out}


def env_id_of(env: str) -> str:
    """A registered SvDP id from an id or a direction name."""
    if env in ENV_IDS:
        return env
    if env in ENV_ID_OF:
        return ENV_ID_OF[env]
    raise ValueError(f"--env must be one of {sorted(ENV_IDS)} or a direction {sorted(ENV_ID_OF)}, got {env!r}")


def _import(path: str) -> Any:
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name)


def make_env(env_id: str, kwargs: Mapping[str, Any], seed: int,
             wrappers: Sequence[tuple[str, Mapping[str, Any]]] = ()) -> gym.Env:
    """Monitor-wrapped ``gym.make(env_id, **kwargs)`` (plain mappings: the env builds its configs)
    inside ``wrappers``, seeded."""
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(env_id, **kwargs)
    for path, wrapper_kwargs in wrappers:
        env = _import(path)(env, **wrapper_kwargs)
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
                          resolver=REFERENCE_RESOLVER, n_resamples=10)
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
        elif path == OBSERVATION_SUBSET:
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


# ----------------------------------------------------------------------------- the run


def make_plan(args: argparse.Namespace, with_reference: bool = True) -> dict[str, Any]:
    """What every set-up's process needs: env, sample, reference episodes (unless not
    ``with_reference``), budget."""
    env_id = env_id_of(args.env)
    direction = ENV_IDS[env_id]
    cases = list(args.cases or DEFAULT_CASES[direction])
    sample = sample_suite(direction, cases, args.eval_seeds)
    reference: dict[str, Any] = {}
    if with_reference:
        t0 = time.perf_counter()
        reference["sample"] = reference_episodes(sample)
        if args.final_seeds:
            reference["final"] = reference_episodes(direction_suite(direction, args.final_seeds))
        print(f"conservative reference: {time.perf_counter() - t0:.1f} s", flush=True)
    return {"env_id": env_id, "env_kwargs": plain_env_kwargs(env_id), "cases": [c.name for c in sample.cases],
            "eval_seeds": args.eval_seeds, "final_seeds": args.final_seeds, "eval_every": args.eval_every,
            "eval_min_s": args.eval_min_s, "eval_at_start": args.eval_at_start,
            "target": args.target,
            "budget_s": args.budget_s, "seed": args.seed, "reference": reference}


def _child(args: argparse.Namespace) -> int:
    plan = json.loads(Path(args.plan).read_text())
    result = run_setup(Setup.from_plain(plan["setups"][args.child]), plan)
    Path(args.result).write_text(json.dumps(result, indent=1, allow_nan=True) + "\n")
    return 0


def _sbx_available(python: str) -> str | None:
    """None when ``python`` imports sbx, else the reason."""
    probe = subprocess.run([python, "-c", "import sbx"], capture_output=True, text=True)
    return None if probe.returncode == 0 else (probe.stderr.strip().splitlines() or ["import sbx failed"])[-1]


def run_in_process(setup: Setup, python: str, plan_path: Path, result_path: Path, budget_s: float) -> dict[str, Any]:
    """``setup`` in a fresh ``python`` process; its row, or a row with ``error``."""
    command = [python, os.path.abspath(__file__), "--child", setup.name, "--plan", str(plan_path),
               "--result", str(result_path)]
    base = {"setup": setup.name, "what": setup.what, "library": setup.library, "algo": setup.algo,
            "n_envs": setup.n_envs}
    if setup.library == "sbx":
        missing = _sbx_available(python)
        if missing:
            return {**base, "error": f"sbx does not import under {python}: {missing}"}
    try:
        done = subprocess.run(command, timeout=2 * budget_s + CHILD_GRACE_S)
    except subprocess.TimeoutExpired:
        return {**base, "error": f"set-up process ran past {2 * budget_s + CHILD_GRACE_S:.0f} s"}
    if done.returncode != 0 or not result_path.is_file():
        return {**base, "error": f"set-up process exited with {done.returncode}"}
    return json.loads(result_path.read_text())


def machine_state() -> dict[str, Any]:
    """Load average, cores, niceness and the installed versions (of this interpreter's packages)."""
    from importlib import metadata

    state: dict[str, Any] = {"load_average": [round(x, 2) for x in os.getloadavg()], "cpus": os.cpu_count(),
                             "nice": os.nice(0), "python": platform.python_version()}
    for package in ("torch", "stable-baselines3", "gymnasium", "numpy", "sbx-rl", "jax"):
        try:
            state[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            state[package] = None
    return state


def _reach_cell(row: Mapping[str, Any]) -> str:
    if row.get("error"):
        return "error"
    if row["reached"]:
        return f"{row['reached_timesteps']} steps, {row['reached_train_s']:.0f} s"
    return f"not reached in {row['train_s']:.0f} s (best {row['best_ratio']:.3f} at {row['best_ratio_timesteps']})"


def markdown(report: Mapping[str, Any]) -> str:
    """The side-by-side table and the vector-env overhead table."""
    from svdp_gym.protocol.rollout import format_table

    rows = []
    for row in report["setups"]:
        if row.get("error"):
            rows.append({"setup": row["setup"], "what": row["what"], "reach": "error: " + row["error"]})
            continue
        final = row["final_validation"]
        rows.append({
            "setup": row["setup"], "what": row["what"], "sps": row["learning_steps_per_s"],
            "reach": _reach_cell(row), "steps": str(row["timesteps"]),
            "sample": row["final_sample_ratio"],
            "final": (f"{final['ratio']:.3f}" + (" [{:.3f}, {:.3f}]".format(*final["ratio_ci95"])
                                                  if final["ratio_ci95"][0] < final["ratio_ci95"][1] else "")
                      + (f", {final['terminated_episodes']} terminated" if final["terminated_episodes"] else "")
                      if final else "-"),
        })
    columns = [("setup", "set-up"), ("what", "configuration"), ("sps", "agent steps/s while learning"),
               ("reach", f"to reach ratio < {report.get('target', 1.0):g} (steps, training s)"),
               ("steps", "steps trained"), ("sample", "last sample ratio"), ("final", "final validation ratio [95 %]")]
    lines = [format_table(rows, columns, floatfmt={"sps": ".0f", "sample": ".3f"})] if rows else []
    overhead = report.get("vec_env_overhead")
    if overhead:
        bare = overhead["bare_env"]
        rows = [{"env": k, "us": v, "extra": v - bare} for k, v in overhead.items()]
        lines += [""] * bool(lines) + [format_table(rows, [("env", "env"), ("us", "us per agent step"),
                                                          ("extra", "over the bare env [us]")], floatfmt=".0f")]
    return "\n".join(lines) + "\n"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default=ENV_ID_OF["positive"], help="env id or direction (default the positive id)")
    p.add_argument("--setups", nargs="*", default=None, metavar="NAME",
                   help="set-ups to run, in this order (default all: see the module docstring; none: only the "
                        "vector-env overhead)")
    p.add_argument("--budget-s", type=float, default=300.0, help="training seconds per set-up (default 300)")
    p.add_argument("--eval-every", type=int, default=2500, help="agent steps between evaluations (default 2500)")
    p.add_argument("--target", type=float, default=1.0,
                   help="stop below this ratio to the conservative baseline (default 1: its aggregate)")
    p.add_argument("--eval-at-start", action="store_true", help="evaluate the untrained policy too (at 0 steps)")
    p.add_argument("--eval-min-s", type=float, default=15.0,
                   help="training seconds at least between two evaluations, which bounds their number for the "
                        "fast set-ups (default 15)")
    p.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                   help="validation cases of the stopping criterion, e.g. thesis_quintic/both "
                        "(default: " + ", ".join(DEFAULT_CASES["positive"]) + " or the id's equivalents)")
    p.add_argument("--eval-seeds", type=int, default=2, help="seeds per stochastic sample case (default 2)")
    p.add_argument("--final-seeds", type=int, default=3,
                   help="seeds per stochastic case of the final validation on all the id's cases; 0 skips it "
                        "(default 3)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--overhead-steps", type=int, default=3000,
                   help="agent steps of each vector-env overhead measurement; 0 skips it (default 3000)")
    p.add_argument("--overhead-repeats", type=int, default=3,
                   help="timed blocks per vector-env configuration, the fastest counts (default 3)")
    p.add_argument("--sbx-python", default=sys.executable, help="interpreter of the sbx set-ups (default this one)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--plan", default=None, help=argparse.SUPPRESS)
    p.add_argument("--result", default=None, help=argparse.SUPPRESS)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.child:
        return _child(args)
    try:
        env_id = env_id_of(args.env)
    except ValueError as exc:
        parser().error(str(exc))
    available = setups(env_id)
    names = list(available) if args.setups is None else args.setups
    unknown = [n for n in names if n not in available]
    if unknown:
        parser().error(f"unknown set-up(s) {', '.join(unknown)}; choose from {', '.join(available)}")
    if (args.budget_s <= 0 or args.eval_every < 1 or args.eval_seeds < 1 or args.final_seeds < 0
            or args.overhead_steps < 0 or args.eval_min_s < 0 or args.overhead_repeats < 1 or not args.target > 0):
        parser().error("--budget-s and --target must be > 0, --eval-every, --eval-seeds and --overhead-repeats >= 1, "
                       "--final-seeds, --eval-min-s and --overhead-steps >= 0")
    try:
        sample_suite(ENV_IDS[env_id], args.cases or DEFAULT_CASES[ENV_IDS[env_id]], 1)
    except ValueError as exc:
        parser().error(str(exc))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    report: dict[str, Any] = {"command": shlex.join([sys.executable, *sys.argv]), "machine_start": machine_state()}
    plan = make_plan(args, with_reference=bool(names))
    plan["setups"] = {name: dataclasses.asdict(available[name]) for name in names}
    if args.overhead_steps:
        report["vec_env_overhead"] = vec_env_overhead(env_id, plan["env_kwargs"], args.overhead_steps,
                                                      args.overhead_repeats, args.seed)
        print("vector-env overhead [us per agent step]: "
              + ", ".join(f"{k} {v:.0f}" for k, v in report["vec_env_overhead"].items()), flush=True)
    plan_path = out / "plan.json"
    plan_path.write_text(json.dumps(plan, indent=1, allow_nan=True) + "\n")
    rows = []
    for name in names:
        setup = available[name]
        print(f"{name}: {setup.what}", flush=True)
        python = args.sbx_python if setup.library == "sbx" else sys.executable
        row = run_in_process(setup, python, plan_path, out / f"setup_{name}.json", args.budget_s)
        row["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
        rows.append(row)
    report.update({k: plan[k] for k in ("env_id", "env_kwargs", "cases", "eval_seeds", "final_seeds",
                                        "eval_every", "eval_min_s", "eval_at_start", "target", "budget_s", "seed")})
    report.update(setups=rows, machine_end=machine_state(), total_wall_s=round(time.perf_counter() - t0, 1))
    (out / "training_speed.json").write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    table = markdown(report)
    (out / "training_speed.md").write_text(table)
    print(table)
    print(f"wrote {out / 'training_speed.json'} and {out / 'training_speed.md'} ({report['total_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
