#!/usr/bin/env python
"""Train an RL agent on an SvDP variant and compare it with the thesis baselines.

    python train.py                                   # the main job: default agent, then the table
    python train.py --algo td3 --env svdp_gym/SvDP-Negative-v0 --timesteps 50000 --seed 1
    python train.py --env svdp_gym/SvDP-Negative-v0 --env-kwargs trajectory=ramp action_repeat=2
    python train.py --residual high_performance      # residual RL on the high-performance set
    python train.py --evaluate runs/<run>/model.zip  # evaluate a saved agent (no training)
    python train.py --evaluate conservative --env svdp_gym/SvDP-Negative-v0 --episodes 5 \\
                    --env-kwargs sensor_noise=true   # ... or a baseline, on any variant
    python train.py --compare                         # baselines + shipped agents, all variants
    python train.py --compare --env-kwargs randomize=true --episodes 5 --trajectories quintic

Hyperparameters come from ``agents/hyperparams/<algo>.yaml`` (``default`` entry merged with
the env id's entry); command-line options override them. Each training run writes into
``--out`` (default ``runs/<algo>_<envname>_<seed>_<timestamp>/``): ``config.yaml`` (resolved),
``command.txt``, ``seed.txt``, ``progress.csv`` (SB3 logger), ``evaluations.csv`` (periodic
evaluation, the env's episode metrics), ``checkpoints/``, ``model.zip`` + ``model.json``
(metadata: what ``--evaluate`` needs), ``best_model.zip`` (lowest periodic-evaluation rms
velocity error among those whose pressure-limit excess is no worse than the residual
baseline's), ``evaluation.json``, ``comparison.md`` and ``comparison_<direction>_<trajectory>.png``.

User errors (unknown id / algo / baseline, bad kwarg, missing file) print one line to stderr
and exit with code 2.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

DEFAULT_ALGO = "td3"
DEFAULT_ENV = "svdp_gym/SvDP-Positive-v0"
ENV_IDS = {"positive": "svdp_gym/SvDP-Positive-v0", "negative": "svdp_gym/SvDP-Negative-v0",
           "full": "svdp_gym/SvDP-Full-v0"}
TRAINING_ONLY_KWARGS = ("reward", "action_repeat")
"""Env kwargs that shape training only: evaluation always runs the env at 1 ms with the
default reward (the agent's action repeat is replayed by ``agents.AgentPolicy``)."""
COMPARISON_OWN_KWARGS = ("trajectory", "start")
"""Kwargs the comparison sets itself per row (the rest of the env kwargs form the variant)."""
METRICS = (
    ("rms_velocity_error_mm_s", "v rms mm/s"),
    ("max_velocity_error_mm_s", "v max mm/s"),
    ("rms_position_error_mm", "x rms mm"),
    ("time_above_limit_s", "t>25bar s"),
    ("max_limit_excess_bar", "max excess bar"),
    ("hydraulic_energy_j", "E hyd J"),
    ("valve_throttled_energy_j", "E valve J"),
)
FLOATFMT = {"rms_velocity_error_mm_s": ".2f", "max_velocity_error_mm_s": ".1f", "rms_position_error_mm": ".3f",
            "time_above_limit_s": ".3f", "max_limit_excess_bar": ".2f", "hydraulic_energy_j": ".0f",
            "valve_throttled_energy_j": ".1f", "terminated": ".2f"}


class UserError(Exception):
    """Reported as one line on stderr, exit code 2."""


# ----------------------------------------------------------------------------- helpers
def direction_of(env_id: str) -> str:
    import gymnasium as gym

    import svdp_gym  # noqa: F401  (registers the ids)

    try:
        spec = gym.spec(env_id)
    except gym.error.Error as exc:
        raise UserError(f"unknown env id {env_id!r} ({exc}); registered SvDP ids: {', '.join(ENV_IDS.values())}") from None
    return (spec.kwargs or {}).get("direction", "full")


def check_env(env_id: str, env_kwargs: dict) -> None:
    """Build the env once so that a bad id or kwarg fails here, with a clear message."""
    import gymnasium as gym

    direction_of(env_id)
    try:
        env = gym.make(env_id, **env_kwargs)
        env.reset(seed=0)
        env.close()
    except (TypeError, ValueError, KeyError, gym.error.Error) as exc:
        raise UserError(f"cannot make {env_id} with env kwargs {env_kwargs!r}: {exc}") from None


def check_baseline(name: str | None, direction: str) -> None:
    if not name:
        return
    import baselines

    if name not in baselines.available():
        raise UserError(f"unknown baseline {name!r}: choose one of {', '.join(baselines.available())}")
    try:
        baselines.make(name, direction)
    except ValueError as exc:
        raise UserError(f"baseline {name!r} cannot run on this env: {exc}") from None


def plain(value: Any) -> Any:
    """JSON / YAML-safe copy (dataclasses and numpy values become plain values)."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def evaluation_kwargs(env_kwargs: dict) -> dict:
    return {k: v for k, v in env_kwargs.items() if k not in TRAINING_ONLY_KWARGS}


def summarise(result) -> dict[str, dict[str, float]]:
    return {"mean": result.mean(), "std": result.std(), "n_episodes": len(result.episodes)}


# ----------------------------------------------------------------------------- training
def resolve_config(args) -> dict[str, Any]:
    from agents.config import ConfigError, load_hyperparams, parse_kwargs

    try:
        hp = load_hyperparams(args.algo, args.env)
        cli_kwargs = parse_kwargs(args.env_kwargs)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    env_kwargs = dict(hp.pop("env_kwargs", None) or {})
    env_kwargs.update(cli_kwargs)
    residual = hp.pop("residual", None)
    if args.residual is not None:
        residual = None if args.residual.lower() in ("none", "off", "") else args.residual
    scale = hp.pop("residual_scale", 0.1)
    if args.residual_scale is not None:
        scale = args.residual_scale if len(args.residual_scale) > 1 else args.residual_scale[0]
    config = {
        "algo": args.algo,
        "env_id": args.env,
        "env_kwargs": env_kwargs,
        "residual": residual,
        "residual_scale": scale if residual else 0.0,
        "seed": args.seed,
        "n_timesteps": int(args.timesteps if args.timesteps is not None else hp.pop("n_timesteps", 50_000)),
        "n_envs": int(args.n_envs if args.n_envs is not None else hp.pop("n_envs", 1)),
        "eval_freq": int(args.eval_freq if args.eval_freq is not None else hp.pop("eval_freq", 10_000)),
        "eval_episodes": int(hp.pop("eval_episodes", 1)),
        "checkpoint_freq": int(args.checkpoint_freq if args.checkpoint_freq is not None
                               else hp.pop("checkpoint_freq", 25_000)),
        "action_noise": hp.pop("action_noise", None),
    }
    for key in ("n_timesteps", "n_envs", "eval_freq", "checkpoint_freq"):
        hp.pop(key, None)
    config["hyperparams"] = hp
    if config["n_timesteps"] < 1 or config["n_envs"] < 1:
        raise UserError("--timesteps and --n-envs must be >= 1")
    return config


def make_env_fn(config: dict, rank: int):
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    from agents.config import build_env_kwargs
    from agents.residual import ResidualWrapper

    def _init():
        kwargs = build_env_kwargs(config["env_kwargs"])
        repeat = int(kwargs.pop("action_repeat", 1)) if config["residual"] else None
        env = gym.make(config["env_id"], **kwargs)
        if config["residual"]:
            env = ResidualWrapper(env, config["residual"], config["residual_scale"], repeat)
        env = Monitor(env)
        env.reset(seed=config["seed"] + rank)
        env.action_space.seed(config["seed"] + rank)
        return env

    return _init


def agent_metadata(config: dict, label: str) -> dict[str, Any]:
    import stable_baselines3

    return {
        "label": label,
        "algo": config["algo"],
        "env_id": config["env_id"],
        "direction": direction_of(config["env_id"]),
        "env_kwargs": plain(config["env_kwargs"]),
        "action_repeat": int(config["env_kwargs"].get("action_repeat", 1)),
        "residual": config["residual"],
        "residual_scale": plain(config["residual_scale"]),
        "n_timesteps": config["n_timesteps"],
        "seed": config["seed"],
        "hyperparams": plain(config["hyperparams"]),
        "stable_baselines3": stable_baselines3.__version__,
    }


def build_model(config: dict, env, out: Path):
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    from agents.config import algo_class

    cls = algo_class(config["algo"])
    kwargs = dict(config["hyperparams"])
    policy = kwargs.pop("policy", "MlpPolicy")
    noise = config["action_noise"]
    if noise:
        n = env.action_space.shape[0]
        sigma = np.broadcast_to(np.asarray(noise.get("sigma", 0.1), dtype=float), (n,)).copy()
        kind = noise.get("type", "normal")
        if kind == "normal":
            kwargs["action_noise"] = NormalActionNoise(np.zeros(n), sigma)
        elif kind == "ornstein_uhlenbeck":
            kwargs["action_noise"] = OrnsteinUhlenbeckActionNoise(np.zeros(n), sigma)
        else:
            raise UserError(f"unknown action_noise type {kind!r} (normal, ornstein_uhlenbeck)")
    for key in ("learning_rate",):
        if isinstance(kwargs.get(key), str):
            kwargs[key] = float(kwargs[key])
    try:
        return cls(policy, env, seed=config["seed"], device="cpu", verbose=1, **kwargs)
    except TypeError as exc:
        raise UserError(f"bad hyperparameter for {config['algo']}: {exc}") from None


def make_eval_callback(config: dict, out: Path):
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.residual import AgentPolicy
    from svdp_gym.evaluation import evaluate

    direction = direction_of(config["env_id"])
    eval_kwargs = evaluation_kwargs(config["env_kwargs"])
    repeat = int(config["env_kwargs"].get("action_repeat", 1))
    limit_ref = None
    if config["residual"]:
        import baselines

        ref = evaluate(baselines.make(config["residual"], direction), config["env_id"], eval_kwargs,
                       config["eval_episodes"], seed=10_000).mean()
        limit_ref = (ref.get("time_above_limit_s", 0.0), ref.get("max_limit_excess_bar", 0.0))

    class PeriodicEvaluation(BaseCallback):
        """EvalCallback-like: every ``eval_freq`` agent steps, evaluate the deterministic policy on
        the run's variant (1 ms env, default reward) and append the env's episode metrics to
        ``evaluations.csv``; keep ``best_model.zip``."""

        keys = ("rms_velocity_error_mm_s", "max_velocity_error_mm_s", "rms_position_error_mm",
                "max_position_error_mm", "time_above_limit_s", "max_limit_excess_bar", "hydraulic_energy_j",
                "valve_throttled_energy_j", "episode_return", "terminated")

        def __init__(self):
            super().__init__()
            self.path = out / "evaluations.csv"
            self.best = math.inf
            self.last = 0
            self.t0 = time.time()
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(["timesteps", "wall_s", *self.keys, *(f"{k}_std" for k in self.keys[:1])])

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= config["eval_freq"]:
                self.last = self.num_timesteps
                self.run()
            return True

        def _on_training_end(self) -> None:
            if self.last != self.num_timesteps:
                self.last = self.num_timesteps
                self.run()

        def run(self) -> dict:
            policy = AgentPolicy(self.model, repeat, config["residual"], config["residual_scale"], direction)
            result = evaluate(policy, config["env_id"], eval_kwargs, config["eval_episodes"], seed=10_000)
            m, s = result.mean(), result.std()
            with open(self.path, "a", newline="") as f:
                csv.writer(f).writerow([self.num_timesteps, round(time.time() - self.t0, 1),
                                        *(m.get(k, math.nan) for k in self.keys), s.get(self.keys[0], math.nan)])
            for k in self.keys[:6]:
                self.logger.record(f"eval/{k}", m.get(k, math.nan))
            ok = limit_ref is None or (m["time_above_limit_s"] <= limit_ref[0] + 1e-9
                                       and m["max_limit_excess_bar"] <= limit_ref[1] + 1e-6)
            if ok and m.get("terminated", 0) == 0 and m["rms_velocity_error_mm_s"] < self.best:
                self.best = m["rms_velocity_error_mm_s"]
                self.model.save(out / "best_model.zip")
            return m

    return PeriodicEvaluation()


def train(args) -> int:
    import torch
    import yaml
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.config import build_env_kwargs, env_name

    torch.set_num_threads(args.threads)
    config = resolve_config(args)
    direction = direction_of(config["env_id"])
    check_baseline(config["residual"], direction)
    try:
        kwargs = build_env_kwargs(config["env_kwargs"])
    except ValueError as exc:
        raise UserError(str(exc)) from None
    check_env(config["env_id"], kwargs)
    if config["residual"]:
        from agents.residual import _scale_vector

        try:
            _scale_vector(config["residual_scale"])
        except ValueError as exc:
            raise UserError(str(exc)) from None

    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("runs") / f"{config['algo']}_{env_name(config['env_id'])}_{config['seed']}_{stamp}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(shlex.join([sys.executable, *sys.argv]) + "\n")
    (out / "seed.txt").write_text(f"{config['seed']}\n")
    with open(out / "config.yaml", "w") as f:
        yaml.safe_dump(plain(config), f, sort_keys=False)
    label = (f"{config['algo']}" + (f" residual {config['residual']}" if config["residual"] else "")
             + f" (this run, {config['n_timesteps']} steps)")
    print(f"run dir: {out}\nconfig: {json.dumps(plain(config))}", flush=True)

    t0 = time.time()
    env = DummyVecEnv([make_env_fn(config, i) for i in range(config["n_envs"])])
    env.seed(config["seed"])
    model = build_model(config, env, out)
    model.set_logger(configure(str(out), ["csv", "stdout"]))
    callbacks = [CheckpointCallback(max(config["checkpoint_freq"] // config["n_envs"], 1), str(out / "checkpoints"),
                                    name_prefix="model"),
                 make_eval_callback(config, out)]
    model.learn(config["n_timesteps"], callback=CallbackList(callbacks), progress_bar=not args.no_progress_bar)
    train_s = time.time() - t0
    model.save(out / "model.zip")
    meta = agent_metadata(config, label)
    meta["train_wall_s"] = round(train_s, 1)
    with open(out / "model.json", "w") as f:
        json.dump(meta, f, indent=2)
    if (out / "best_model.zip").exists():
        with open(out / "best_model.json", "w") as f:
            json.dump({**meta, "label": label.replace("this run", "this run, best periodic eval")}, f, indent=2)
    env.close()
    print(f"trained {config['n_timesteps']} steps in {train_s:.0f} s; saved {out / 'model.zip'}", flush=True)

    # final evaluation of this agent on its own variant, then the comparison table
    from agents.store import load_agent
    from svdp_gym.evaluation import evaluate

    policy, meta = load_agent(out / "model.zip", name=label)
    eval_kwargs = evaluation_kwargs(config["env_kwargs"])
    result = evaluate(policy, config["env_id"], eval_kwargs, args.episodes, seed=args.eval_seed)
    evaluation = {"env_id": config["env_id"], "env_kwargs": plain(eval_kwargs), "seed": args.eval_seed,
                  **summarise(result)}
    meta["evaluation"] = {"nominal" if not eval_kwargs else "own_variant": evaluation}
    with open(out / "model.json", "w") as f:
        json.dump(meta, f, indent=2)
    with open(out / "evaluation.json", "w") as f:
        json.dump(evaluation, f, indent=2)
    if not args.no_compare:
        variant = {k: v for k, v in eval_kwargs.items() if k not in COMPARISON_OWN_KWARGS}
        extra = [(out / "model.zip", label)]
        compare(variant, args.episodes, args.eval_seed, out, plot_dir=out, extra_agents=extra,
                directions=[direction] if args.compare_own_direction else None)
    print(f"total wall time {time.time() - t0:.0f} s; outputs in {out}")
    return 0


# ----------------------------------------------------------------------------- evaluation
def policy_for(spec: str, env_id: str):
    """A baseline name or a saved agent path -> (policy, label, env_kwargs of the agent)."""
    import baselines

    from agents.store import load_agent

    if spec in baselines.available() and not Path(spec).exists():
        direction = direction_of(env_id)
        check_baseline(spec, direction)
        return baselines.make(spec, direction), spec, {}
    try:
        policy, meta = load_agent(spec)
    except Exception as exc:
        raise UserError(str(exc)) from None
    return policy, policy.name, meta


def run_evaluate(args) -> int:
    """--evaluate PATH|BASELINE: N seeded episodes on a variant, mean and spread of the metrics."""
    from agents.config import ConfigError, build_env_kwargs, parse_kwargs
    from svdp_gym.evaluation import evaluate, format_table, plot_traces

    try:
        cli_kwargs = parse_kwargs(args.env_kwargs)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    import baselines

    is_baseline = args.evaluate in baselines.available() and not Path(args.evaluate).exists()
    if is_baseline:
        env_id = args.env or DEFAULT_ENV
        policy, label, _ = policy_for(args.evaluate, env_id)
        env_kwargs = {}
    else:
        policy, label, meta = policy_for(args.evaluate, "")
        if args.env and args.env != meta["env_id"]:
            if direction_of(args.env) != meta.get("direction"):
                raise UserError(f"{args.evaluate} was trained on {meta['env_id']} ({meta.get('direction')}); "
                                f"{args.env} runs the {direction_of(args.env)} direction")
        env_id = args.env or meta["env_id"]
        env_kwargs = evaluation_kwargs(meta.get("env_kwargs", {}))
    env_kwargs.update(cli_kwargs)
    env_kwargs = evaluation_kwargs(env_kwargs)
    try:
        kwargs = build_env_kwargs(env_kwargs)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    check_env(env_id, kwargs)
    t0 = time.time()
    result = evaluate(policy, env_id, kwargs, args.episodes, seed=args.eval_seed, record_first=bool(args.out))
    m, s = result.mean(), result.std()
    row = {"policy": label}
    cols = [("policy", "policy")]
    for key, header in METRICS + (("terminated", "terminated"),):
        row[key] = m.get(key, math.nan)
        row[key + "_std"] = s.get(key, math.nan)
        cols += [(key, header), (key + "_std", "+-")]
    print(f"{label} on {env_id} {json.dumps(plain(env_kwargs))}: {args.episodes} episode(s), seeds "
          f"{args.eval_seed}..{args.eval_seed + args.episodes - 1} ({time.time() - t0:.1f} s)")
    print(format_table([row], cols, floatfmt={**FLOATFMT, **{k + "_std": v for k, v in FLOATFMT.items()}}))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "evaluation.json", "w") as f:
            json.dump({"policy": label, "env_id": env_id, "env_kwargs": plain(env_kwargs), "seed": args.eval_seed,
                       **summarise(result)}, f, indent=2)
        plot_traces({label: result.episodes[0].trace}, out / "evaluation.png", f"{label} on {env_id}")
    return 0


def compare(variant: dict, episodes: int, seed: int, out: Path, plot_dir: Path | None = None,
            extra_agents: list[tuple[Path, str]] | None = None, directions: list[str] | None = None,
            trajectories: tuple[str, ...] = ("quintic", "ramp"), plot_prefix: str = "comparison",
            use_shipped: bool = True) -> list[dict]:
    """Baselines, shipped agents and ``extra_agents`` on every direction x trajectory; prints
    and writes ``comparison.md`` / ``comparison.json`` and one trace plot per row group."""
    import baselines

    from agents.config import build_env_kwargs
    from agents.store import load_agent, shipped_agents
    from svdp_gym.evaluation import evaluate, format_table, plot_traces

    agents = []
    for path in (shipped_agents() if use_shipped else []):
        policy, meta = load_agent(path)
        agents.append((policy, meta, f"{meta.get('label', path.stem)}"))
    for path, label in extra_agents or []:
        policy, meta = load_agent(path, name=label)
        agents.append((policy, meta, label))
    kwargs_variant = build_env_kwargs(variant)
    rows: list[dict] = []
    t0 = time.time()
    for direction in directions or list(ENV_IDS):
        env_id = ENV_IDS[direction]
        for trajectory in trajectories:
            policies = [(baselines.make("conservative", direction), "conservative"),
                        (baselines.make("high_performance", direction), "high_performance")]
            if direction == "full":
                policies.append((baselines.make("blended", "full"), "blended"))
            policies += [(p, label) for p, meta, label in agents if meta.get("direction") == direction]
            traces = {}
            for policy, label in policies:
                kwargs = {**kwargs_variant, "trajectory": trajectory}
                result = evaluate(policy, env_id, kwargs, episodes, seed=seed, record_first=plot_dir is not None)
                m, s = result.mean(), result.std()
                row = {"direction": direction, "trajectory": trajectory, "policy": label}
                for key, _ in METRICS:
                    row[key] = m.get(key, math.nan)
                    row[key + "_std"] = s.get(key, math.nan)
                row["terminated"] = m.get("terminated", math.nan)
                rows.append(row)
                if result.episodes[0].trace is not None:
                    traces[label] = result.episodes[0].trace
            if plot_dir is not None and traces:
                plot_traces(traces, Path(plot_dir) / f"{plot_prefix}_{direction}_{trajectory}.png",
                            f"{env_id} {trajectory} {json.dumps(plain(variant)) if variant else ''} (seed {seed})")
    cols = [("direction", "direction"), ("trajectory", "traj"), ("policy", "policy")]
    for key, header in METRICS:
        cols.append((key, header))
        if episodes > 1 and key in ("rms_velocity_error_mm_s", "max_limit_excess_bar", "time_above_limit_s"):
            cols.append((key + "_std", "+-"))
    cols.append(("terminated", "term."))
    fmt = {**FLOATFMT, **{k + "_std": v for k, v in FLOATFMT.items()}}
    table = format_table(rows, cols, floatfmt=fmt)
    header = (f"Comparison on {json.dumps(plain(variant)) if variant else 'the nominal env'}: {episodes} episode(s) "
              f"per row, seeds {seed}..{seed + episodes - 1}; mean over episodes"
              + (", +- = population std" if episodes > 1 else "") + f" ({time.time() - t0:.0f} s)")
    print("\n" + header + "\n\n" + table + "\n", flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.md").write_text(header + "\n\n" + table + "\n")
    with open(out / "comparison.json", "w") as f:
        json.dump({"variant": plain(variant), "episodes": episodes, "seed": seed, "rows": plain(rows)}, f, indent=2)
    return rows


def run_compare(args) -> int:
    from agents.config import ConfigError, parse_kwargs

    try:
        variant = parse_kwargs(args.env_kwargs)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    variant = {k: v for k, v in evaluation_kwargs(variant).items() if k not in COMPARISON_OWN_KWARGS}
    check_env(DEFAULT_ENV, __import__("agents.config", fromlist=["x"]).build_env_kwargs(variant))
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(args.out) if args.out else Path("runs") / f"compare_{stamp}"
    extra = []
    for spec in args.agent or []:
        from agents.store import read_metadata

        try:
            meta = read_metadata(spec)
        except Exception as exc:
            raise UserError(str(exc)) from None
        extra.append((Path(spec), meta.get("label", Path(spec).stem)))
    for t in args.trajectories:
        if t not in ("quintic", "ramp"):
            raise UserError(f"unknown trajectory {t!r} (quintic, ramp)")
    for d in args.directions:
        if d not in ENV_IDS:
            raise UserError(f"unknown direction {d!r} ({', '.join(ENV_IDS)})")
    compare(variant, args.episodes, args.eval_seed, out, plot_dir=Path(args.plot_dir) if args.plot_dir else out,
            extra_agents=extra, directions=args.directions, trajectories=tuple(args.trajectories),
            plot_prefix=args.plot_prefix, use_shipped=not args.no_shipped)
    return 0


# ----------------------------------------------------------------------------- CLI
def parser() -> argparse.ArgumentParser:
    from agents.config import ALGOS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog="See the module docstring for examples.",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default=DEFAULT_ALGO, choices=list(ALGOS), help=f"RL algorithm (default {DEFAULT_ALGO})")
    p.add_argument("--env", default=None, help=f"registered env id (default {DEFAULT_ENV})")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE",
                   help="env kwargs, values parsed as YAML, e.g. trajectory=ramp action_repeat=2 sensor_noise=true "
                        "'reward={velocity_error_scale_m_s: 0.03}'")
    p.add_argument("--timesteps", type=int, default=None, help="training budget in agent steps (default: YAML)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="parallel training envs (default: YAML)")
    p.add_argument("--residual", default=None, metavar="BASELINE",
                   help="residual RL on this baseline (conservative, high_performance, blended); 'none' disables "
                        "a residual set in the YAML")
    p.add_argument("--residual-scale", type=float, nargs="+", default=None,
                   help="residual scale, one value or one per action dimension (default: YAML)")
    p.add_argument("--eval-freq", type=int, default=None, help="periodic evaluation every N agent steps (default: YAML)")
    p.add_argument("--checkpoint-freq", type=int, default=None, help="checkpoint every N agent steps (default: YAML)")
    p.add_argument("--out", default=None, help="output directory (default runs/<algo>_<envname>_<seed>_<timestamp>/)")
    p.add_argument("--evaluate", default=None, metavar="PATH|BASELINE",
                   help="evaluate a saved agent (its zip, json or run dir) or a baseline, without training")
    p.add_argument("--compare", action="store_true",
                   help="print the comparison table of the baselines and the shipped agents (no training)")
    p.add_argument("--agent", action="append", metavar="PATH", help="with --compare: add a saved agent")
    p.add_argument("--no-shipped", action="store_true", help="with --compare: leave out the shipped agents")
    p.add_argument("--directions", nargs="+", default=list(ENV_IDS), help="with --compare: directions")
    p.add_argument("--trajectories", nargs="+", default=["quintic", "ramp"], help="with --compare: trajectories")
    p.add_argument("--plot-dir", default=None, help="with --compare: where the trace plots go (default --out)")
    p.add_argument("--plot-prefix", default="comparison", help="with --compare: file name prefix of the plots")
    p.add_argument("--episodes", type=int, default=1,
                   help="evaluation episodes per policy and variant (seeds eval-seed, eval-seed+1, ...; default 1: "
                        "the nominal env is deterministic)")
    p.add_argument("--eval-seed", type=int, default=0)
    p.add_argument("--no-compare", action="store_true", help="after training, skip the comparison table")
    p.add_argument("--compare-own-direction", action="store_true",
                   help="after training, compare on the agent's direction only")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.episodes < 1:
            raise UserError("--episodes must be >= 1")
        if args.evaluate is not None and args.compare:
            raise UserError("--evaluate and --compare are exclusive")
        if args.evaluate is not None:
            return run_evaluate(args)
        if args.compare:
            return run_compare(args)
        args.env = args.env or DEFAULT_ENV
        direction_of(args.env)
        return train(args)
    except UserError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
