"""The command line of ``train.py``: train (default), ``--evaluate``, ``--benchmark`` or ``--compare``.

The one place that parses: :func:`main` reads the options once and calls typed functions
(:func:`agents.training.run_job`, :func:`svdp_app.suite_run.run_policies`, ...); nothing below
it receives an argparse namespace or an argv. User errors (unknown id / algo / baseline, bad
kwarg, missing file) are :class:`ConfigError`; :func:`main` prints them as one line on stderr
and returns exit code 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from agents.config import ALGOS, DEFAULT_ALGO, DEFAULT_ENV, ENV_ID_OF, ConfigError, direction_of, parse_kwargs
from svdp_gym.task.trajectories import KINDS

from .variant_episodes import evaluate_spec

if TYPE_CHECKING:
    from agents.run_config import RunConfig

PROG = "train.py"
DESCRIPTION = "Train an RL agent on an SvDP variant and report it with the thesis baselines on the test suite."
SUITES = ("test", "validation")


def parser(prog: str = PROG) -> argparse.ArgumentParser:
    """The options, grouped by the mode they belong to (``--help`` lists them so)."""
    p = argparse.ArgumentParser(prog=prog, description=DESCRIPTION, epilog="See the module docstring for examples.",
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    tr = p.add_argument_group("training (the default mode; also the runs of --seeds / --sweep)")
    tr.add_argument("--algo", default=DEFAULT_ALGO, choices=list(ALGOS), help=f"RL algorithm (default {DEFAULT_ALGO})")
    tr.add_argument("--env", default=None, help=f"registered env id (default {DEFAULT_ENV}; also --evaluate's variant)")
    tr.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE",
                    help="env kwargs, values parsed as YAML, e.g. trajectory=ramp action_repeat=2 sensor_noise=true "
                         "'reward={velocity_error_scale_m_s: 0.03}' (also --evaluate's variant)")
    tr.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE",
                    help="replace entries of the YAML's zoo entry, values parsed as YAML, e.g. learning_rate=1e-4 "
                         "n_steps=1024 'policy_kwargs=\"dict(net_arch=[32, 32])\"'")
    tr.add_argument("--timesteps", type=int, default=None, help="training budget in agent steps (default: YAML)")
    tr.add_argument("--seed", type=int, default=0, help="training seed (agent, envs; default 0)")
    tr.add_argument("--n-envs", type=int, default=None, help="parallel training envs (default: YAML)")
    tr.add_argument("--vec-env", choices=("batched", "dummy"), default=None,
                    help="training envs: one batched env (svdp_gym.vector) or N single envs in a DummyVecEnv; the "
                         "same episodes (default: batched for ppo / a2c, dummy for sac / td3)")
    tr.add_argument("--residual", default=None, metavar="BASELINE",
                    help="residual RL on this baseline (conservative, high_performance, blended, scheduled); 'none' disables "
                         "a residual set in the YAML")
    tr.add_argument("--residual-scale", type=float, nargs="+", default=None,
                    help="residual scale, one value or one per action dimension (default: YAML)")
    tr.add_argument("--eval-freq", type=int, default=None,
                    help="periodic evaluation on the validation sample every N agent steps (default: project.yaml)")
    tr.add_argument("--checkpoint-freq", type=int, default=None, help="checkpoint every N agent steps (default: YAML)")
    tr.add_argument("--no-compare", action="store_true", help="after training, skip the test-suite report")
    tr.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ev = p.add_argument_group("evaluate (one variant, no training; also the final evaluation after training)")
    ev.add_argument("--evaluate", default=None, metavar="PATH|BASELINE",
                    help="evaluate a saved agent (its zip, json or run dir) or a baseline on --env / --env-kwargs")
    ev.add_argument("--episodes", type=int, default=1,
                    help="episodes of --evaluate and of the final own-variant evaluation (seeds eval-seed, "
                         "eval-seed+1, ...; default 1)")
    ev.add_argument("--eval-seed", type=int, default=0,
                    help="seed of the first of those episodes (default 0)")
    be = p.add_argument_group("benchmark and the suites (the suite options also apply to --compare, the report "
                              "after training and the suites of --seeds / --sweep)")
    be.add_argument("--benchmark", nargs="+", default=None, metavar="POLICY",
                    help="run the benchmark suite on these baselines (conservative, high_performance, blended, scheduled) "
                         "and/or saved agent paths (no training); with an agent, only the ids of the agents run")
    be.add_argument("--all-ids", action="store_true",
                    help="with --benchmark: every id's cases, also those the agents were not trained for (n/a)")
    be.add_argument("--batched", action=argparse.BooleanOptionalAction, default=None,
                    help="with --benchmark: all seeds of a case in one batched env (svdp_gym.vector), one "
                         "predict per period (the default without --ray); --no-batched: one single env per "
                         "episode (the same report)")
    be.add_argument("--suite", choices=SUITES, default="test",
                    help="with --benchmark / --compare: test (reported figures) or validation (tuning); default test")
    be.add_argument("--suite-episodes", type=int, default=None, metavar="N",
                    help="episodes per stochastic case of the suites (default 10; the report after a single "
                         "training run: project.yaml test.seeds, 10)")
    be.add_argument("--suite-cases", nargs="+", default=None, metavar="GLOB",
                    help="only the suite cases matching these globs, e.g. '*/thesis_*/nominal'")
    be.add_argument("--workers", type=int, default=None,
                    help="suite worker processes (default: all cores; after training: project.yaml, 2)")
    co = p.add_argument_group("compare (the baselines and the shipped agents on a suite, no training)")
    co.add_argument("--compare", action="store_true",
                    help="the test-suite report of the baselines and the shipped agents (no training)")
    co.add_argument("--agent", action="append", metavar="PATH", help="with --compare: add a saved agent")
    co.add_argument("--no-shipped", action="store_true", help="with --compare: leave out the shipped agents")
    co.add_argument("--directions", nargs="+", default=list(ENV_ID_OF),
                    help="with --compare: the directions whose cases run (and are plotted)")
    co.add_argument("--trajectories", nargs="+", default=list(KINDS), help="with --compare --plot-dir: trajectories")
    co.add_argument("--plot-dir", default=None,
                    help="with --compare: also plot every policy on the nominal thesis trajectories into this folder")
    co.add_argument("--plot-prefix", default="comparison", help="with --compare: file name prefix of the plots")
    ray = p.add_argument_group(
        "ray / distributed: training on Ray (svdp_app.distributed, docs/distributed.md; needs the 'distributed' extra)")
    ray.add_argument("--seeds", default=None, metavar="K,K,...",
                     help="training seeds: one run per seed as Ray Tune trials, e.g. 0,1,2 (training only; the "
                          "suites' episodes per case are --suite-episodes)")
    ray.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                     help="local (default: an embedded instance), auto or ray://host:port (an existing cluster); "
                          "with --benchmark: run the suite's episodes as Ray tasks")
    ray.add_argument("--sweep", default=None, metavar="FILE", help="YAML search space: ASHA on the validation suite")
    ray.add_argument("--cpus-per-trial", type=int, default=1, help="CPUs (and threads) of each trial (default 1)")
    ray.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the --ray local instance (default: all)")
    ray.add_argument("--max-failures", type=int, default=2, help="restarts of a trial whose worker dies (default 2)")
    out = p.add_argument_group("output")
    out.add_argument("--out", default=None,
                     help="output directory (training default runs/<algo>_<envname>_<seed>_<timestamp>/)")
    out.add_argument("--tensorboard", default=None, metavar="DIR",
                     help="also log to TensorBoard under DIR/<run name> (open with: tensorboard --logdir DIR)")
    out.add_argument("--no-progress-bar", action="store_true", help="no progress bar (training and suites)")
    out.add_argument("--verbose", action="store_true",
                     help="training: also print SB3's logger tables (default: the progress bar and one line per "
                          "periodic evaluation)")
    return p


def _run_config(args: argparse.Namespace, seed: int) -> RunConfig:
    """The resolved configuration of a training run (one seed), from every training option.

    The single run and the distributed run both take their configuration from here, so that
    no option (``--hyperparams`` included) applies to one and not the other."""
    env_id = args.env or DEFAULT_ENV
    direction_of(env_id)
    # torch and stable-baselines3 load here, so that --help, --evaluate BASELINE and bad ids stay quick
    from agents.run_config import resolve_config

    return resolve_config(args.algo, env_id, parse_kwargs(args.env_kwargs), seed=seed, residual=args.residual,
                          residual_scale=args.residual_scale, n_timesteps=args.timesteps, n_envs=args.n_envs,
                          vec_env=args.vec_env,
                          eval_freq=args.eval_freq, checkpoint_freq=args.checkpoint_freq,
                          hyperparams=parse_kwargs(args.hyperparams, "hyperparameter"))


def _evaluate(args: argparse.Namespace) -> int:
    """``--evaluate PATH|BASELINE``: seeded episodes on a variant, mean and spread of the metrics."""
    evaluation = evaluate_spec(args.evaluate, args.env, parse_kwargs(args.env_kwargs), args.episodes,
                               args.eval_seed, record=bool(args.out))
    print(evaluation.report())
    if args.out:
        evaluation.write(Path(args.out))
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    """``--benchmark POLICY ...``: :func:`svdp_app.suite_run.run_policies` on the named suite."""
    from .suite_run import check_specs, default_out_dir, run_policies

    run_policies(check_specs(args.benchmark), Path(args.out) if args.out else default_out_dir(args.suite),
                 args.suite, args.suite_episodes, args.suite_cases, args.workers,
                 progress=not args.no_progress_bar, ray_address=args.ray, all_ids=args.all_ids,
                 batched=args.batched)
    return 0


def _compare(args: argparse.Namespace) -> int:
    """``--compare``: the suite report of the baselines, shipped agents and ``--agent`` paths."""
    from .compare import check_rows, compare, default_out_dir, plot_thesis_traces

    if args.env_kwargs:
        raise ConfigError("--compare runs the suite's own conditions; --env-kwargs does not apply "
                          "(use --evaluate for one variant)")
    check_rows(args.directions, args.trajectories)
    out = Path(args.out) if args.out else default_out_dir()
    compare(out, suite=args.suite, seeds=args.suite_episodes, directions=args.directions,
            case_globs=args.suite_cases, extra_agents=args.agent or [], use_shipped=not args.no_shipped,
            workers=args.workers, progress=not args.no_progress_bar)
    if args.plot_dir:
        plot_thesis_traces(Path(args.plot_dir), args.plot_prefix, args.directions, args.trajectories,
                           args.agent or [], not args.no_shipped, args.eval_seed)
    return 0


def _train(args: argparse.Namespace) -> int:
    """The default: train on ``--env``, evaluate, report on the test subset (:func:`agents.training.run_job`)."""
    config = _run_config(args, args.seed)
    from agents.training import run_job

    out = run_job(config, Path(args.out) if args.out else None, episodes=args.episodes, eval_seed=args.eval_seed,
                  compare_after=not args.no_compare, progress_bar=not args.no_progress_bar, threads=args.threads,
                  tensorboard=args.tensorboard, test_seeds=args.suite_episodes, test_cases=args.suite_cases,
                  workers=args.workers, verbose=args.verbose)
    if not args.no_compare:
        print(_distance_to_target_1(out / "benchmark.json"), flush=True)
    return 0


def _distance_to_target_1(report_path: Path) -> str:
    """How far the job's agent is from issue 19's target 1 (below the better thesis set in every case)."""
    import json

    from .targets import check

    try:
        [result] = check(json.loads(report_path.read_text()), "agent")
    except ValueError as exc:  # a subset without a case both thesis sets ran
        return f"target 1: not judged ({exc})"
    target = result["targets"]["1_velocity_below_better_set"]
    aggregate = target["vs_better"]["all"]
    return (f"target 1 (rms velocity error below the better thesis set in every case): {target['cases_ok']} of "
            f"{target['cases']} cases; agent / better set {aggregate['mean']:.2f} [{aggregate['ci95'][0]:.2f}, "
            f"{aggregate['ci95'][1]:.2f}] over the cases (stretch goal 0.5; python -m svdp_app.targets {report_path})")


def _train_on_ray(args: argparse.Namespace) -> int:
    """``--seeds / --ray / --sweep``: :func:`svdp_app.distributed.run_distributed`; 1 if a trial failed."""
    from . import distributed  # Ray itself loads inside its functions only

    distributed.require_tune()
    seeds = distributed.parse_seeds(args.seeds) if args.seeds else [args.seed]
    options = distributed.Options(
        seeds=tuple(seeds), address=args.ray or distributed.LOCAL, sweep=Path(args.sweep) if args.sweep else None,
        cpus_per_trial=args.cpus_per_trial, ray_cpus=args.ray_cpus, suite_episodes=args.suite_episodes,
        suite_cases=tuple(args.suite_cases or ()), max_failures=args.max_failures)
    summary = distributed.run_distributed(_run_config(args, seeds[0]), options, Path(args.out) if args.out else None,
                                          episodes=args.episodes, eval_seed=args.eval_seed)
    return 1 if summary["failed"] else 0


def main(argv: list[str] | None = None, prog: str = PROG) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) once and run; 0 on success, 2 on a user error."""
    args = parser(prog).parse_args(argv)
    try:
        if args.episodes < 1:
            raise ConfigError("--episodes must be >= 1")
        if args.workers is not None and args.workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {args.workers}")
        if args.suite_episodes is not None and args.suite_episodes < 1:
            raise ConfigError(f"--suite-episodes must be an integer >= 1, got {args.suite_episodes}")
        modes = [name for name, on in (("--evaluate", args.evaluate is not None), ("--benchmark", args.benchmark),
                                       ("--compare", args.compare)) if on]
        if len(modes) > 1:
            raise ConfigError(f"{' and '.join(modes)} are exclusive")
        ray_here = args.ray and modes != ["--benchmark"]  # --benchmark --ray: the suite's episodes on Ray
        if (args.sweep or ray_here or args.seeds) and modes:
            hint = "; the episodes per stochastic case of a suite are --suite-episodes N" if args.seeds else ""
            raise ConfigError(f"--seeds K,K,..., --sweep and --ray go with training (--ray also with --benchmark), "
                              f"not with {modes[0]}{hint}")
        if args.evaluate is not None:
            return _evaluate(args)
        if args.benchmark:
            return _benchmark(args)
        if args.compare:
            return _compare(args)
        if args.seeds or args.sweep or args.ray:
            return _train_on_ray(args)
        return _train(args)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the suite runner has cancelled its episodes and terminated its workers
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
