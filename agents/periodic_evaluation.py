"""The periodic evaluation of a training run on the validation sample, and the choice of ``best_model.zip``."""
from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Mapping

from stable_baselines3.common.callbacks import BaseCallback

import baselines
from svdp_gym import protocol as bm

from .learner import record_rollout
from .learning_curve import plot_learning_curve
from .residual import AgentPolicy
from .run_config import RunConfig
from .validation_sample import better_checkpoint, sample_episodes, summarise_sample, validation_sample


class PeriodicEvaluation(BaseCallback):
    """Like SB3's EvalCallback, on the validation suite: every ``config.eval_freq`` agent steps
    (and at the end) run the deterministic policy on :func:`validation_sample` (1 ms env, default
    reward), append the metrics to ``evaluations.csv``, record them in the SB3 logger as
    ``eval/<key>`` (CSV; stdout with ``--verbose``, TensorBoard with ``--tensorboard``) and keep
    ``best_model.zip``: the lowest geometric-mean rms velocity error among the evaluations
    without a termination that exceed the pressure limit no more than ``limit_ref`` (the
    residual baseline's figures on the same sample, for plain RL the better thesis set's:
    :func:`agents.validation_sample.limit_reference`, :func:`~agents.validation_sample.better_checkpoint`).

    Each evaluation also records SB3's ``time/fps`` and ``rollout/*`` (:func:`agents.learner.record_rollout`:
    a short run has them too), redraws ``learning_curve.png`` from the CSV
    (:mod:`agents.learning_curve`) and, with ``verbose``, prints one line: the agent steps, the
    ratio to the conservative set and the best so far (the default output beside the progress bar).

    ``reference``: the conservative baseline's episodes on the sample (computed at the first
    evaluation when not given), for the ratio column.
    """

    keys = ("rms_velocity_error_mm_s", "rms_position_error_mm", "time_above_limit_s", "max_limit_excess_bar",
            "hydraulic_energy_j", "valve_throttled_energy_j", "terminated")
    logged = ("rms_velocity_error_ratio", "rms_velocity_error_geomean_mm_s", "rms_velocity_error_mm_s",
              "rms_position_error_mm", "time_above_limit_s", "max_limit_excess_bar", "terminated")
    """Keys also recorded in the SB3 logger as ``eval/<key>``."""

    def __init__(self, config: RunConfig, out: Path, limit_ref: tuple[float, float] | None = None, *,
                 reference: Mapping[str, list[dict[str, float]]] | None = None, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.config = config
        self.out = Path(out)
        self.path = self.out / "evaluations.csv"
        self.limit_ref = limit_ref
        self.sample = validation_sample(config)
        self.reference = reference
        self.best = math.inf
        self.best_at: tuple[int, float] | None = None
        """(agent steps, ratio) of the evaluation kept as ``best_model.zip``."""
        self.last = 0
        self.t0 = time.time()
        self.case_names = [c.name for c in self.sample.cases]
        self.columns = ["timesteps", "wall_s", "rms_velocity_error_ratio", "rms_velocity_error_geomean_mm_s",
                        *self.keys, *(f"rms_velocity_error_mm_s:{c}" for c in self.case_names), "best"]
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerow(self.columns)

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.config.eval_freq:
            self.last = self.num_timesteps
            self.run()
        return True

    def _on_training_end(self) -> None:
        if self.last != self.num_timesteps:
            self.last = self.num_timesteps
            self.run()

    def policy(self) -> AgentPolicy:
        c = self.config
        return AgentPolicy(self.model, c.action_repeat, c.residual, c.residual_scale, c.direction,
                           observation_keys=c.observation_keys)

    def run(self) -> dict[str, float]:
        """One evaluation now; returns the metrics (means over the sample's episodes, ratio, geomean)."""
        t0 = time.time()
        if self.reference is None:
            self.reference = sample_episodes(baselines.make(bm.REFERENCE_POLICY, self.config.direction), self.sample)
        m = summarise_sample(sample_episodes(self.policy(), self.sample), self.reference)
        best = better_checkpoint(m, self.best, self.limit_ref)
        if best:
            self.best = m["rms_velocity_error_geomean_mm_s"]
            self.best_at = (self.num_timesteps, m["rms_velocity_error_ratio"])
            self.model.save(self.out / "best_model.zip")
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([self.num_timesteps, round(time.time() - self.t0, 1),
                                    *(m.get(k, math.nan) for k in self.columns[2:-1]), int(best)])
        for k in self.logged:
            self.logger.record(f"eval/{k}", m.get(k, math.nan))
        self.logger.record("eval/wall_s", round(time.time() - t0, 1))
        record_rollout(self.model)
        self.logger.dump(self.num_timesteps)
        plot_learning_curve(self.path, title=self.config.label)
        if self.verbose:
            kept = (f"best so far {self.best_at[1]:.3f} at {self.best_at[0]} steps" if self.best_at is not None
                    else "no best yet (a termination or the pressure limit beyond the reference's)")
            print(f"eval at {self.num_timesteps} steps: rms v err / conservative {m['rms_velocity_error_ratio']:.3f} "
                  f"on the validation sample ({len(self.case_names)} cases), {kept}"
                  f"{' (new best)' if best else ''}; {time.time() - t0:.0f} s", flush=True)
        return m

