"""The score of one episode: the reward of each agent step and the episode's metrics.

The env's step advances the plant one control period at a time and hands each new state to
:meth:`EpisodeScore.period`; the score computes that period's reward terms and cost
(:func:`svdp_gym.task.reward.step_reward`), averages them over the agent step, and feeds the
metrics of the evaluation window (:class:`svdp_gym.task.reward.EpisodeMetrics`). A reward
term (``step_reward`` and :data:`REWARD_TERM_KEYS`) or a metric (``EpisodeMetrics``) is
added there, without touching the step.
"""
from __future__ import annotations

from operator import add
from typing import Any, Sequence

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant import ENERGY_NAMES, X_POS, X_PP, X_PR, X_VEL
from svdp_gym.task.reward import EpisodeMetrics, RewardConfig, at_rest, step_reward, termination_penalty

REWARD_TERM_KEYS = ("reward_tracking", "reward_position", "reward_energy", "reward_action_rate", "reward_pressure")
"""Info keys of the weighted reward terms, in :func:`step_reward`'s order; they add up to the reward."""
_VALVE = ENERGY_NAMES.index("valve_throttled_energy_j")
_RELIEF = ENERGY_NAMES.index("relief_throttled_energy_j")
assert (X_POS, X_VEL, X_PP, X_PR) == (0, 1, 2, 3), "EpisodeScore.period unpacks state[:4]"
_FIRST_TERM, *_OTHER_TERMS = REWARD_TERM_KEYS
_float = np.float64  # info values: numbers that are also numpy scalars (TorchRL reads their dtype)

NEUTRAL_STEP_INFO = {"cost": _float(0.0), "cost_max": _float(0.0), **{key: _float(0.0) for key in REWARD_TERM_KEYS},
                     "throttled_power_w": _float(0.0)}
"""The score's per-step info keys at their neutral values (the reset info holds them too)."""


class EpisodeScore:
    """Reward terms, cost and throttled power of the current agent step, and the episode's metrics.

    One instance per episode. Per agent step: :meth:`begin_step`, then :meth:`period` after
    every control period the plant advanced, then :meth:`end_step` (and :meth:`terminate` if
    the episode ended early, for the reward to add); :meth:`summary` gives ``info["episode_metrics"]``.

    reference_position_m, reference_velocity_m_s, reference_acceleration_m_s2: the references
    indexed by period k (k = 0 at reset); the acceleration only tells the dwells apart
    (:func:`svdp_gym.task.reward.at_rest`). window: the evaluation window [start, stop) of the metrics.
    """

    __slots__ = ("config", "metrics", "_ref_position", "_ref_velocity", "_ref_acceleration", "_window_start",
                 "_window_stop", "_dt", "_energy", "_loss_energy_j", "_action_rate", "_sums", "_cost_max",
                 "_power_sum")

    def __init__(self, config: RewardConfig, reference_position_m: Sequence[float],
                 reference_velocity_m_s: Sequence[float], reference_acceleration_m_s2: Sequence[float],
                 window: tuple[int, int], dt_s: float = CONTROL_PERIOD_S) -> None:
        self.config = config
        self.metrics = EpisodeMetrics(dt_s)
        self._dt = dt_s
        self._ref_position = reference_position_m
        self._ref_velocity = reference_velocity_m_s
        self._ref_acceleration = reference_acceleration_m_s2
        self._window_start, self._window_stop = window
        self._loss_energy_j = 0.0
        self.begin_step(0.0, np.zeros(len(ENERGY_NAMES)))

    def begin_step(self, action_rate_per_s: float, energy_j: np.ndarray) -> None:
        """Start an agent step whose action changes at ``action_rate_per_s`` (|da/dt|, the same each
        period); ``energy_j`` is the plant's energy ledger (``SvdpPlant.energy_j``, zero at reset),
        which the periods of the step update in place."""
        self._action_rate = action_rate_per_s
        self._energy = energy_j
        self._sums = [0.0] * (len(REWARD_TERM_KEYS) + 1)  # the terms, then the cost
        self._cost_max = 0.0
        self._power_sum = 0.0

    def period(self, k: int, state: list[float]) -> None:
        """Score period k (1, 2, ...) of the episode, which left the plant in ``state`` (a list)."""
        position = state[0]
        p_piston = state[2]
        p_rod = state[3]
        velocity_error = self._ref_velocity[k] - state[1]
        position_error = self._ref_position[k] - position
        energy = self._energy
        loss_now = float(energy[_VALVE] + energy[_RELIEF])  # throttled energy since reset
        throttled_power = (loss_now - self._loss_energy_j) / self._dt
        self._loss_energy_j = loss_now
        self._power_sum += throttled_power
        values = step_reward(velocity_error, p_piston if p_piston < p_rod else p_rod, self.config, position_error,
                             throttled_power, self._action_rate)
        self._sums = list(map(add, self._sums, values))
        cost = values[-1]
        if cost > self._cost_max:
            self._cost_max = cost
        if self._window_start <= k < self._window_stop:
            metrics = self.metrics
            if k == self._window_start:
                metrics.energy_start = tuple(energy.tolist())
            metrics.add(velocity_error, position_error, p_piston, cost,
                        at_rest(self._ref_velocity[k], self._ref_acceleration[k]))
            if k == self._window_stop - 1:
                metrics.energy_end = tuple(energy.tolist())

    def end_step(self, periods: int, info: dict[str, Any]) -> float:
        """The step's reward (mean over its ``periods`` of the summed terms); writes the score's info keys."""
        n = periods if periods > 1 else 1
        means = self._sums if n == 1 else [total / n for total in self._sums]  # x / 1 is x: skipped
        info["cost"] = _float(means[-1])
        info["cost_max"] = _float(self._cost_max)
        reward = means[0]
        info[_FIRST_TERM] = _float(reward)
        for key, term in zip(_OTHER_TERMS, means[1:-1]):
            info[key] = _float(term)
            reward += term
        info["throttled_power_w"] = _float(self._power_sum / n)
        return reward

    def terminate(self, k: int, agent_steps_left: int) -> float:
        """The episode ended early after period k: close the metrics' energy window there, and
        return the reward to add (:func:`termination_penalty` of the agent steps it would still have run)."""
        if self._window_start <= k < self._window_stop:
            self.metrics.energy_end = tuple(self._energy.tolist())
        return termination_penalty(agent_steps_left)

    def summary(self) -> dict[str, float]:
        """``info["episode_metrics"]``: the metrics over the evaluation window (mm, mm/s, bar, J)."""
        return self.metrics.summary()
