"""RL agents for the SvDP env: hyperparameters, residual RL on the thesis baselines, shipped models.

- ``agents/hyperparams/<algo>.yaml``: hyperparameters in rl-baselines3-zoo's schema, one
  entry per env id (:func:`load_hyperparams`); ``project.yaml``: train.py's own settings.
- :class:`ResidualWrapper`: the agent's action is a scaled residual added to a baseline's
  action (the baseline runs every 1 ms on the observation); :class:`ObservationSubset`: the
  agent sees some observation entries only; :class:`AgentPolicy` replays a trained agent
  (residual or not, on its entries) on a plain env for evaluation.
- ``agents/trained/*.zip``: shipped models, each with ``<name>.json`` (metadata + evaluation)
  and ``<name>/`` (test-suite report and targets, written by the ship command, docs/agents.md);
  :func:`load_agent` rebuilds the policy from the zip path alone, :func:`shipped_agents`
  lists them.
- :func:`agents.resolver.resolve_policy`: the one resolver of a policy spec (a baseline name or
  a saved agent's path) for a direction; :data:`agents.resolver.RESOLVER` is its import string
  for :func:`svdp_gym.protocol.run_suite`.

Training lives in :mod:`agents.training` (``train``, ``run_job``; imports torch and
stable-baselines3) with its pieces by concern: :mod:`agents.run_config`, :mod:`agents.learner`,
:mod:`agents.validation_sample`, :mod:`agents.periodic_evaluation`, :mod:`agents.run_folder`,
:mod:`agents.job_report`. The command line of ``train.py`` and the programs on top (suite
runs, compare, Ray, ship, targets) are the application layer above this library, which
imports nothing of it. See docs/agents.md.
"""
from .config import ALGOS, ConfigError, build_env_kwargs, load_hyperparams, parse_kwargs
from .residual import AgentPolicy, ObservationSubset, ResidualWrapper, compose
from .store import TRAINED_DIR, load_agent, metadata_path, read_metadata, shipped_agents

__all__ = [
    "ALGOS",
    "AgentPolicy",
    "ConfigError",
    "ObservationSubset",
    "ResidualWrapper",
    "TRAINED_DIR",
    "build_env_kwargs",
    "compose",
    "load_agent",
    "load_hyperparams",
    "metadata_path",
    "parse_kwargs",
    "read_metadata",
    "shipped_agents",
]
