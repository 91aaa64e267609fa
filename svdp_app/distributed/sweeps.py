"""Sweep files and seed lists of a distributed run: what the trials of ``--sweep`` / ``--seeds`` train."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from agents.config import ConfigError
from agents.store import plain
from svdp_gym import protocol as bm

METRIC = "validation_ratio"
"""What a sweep's trials report and ASHA minimises: the validation-suite aggregate, the
geometric mean over cases of the agent's rms velocity error relative to the conservative baseline's."""
DISTRIBUTIONS = ("loguniform", "uniform", "choice", "randint")
"""Search-space entries of a sweep file, each mapping to the ``ray.tune`` function of that name."""
SWEEP_KEYS = ("num_samples", "seed", "scheduler", "space")
SCHEDULER_KEYS = ("grace_period", "reduction_factor")


def parse_seeds(text: str | Sequence[int]) -> list[int]:
    """``"0,1,2"`` -> [0, 1, 2]: distinct training seeds (below the validation seeds)."""
    try:
        seeds = [int(s) for s in text.split(",")] if isinstance(text, str) else [int(s) for s in text]
    except ValueError:
        raise ConfigError(f"--seeds must be comma-separated integers such as 0,1,2, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds must list distinct seeds, got {text!r}")
    bad = [s for s in seeds if s not in bm.TRAINING_SEEDS]
    if bad:
        raise ConfigError(f"--seeds must lie in [0, {bm.TRAINING_SEEDS.stop}) (training seeds), got {bad}")
    return seeds


@dataclass(frozen=True)
class Sweep:
    """A sweep file: ``num_samples`` hyperparameter sets drawn (with ``seed``) from ``space``."""

    space: dict[str, dict[str, list]]
    num_samples: int = 4
    seed: int = 0
    grace_period: int | None = None
    """ASHA's first rung in agent steps (default: the run's eval_freq)."""
    reduction_factor: float = 2.0

    def samples(self) -> list[dict[str, Any]]:
        """The drawn hyperparameter sets, each a mapping SB3 constructor argument -> value."""
        import numpy as np
        from ray import tune

        rng = np.random.RandomState(self.seed)
        domains = {key: getattr(tune, kind)(*args) if kind != "choice" else tune.choice(args)
                   for key, entry in self.space.items() for kind, args in entry.items()}
        return [{key: plain(domain.sample(random_state=rng)) for key, domain in domains.items()}
                for _ in range(self.num_samples)]


def load_sweep(path: str | Path, algo: str) -> Sweep:
    """Read and check a sweep YAML file (see docs/distributed.md for the format)."""
    import inspect

    import yaml

    from agents.config import algo_class

    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise ConfigError(f"cannot read the sweep file {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"sweep file {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict) or set(data) - set(SWEEP_KEYS) or "space" not in data:
        raise ConfigError(f"sweep file {path}: a mapping with 'space' and optionally {', '.join(SWEEP_KEYS[:3])}")
    accepted = set(inspect.signature(algo_class(algo).__init__).parameters) - {"self", "policy", "env", "seed",
                                                                              "device", "verbose"}
    space = data["space"]
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"sweep file {path}: 'space' must map hyperparameter names to distributions")
    for key, entry in space.items():
        if key not in accepted:
            raise ConfigError(f"sweep file {path}: {key!r} is not a {algo} hyperparameter "
                              f"(accepted: {', '.join(sorted(accepted))})")
        if not isinstance(entry, dict) or len(entry) != 1 or next(iter(entry)) not in DISTRIBUTIONS:
            kinds = ", ".join(f"{{{k}: [...]}}" for k in DISTRIBUTIONS)
            raise ConfigError(f"sweep file {path}: {key} must be one of {kinds}, got {entry!r}")
        kind, args = next(iter(entry.items()))
        ok = isinstance(args, list) and (len(args) >= 1 if kind == "choice" else len(args) == 2 and
                                         all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args)
                                         and args[0] < args[1] and (kind != "loguniform" or args[0] > 0))
        if not ok:
            raise ConfigError(f"sweep file {path}: {key}: {kind} takes "
                              f"{'a non-empty list of values' if kind == 'choice' else '[low, high] with low < high'}"
                              f"{' and low > 0' if kind == 'loguniform' else ''}, got {args!r}")
    scheduler = data.get("scheduler") or {}
    if not isinstance(scheduler, dict) or set(scheduler) - set(SCHEDULER_KEYS):
        raise ConfigError(f"sweep file {path}: 'scheduler' takes {', '.join(SCHEDULER_KEYS)}")
    sweep = Sweep(space=space, num_samples=data.get("num_samples", 4), seed=data.get("seed", 0),
                  grace_period=scheduler.get("grace_period"), reduction_factor=scheduler.get("reduction_factor", 2.0))
    if not isinstance(sweep.num_samples, int) or isinstance(sweep.num_samples, bool) or sweep.num_samples < 1:
        raise ConfigError(f"sweep file {path}: num_samples must be an integer >= 1, got {sweep.num_samples!r}")
    if sweep.grace_period is not None and (not isinstance(sweep.grace_period, int) or sweep.grace_period < 1):
        raise ConfigError(f"sweep file {path}: scheduler.grace_period must be an integer >= 1 (agent steps)")
    if not isinstance(sweep.reduction_factor, (int, float)) or sweep.reduction_factor <= 1:
        raise ConfigError(f"sweep file {path}: scheduler.reduction_factor must be > 1")
    return sweep
