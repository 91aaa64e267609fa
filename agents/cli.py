"""The command line of ``train.py``: train (default), ``--evaluate`` or ``--compare``.

User errors (unknown id / algo / baseline, bad kwarg, missing file) are :class:`ConfigError`;
:func:`main` prints them as one line on stderr and returns exit code 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from svdp_gym.trajectories import KINDS

from .compare import check_rows, compare, comparison_variant, default_out_dir, extra_agent
from .config import ALGOS, DEFAULT_ALGO, DEFAULT_ENV, ENV_ID_OF, ConfigError, direction_of, parse_kwargs
from .evaluation import evaluate_spec

PROG = "train.py"
DESCRIPTION = "Train an RL agent on an SvDP variant and compare it with the thesis baselines."


def parser(prog: str = PROG) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=DESCRIPTION, epilog="See the module docstring for examples.",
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
    p.add_argument("--directions", nargs="+", default=list(ENV_ID_OF), help="with --compare: directions")
    p.add_argument("--trajectories", nargs="+", default=list(KINDS), help="with --compare: trajectories")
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
    ray = p.add_argument_group("training on Ray (agents.distributed, docs/distributed.md; the 'distributed' extra)")
    ray.add_argument("--seeds", default=None, metavar="K,K,...", help="train one run per seed as Ray Tune trials")
    ray.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                     help="local (default: an embedded instance), auto or ray://host:port (an existing cluster)")
    ray.add_argument("--sweep", default=None, metavar="FILE", help="YAML search space: ASHA on the validation suite")
    ray.add_argument("--cpus-per-trial", type=int, default=1, help="CPUs (and threads) of each trial (default 1)")
    ray.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the --ray local instance (default: all)")
    ray.add_argument("--suite-episodes", type=int, default=None,
                     help="episodes per stochastic case of the validation / test suites (default 10)")
    ray.add_argument("--suite-cases", nargs="+", default=None, metavar="GLOB",
                     help="only the suite cases matching these globs, e.g. '*/thesis_*/nominal'")
    ray.add_argument("--max-failures", type=int, default=2, help="restarts of a trial whose worker dies (default 2)")
    return p


def run_evaluate(args: argparse.Namespace) -> int:
    """``--evaluate PATH|BASELINE``: seeded episodes on a variant, mean and spread of the metrics."""
    evaluation = evaluate_spec(args.evaluate, args.env, parse_kwargs(args.env_kwargs), args.episodes,
                               args.eval_seed, record=bool(args.out))
    print(evaluation.report())
    if args.out:
        evaluation.write(Path(args.out))
    return 0


def run_compare(args: argparse.Namespace) -> int:
    """``--compare``: baselines, shipped agents and ``--agent`` paths on every direction x trajectory."""
    variant = comparison_variant(parse_kwargs(args.env_kwargs))
    out = Path(args.out) if args.out else default_out_dir()
    extra = [extra_agent(spec) for spec in args.agent or []]
    check_rows(args.directions, args.trajectories)
    compare(variant, args.episodes, args.eval_seed, out, plot_dir=Path(args.plot_dir) if args.plot_dir else out,
            extra_agents=extra, directions=args.directions, trajectories=tuple(args.trajectories),
            plot_prefix=args.plot_prefix, use_shipped=not args.no_shipped)
    return 0


def run_training(args: argparse.Namespace) -> int:
    """The default: train on ``--env``, evaluate, compare (``agents.training.run_job``)."""
    env_id = args.env or DEFAULT_ENV
    direction_of(env_id)
    # torch and stable-baselines3 load here, so that --help, --evaluate BASELINE and bad ids stay quick
    from .training import resolve_config, run_job

    config = resolve_config(args.algo, env_id, parse_kwargs(args.env_kwargs), seed=args.seed,
                            residual=args.residual, residual_scale=args.residual_scale, n_timesteps=args.timesteps,
                            n_envs=args.n_envs, eval_freq=args.eval_freq, checkpoint_freq=args.checkpoint_freq)
    run_job(config, Path(args.out) if args.out else None, episodes=args.episodes, eval_seed=args.eval_seed,
            compare_after=not args.no_compare, own_direction_only=args.compare_own_direction,
            progress_bar=not args.no_progress_bar, threads=args.threads)
    return 0


def main(argv: list[str] | None = None, prog: str = PROG) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run; 0 on success, 2 on a user error."""
    args = parser(prog).parse_args(argv)
    try:
        if args.episodes < 1:
            raise ConfigError("--episodes must be >= 1")
        if args.evaluate is not None and args.compare:
            raise ConfigError("--evaluate and --compare are exclusive")
        if (args.seeds or args.sweep or args.ray) and (args.evaluate is not None or args.compare):
            raise ConfigError("--seeds, --sweep and --ray go with training, not with --evaluate or --compare")
        if args.evaluate is not None:
            return run_evaluate(args)
        if args.compare:
            return run_compare(args)
        if args.seeds or args.sweep or args.ray:
            from .distributed import run  # Ray loads here only

            return run(args)
        return run_training(args)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
