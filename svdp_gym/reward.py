"""Reward, pressure-limit cost and episode metrics of the SvDP tracking task.

Per control period (1 ms) with velocity error e and lowest chamber pressure p_min:

    tracking  = 1 - min((e / e_scale)^2, 1)                     in [0, 1]
    cost      = max(p_min - 25 bar, 0)                          in bar (info["cost"])
    pressure  = -min(pressure_weight * cost, 1)                 in [-1, 0]
    reward    = tracking + pressure                             in [-1, 1]

While |e| <= e_scale and the limit holds, an episode of N periods returns
N (1 - rms(e)^2 / e_scale^2): a strictly decreasing function of the rms velocity error.
A terminated episode (end stop, non-finite state) adds ``-remaining`` periods, the worst
reward every remaining period could have earned, so ending early never pays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svdp_gym.constants import PRESSURE_LIMIT_BAR

BAR = 1e5


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward (see module docstring)."""

    velocity_error_scale_m_s: float = 0.1
    """e_scale: velocity error at which the tracking reward reaches 0 (100 mm/s)."""
    pressure_limit_bar: float = PRESSURE_LIMIT_BAR
    """Upper limit on the lowest chamber pressure (thesis section 3.2)."""
    pressure_weight_per_bar: float = 0.05
    """Penalty per bar above the limit, per period (2 bar costs as much as e = 32 mm/s)."""

    def __post_init__(self) -> None:
        for name in ("velocity_error_scale_m_s", "pressure_limit_bar", "pressure_weight_per_bar"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
            object.__setattr__(self, name, float(value))


def step_reward(velocity_error_m_s: float, lowest_pressure_pa: float, config: RewardConfig) -> tuple[float, float, float]:
    """(tracking term, pressure term, cost in bar) of one control period."""
    ratio = velocity_error_m_s / config.velocity_error_scale_m_s
    tracking = 1.0 - min(ratio * ratio, 1.0)
    cost = max(lowest_pressure_pa / BAR - config.pressure_limit_bar, 0.0)
    pressure = -min(config.pressure_weight_per_bar * cost, 1.0)
    return tracking, pressure, cost


def termination_penalty(remaining_periods: int) -> float:
    """Reward added on termination: -1 per control period the episode would still have run."""
    return -float(max(remaining_periods, 0))


class EpisodeMetrics:
    """Running metrics over the trajectory's evaluation window (SI inside, mm and bar out)."""

    __slots__ = ("samples", "velocity_sq", "velocity_max", "position_sq", "position_max",
                 "pressure_sq", "limit_samples", "limit_max_bar", "energy_start", "energy_end", "dt")

    def __init__(self, dt_s: float) -> None:
        self.dt = dt_s
        self.samples = 0
        self.velocity_sq = 0.0
        self.velocity_max = 0.0
        self.position_sq = 0.0
        self.position_max = 0.0
        self.pressure_sq = 0.0
        self.limit_samples = 0
        self.limit_max_bar = 0.0
        self.energy_start = None
        self.energy_end = None

    def add(self, velocity_error: float, position_error: float, p_piston_pa: float, cost_bar: float) -> None:
        self.samples += 1
        self.velocity_sq += velocity_error * velocity_error
        self.velocity_max = max(self.velocity_max, abs(velocity_error))
        self.position_sq += position_error * position_error
        self.position_max = max(self.position_max, abs(position_error))
        pressure_error = p_piston_pa - PRESSURE_LIMIT_BAR * BAR  # the pressure loops' reference (chapter 7)
        self.pressure_sq += pressure_error * pressure_error
        if cost_bar > 0.0:
            self.limit_samples += 1
            self.limit_max_bar = max(self.limit_max_bar, cost_bar)

    def summary(self) -> dict[str, float]:
        n = max(self.samples, 1)
        start = self.energy_start if self.energy_start is not None else (0.0, 0.0, 0.0)
        end = self.energy_end if self.energy_end is not None else start
        return {
            "rms_velocity_error_mm_s": 1e3 * math.sqrt(self.velocity_sq / n),
            "max_velocity_error_mm_s": 1e3 * self.velocity_max,
            "rms_position_error_mm": 1e3 * math.sqrt(self.position_sq / n),
            "max_position_error_mm": 1e3 * self.position_max,
            "rms_p_piston_error_to_25bar_bar": math.sqrt(self.pressure_sq / n) / BAR,
            "time_above_limit_s": self.limit_samples * self.dt,
            "max_limit_excess_bar": self.limit_max_bar,
            "hydraulic_energy_j": end[0] - start[0],
            "valve_throttled_energy_j": end[1] - start[1],
            "relief_throttled_energy_j": end[2] - start[2],
            "window_duration_s": self.samples * self.dt,
        }
