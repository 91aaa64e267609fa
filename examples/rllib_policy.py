"""RLlib on svdp-gym: the env by its string id, a trained RLModule as a benchmark policy.

RLlib builds envs in its env-runner processes with ``gym.make(env, **env_config)``. Gymnasium
>= 1.0 has no plugin entry points, so the id carries its module: ``"svdp_gym:svdp_gym/SvDP-
Positive-v0"`` makes gym.make import svdp_gym (which registers the ids) in whatever process
builds the env. ``env_config`` is a plain dict; the env turns the mappings under ``params``,
``reward``, ``sensor_noise`` and ``randomize`` into its configuration objects.

:class:`RLlibPolicy` gives a trained RLModule the stable-baselines3 ``predict`` that
:func:`svdp_gym.protocol.rollout.rollout` and the benchmark suites call: one ``forward_inference``,
then what RLlib's default module-to-env pipeline does when not exploring (the inference action
distribution made deterministic, the action unsquashed to the env's bounds when
``normalize_actions``, else clipped when ``clip_actions``). :func:`resolve_rllib_policy` is the
suites' resolver for RLlib checkpoints (written by :func:`save_policy`) and the baselines:

    run_suite_on_ray({"conservative": "conservative", "ppo": "runs/rllib_ppo/checkpoint"}, "test",
                     resolver=RESOLVER)

RLlib pins its own Gymnasium, so this runs in a venv of its own (see docs/distributed.md).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from svdp_gym.constants import ENV_IDS

METADATA = "svdp_policy.json"
"""Written into an RLlib checkpoint by :func:`save_policy`: what :func:`load_policy` needs."""
RESOLVER = "rllib_policy:resolve_rllib_policy"
ENV_OF = {direction: f"svdp_gym:{env_id}" for env_id, direction in ENV_IDS.items()}
"""Direction -> module-prefixed env id (what RLlib is given)."""


def registered_id(env: str) -> str:
    """``svdp_gym:svdp_gym/SvDP-Positive-v0`` -> ``svdp_gym/SvDP-Positive-v0``."""
    return env.split(":", 1)[1] if ":" in env else env


class RLlibPolicy:
    """An RLlib RLModule behind the stable-baselines3 ``predict`` signature (one or a batch of observations)."""

    def __init__(self, module: Any, normalize_actions: bool = True, clip_actions: bool = False) -> None:
        self.module = module
        self.action_space = module.action_space
        self.normalize_actions = bool(normalize_actions)
        self.clip_actions = bool(clip_actions)
        self.dist_cls = module.get_inference_action_dist_cls()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        import torch
        from ray.rllib.core.columns import Columns
        from ray.rllib.utils.spaces.space_utils import clip_action, unsquash_action

        obs = np.asarray(observation, dtype=np.float32)
        batched = obs.ndim == 2
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.from_numpy(obs if batched else obs[None])})
            dist = self.dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
            if deterministic:
                dist = dist.to_deterministic()
            actions = dist.sample().numpy()
        if self.normalize_actions:
            actions = unsquash_action(actions, self.action_space)
        elif self.clip_actions:
            actions = clip_action(actions, self.action_space)
        actions = np.asarray(actions, dtype=np.float32)
        return (actions if batched else actions[0]), state


def save_policy(algo: Any, path: str | Path, env: str, env_config: dict) -> Path:
    """``algo.save_to_path(path)`` plus :data:`METADATA` (env id, direction, env_config, action repeat)."""
    import ray

    path = Path(algo.save_to_path(str(Path(path).resolve())))
    env_id = registered_id(env)
    meta = {"framework": "rllib", "ray": ray.__version__, "algo": type(algo).__name__, "env_id": env_id,
            "direction": ENV_IDS[env_id], "env_config": env_config,
            "action_repeat": int(env_config.get("action_repeat", 1)),
            "normalize_actions": bool(algo.config.normalize_actions), "clip_actions": bool(algo.config.clip_actions)}
    (path / METADATA).write_text(json.dumps(meta, indent=2) + "\n")
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    meta = Path(path) / METADATA
    if not meta.is_file():
        raise ValueError(f"{path} is not an RLlib checkpoint written by save_policy ({meta.name} missing)")
    return json.loads(meta.read_text())


def load_policy(path: str | Path, name: str | None = None):
    """The checkpoint's module as a policy for the 1 ms env: :class:`agents.AgentPolicy` holds each
    action for the action repeat the module was trained with."""
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE, DEFAULT_MODULE_ID
    from ray.rllib.core.rl_module.rl_module import RLModule

    from agents.residual import AgentPolicy

    meta = read_metadata(path)
    module = RLModule.from_checkpoint(Path(path) / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE
                                      / DEFAULT_MODULE_ID)
    model = RLlibPolicy(module, meta["normalize_actions"], meta["clip_actions"])
    return AgentPolicy(model, action_repeat=meta["action_repeat"], name=name or f"rllib {meta['algo']}")


def resolve_rllib_policy(spec: Any, direction: str) -> Any:
    """Suite resolver: an RLlib checkpoint (None outside its direction), else what
    :func:`agents.resolver.resolve_policy` makes of the spec (a baseline)."""
    import baselines

    if isinstance(spec, str) and spec in baselines.available():
        from agents.resolver import resolve_policy

        return resolve_policy(spec, direction)
    return load_policy(spec) if read_metadata(spec)["direction"] == direction else None


# ----------------------------------------------------------------------------- the example scripts


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--ray", default="local", metavar="ADDRESS",
                   help="local (an embedded instance, default), auto or ray://host:port (an existing cluster)")
    p.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the --ray local instance (default: all)")
    p.add_argument("--direction", default="positive", choices=sorted(ENV_OF), help="which SvDP id (default positive)")
    p.add_argument("--env-config", default="{action_repeat: 5}",
                   help="env_config as YAML / JSON (default '{action_repeat: 5}'), e.g. "
                        "'{action_repeat: 5, reward: {velocity_error_scale_m_s: 0.05}}'")
    p.add_argument("--iterations", type=int, default=20, help="algo.train() calls (default 20)")
    p.add_argument("--env-runners", type=int, default=1, help="remote env runners (0: the driver samples)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="output directory (default runs/rllib_<algo>_<direction>)")
    p.add_argument("--suite", default="test", choices=("validation", "test"),
                   help="benchmark suite run on the trained policy (default test)")
    p.add_argument("--suite-episodes", type=int, default=None, help="episodes per stochastic case (default 10)")
    p.add_argument("--suite-cases", nargs="+", default=(), metavar="GLOB", help="only the cases matching these globs")
    return p


def train_and_benchmark(name: str, build_config: Callable[[argparse.Namespace, str, dict], Any],
                        argv: Sequence[str] | None = None, description: str = "",
                        add_arguments: Callable[[argparse.ArgumentParser], None] | None = None) -> dict:
    """Train ``build_config(args, env, env_config)`` for ``--iterations``, save it, run the suite's
    direction cases on Ray with the conservative baseline and write ``OUT/benchmark.*``; the report.
    ``add_arguments`` adds the algorithm's own options to the command line."""
    import ray
    import yaml

    from svdp_app import distributed as dist
    from svdp_gym import protocol as bm

    p = parser(description)
    if add_arguments is not None:
        add_arguments(p)
    args = p.parse_args(argv)
    env_config = yaml.safe_load(args.env_config) or {}
    if not isinstance(env_config, dict):
        raise SystemExit(f"--env-config must be a mapping, got {args.env_config!r}")
    env = ENV_OF[args.direction]
    out = Path(args.out or f"runs/rllib_{name}_{args.direction}").resolve()
    suite = dist.suite_subset(args.suite, args.direction, args.suite_cases, args.suite_episodes)
    started = dist.connect(args.ray, args.ray_cpus)
    try:
        algo = build_config(args, env, env_config).build_algo()
        t0 = time.time()
        for i in range(args.iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            print(f"iteration {i + 1}: {runners.get('num_env_steps_sampled_lifetime', 0)} env steps, "
                  f"episode return mean {runners.get('episode_return_mean', float('nan')):.3f}", flush=True)
        checkpoint = save_policy(algo, out / "checkpoint", env, env_config)
        algo.stop()
        train_s = time.time() - t0
        report = dist.run_suite_on_ray({bm.REFERENCE_POLICY: bm.REFERENCE_POLICY, f"rllib_{name}": str(checkpoint)},
                                       suite, progress=False, resolver=RESOLVER)
    finally:
        if started:
            ray.shutdown()
    report["rllib"] = {"checkpoint": str(checkpoint), "iterations": args.iterations, "train_wall_s": round(train_s, 1),
                       "env": env, "env_config": env_config, "ray": args.ray}
    bm.write_report(report, out)
    print(bm.markdown(report))
    print(f"wrote {out / 'benchmark.json'}; checkpoint {checkpoint}", file=sys.stderr)
    return report
