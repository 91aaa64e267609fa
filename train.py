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
baseline's), ``learning_curve.png`` (the validation ratio against agent steps and wall time),
``evaluation.json`` and the test-suite report ``benchmark.json`` / ``.md`` / ``.png``. On stdout:
the progress bar and one line per periodic evaluation (SB3's logger tables with ``--verbose``).

User errors (unknown id / algo / baseline, bad kwarg, missing file) print one line to stderr
and exit with code 2.

This file is a thin entry point: the command line is ``svdp_app.cli`` (it parses once and calls
``agents.training.run_job``, ``svdp_app.variant_episodes`` for ``--evaluate``,
``svdp_app.suite_run`` for ``--benchmark``, ``svdp_app.compare`` for ``--compare`` and
``svdp_app.distributed`` for ``--seeds`` / ``--ray`` / ``--sweep``); see docs/agents.md.
"""
from __future__ import annotations

import sys

from svdp_app.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
