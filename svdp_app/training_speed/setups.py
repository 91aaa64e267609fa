"""The benchmarked training set-ups: library, algorithm, constructor kwargs, envs, torch threads.

The hyperparameter files are read once, when :func:`setups` is called, so that an edit during a
run cannot split it.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping

from agents.config import HYPERPARAMS_DIR
from agents.store import TRAINED_DIR
from svdp_gym.constants import ENV_ID_OF, ENV_IDS

TRAINING_CONDITIONS = {"trajectory": "random", "randomize": True, "sensor_noise": True}
DEFAULT_CASES = {
    "positive": ("quintic_0.9x/both", "ramp_0.9x/nominal", "half_shifted_0.6x/both", "fast_1.04x/nominal"),
    "negative": ("quintic_0.9x/both", "ramp_0.9x/nominal", "half_shifted_0.6x/both", "fast_1.04x/nominal"),
    "full": ("quintic_0.9x/both", "ramp_0.9x/nominal", "sinusoid/both", "multi_segment/nominal"),
}
"""Validation cases (without the direction prefix) of the stopping criterion, per direction."""
SHIPPED_DIR = TRAINED_DIR / "legacy"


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
    vec_env: str = "dummy"
    """``dummy`` (N single envs in a DummyVecEnv) or ``batched`` (one batched env, :mod:`agents.batched`)."""

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> "Setup":
        """The inverse of ``dataclasses.asdict`` through JSON (lists back to tuples)."""
        return cls(**{**data, "wrappers": tuple((path, dict(kw)) for path, kw in data.get("wrappers", ()))})

    @property
    def on_policy(self) -> bool:
        return self.algo == "ppo"


BATCHED_ENV_COUNTS = (16, 64)
"""Envs of the batched PPO set-ups (4096 agent steps per rollout in each)."""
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
    plain_10ms = {**plain, "action_repeat": 10}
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
        *(Setup(f"sb3_ppo_batched_{n}", "sb3", "ppo", f"SB3 PPO, plain env at a 10 ms agent step x {n} (batched env), "
                f"ppo.yaml's arguments, n_steps {4096 // n}, batch 512", {**ppo, "n_steps": 4096 // n}, plain_10ms,
                n_envs=n, vec_env="batched") for n in BATCHED_ENV_COUNTS),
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


