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
(``--target``) and no terminated episode, and stops there (with ``--until-hp`` only once its
ratio to the high-performance set, computed from the same episodes, is below 1 too), or at ``--budget-s`` seconds of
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
* ``sb3_ppo_batched_16`` / ``sb3_ppo_batched_64``: SB3 PPO with ``ppo.yaml``'s arguments on 16 /
  64 plain envs at a 10 ms agent step in one batched env (:mod:`agents.batched`), 4096 agent
  steps per rollout; the row also gives the batched env's own rate on random actions (steps
  per wall and per CPU second, measured in the same process before training);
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
``runs/training_speed/``) and prints the table. The pieces are in :mod:`svdp_app.training_speed`
(set-ups, measurement, report); this script is their command line and runs each set-up in a
child process of itself.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from svdp_app.training_speed.measure import make_plan, run_setup, sample_suite
from svdp_app.training_speed.overhead import vec_env_overhead
from svdp_app.training_speed.report import machine_state, markdown
from svdp_app.training_speed.setups import DEFAULT_CASES, Setup, env_id_of, setups
from svdp_gym.constants import ENV_ID_OF, ENV_IDS

DEFAULT_OUT = Path("runs") / "training_speed"
CHILD_GRACE_S = 600.0
"""Seconds a set-up's process may run beyond ``2 * budget`` (evaluations, JIT, final suite)."""


def _child(name: str, plan_path: Path, result_path: Path) -> int:
    """A set-up's own process: train set-up ``name`` of the plan, write its row."""
    plan = json.loads(plan_path.read_text())
    result = run_setup(Setup.from_plain(plan["setups"][name]), plan)
    result_path.write_text(json.dumps(result, indent=1, allow_nan=True) + "\n")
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
    p.add_argument("--until-hp", action="store_true",
                   help="go on past the conservative bar until the ratio to the high-performance set is below 1 too")
    p.add_argument("--eval-at-start", action="store_true", help="evaluate the untrained policy too (at 0 steps)")
    p.add_argument("--eval-min-s", type=float, default=15.0,
                   help="training seconds at least between two evaluations, which bounds their number for the "
                        "fast set-ups (default 15)")
    p.add_argument("--cases", nargs="+", default=None, metavar="CASE",
                   help="validation cases of the stopping criterion, e.g. quintic_0.9x/both "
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
        return _child(args.child, Path(args.plan), Path(args.result))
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
    plan = make_plan(env_id, cases=args.cases, eval_seeds=args.eval_seeds, final_seeds=args.final_seeds,
                     eval_every=args.eval_every, eval_min_s=args.eval_min_s, eval_at_start=args.eval_at_start,
                     target=args.target, budget_s=args.budget_s, seed=args.seed, with_reference=bool(names),
                     until_hp=args.until_hp)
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
                                        "eval_every", "eval_min_s", "eval_at_start", "target", "budget_s", "seed",
                                        "until_hp")})
    report.update(setups=rows, machine_end=machine_state(), total_wall_s=round(time.perf_counter() - t0, 1))
    (out / "training_speed.json").write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    table = markdown(report)
    (out / "training_speed.md").write_text(table)
    print(table)
    print(f"wrote {out / 'training_speed.json'} and {out / 'training_speed.md'} ({report['total_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
