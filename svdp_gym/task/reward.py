"""Reward, pressure-limit cost and episode metrics of the SvDP tracking task.

The thesis' problem (chapter 1) is velocity tracking under a 25 bar limit on the lowest
chamber pressure, with as little energy throttled in the valves as possible. Per control
period (1 ms), with velocity error e_v, position error e_x, lowest chamber pressure p_min,
power throttled in the proportional and relief valves P_loss and the rate of change of the
action |da/dt| (largest entry, per second), every term in [0, 1]:

    tracking     = 1 - min((e_v / e_scale)^2, 1)
    position     = 1 - min((e_x / x_scale)^2, 1)
    energy       = 1 - min(P_loss / P_scale, 1)
    action_rate  = 1 - min((|da/dt| / rate_scale)^2, 1)
    cost         = max(p_min - 25 bar, 0)                          in bar (info["cost"])
    pressure     = -min(pressure_weight * cost, 1)                 in [-1, 0]
    reward       = w_v tracking + w_x position + w_E energy + w_u action_rate + pressure

with the weights w summing to 1, so the reward lies in [-1, 1] and is non-negative while the
limit holds. Each weighted term is reported in ``info`` (``reward_tracking``,
``reward_position``, ``reward_energy``, ``reward_action_rate``, ``reward_pressure``); they
add up to the reward. While |e_v| <= e_scale, the tracking terms of an episode of N periods
sum to w_v N (1 - rms(e_v)^2 / e_scale^2): the return is strictly decreasing in the rms
velocity error for any fixed other terms. A terminated episode (end stop, non-finite state)
adds ``-remaining`` periods, the worst reward every remaining period could have earned, so
ending early never pays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svdp_gym.constants import PRESSURE_LIMIT_BAR
from svdp_gym.plant.integrator import ENERGY_NAMES

BAR = 1e5

_WEIGHTS = ("tracking_weight", "position_weight", "energy_weight", "action_rate_weight")


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the reward (see module docstring); weights must sum to 1."""

    velocity_error_scale_m_s: float = 0.1
    """e_scale: velocity error at which the tracking term reaches 0 (100 mm/s)."""
    pressure_limit_bar: float = PRESSURE_LIMIT_BAR
    """Upper limit on the lowest chamber pressure (thesis section 3.2)."""
    pressure_weight_per_bar: float = 0.05
    """Penalty per bar above the limit, per period (20 bar above it cost a whole period's reward)."""
    tracking_weight: float = 0.6
    """w_v: share of the velocity tracking term, the thesis' figure of merit."""
    position_weight: float = 0.2
    """w_x: share of the position term (the position loop of chapter 7 is part of the task)."""
    position_error_scale_m: float = 0.01
    """x_scale: position error at which the position term reaches 0 (10 mm)."""
    energy_weight: float = 0.1
    """w_E: share of the throttling term (the SvDP exists to avoid throttling losses)."""
    throttled_power_scale_w: float = 100.0
    """P_scale: throttled power (proportional + relief valves) at which the energy term reaches 0.
    A half-open valve at standstill throttles 23 W, the high-performance negative controller
    11 W on average over its stroke (docs/environment.md, "Reward and cost")."""
    action_rate_weight: float = 0.1
    """w_u: share of the action-rate term (servo and spool chatter wear the drive)."""
    action_rate_scale_per_s: float = 100.0
    """rate_scale: |da/dt| at which the action-rate term reaches 0 (a full swing in 20 ms)."""

    def __post_init__(self) -> None:
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{f} must be a real number, got {type(value).__name__}")
            lower_ok = value >= 0 if f in _WEIGHTS else value > 0
            if not math.isfinite(value) or not lower_ok:
                bound = ">= 0" if f in _WEIGHTS else "> 0"
                raise ValueError(f"{f} must be a finite number {bound}, got {value!r}")
            object.__setattr__(self, f, float(value))
        total = sum(getattr(self, w) for w in _WEIGHTS)
        if abs(total - 1.0) > 1e-9:
            raise ValueError(f"the weights {_WEIGHTS} must sum to 1 (so the reward stays in [-1, 1]), got {total}")


def step_reward(velocity_error_m_s: float, lowest_pressure_pa: float, config: RewardConfig,
                position_error_m: float = 0.0, throttled_power_w: float = 0.0,
                action_rate_per_s: float = 0.0) -> tuple[float, float, float, float, float, float]:
    """Weighted terms (tracking, position, energy, action rate, pressure) and cost in bar of one period."""
    ratio = velocity_error_m_s / config.velocity_error_scale_m_s
    tracking = config.tracking_weight * (1.0 - min(ratio * ratio, 1.0))
    ratio = position_error_m / config.position_error_scale_m
    position = config.position_weight * (1.0 - min(ratio * ratio, 1.0))
    loss = throttled_power_w / config.throttled_power_scale_w
    energy = config.energy_weight * (1.0 - min(loss if loss > 0.0 else 0.0, 1.0))
    ratio = action_rate_per_s / config.action_rate_scale_per_s
    action_rate = config.action_rate_weight * (1.0 - min(ratio * ratio, 1.0))
    cost = max(lowest_pressure_pa / BAR - config.pressure_limit_bar, 0.0)
    pressure = -min(config.pressure_weight_per_bar * cost, 1.0)
    return tracking, position, energy, action_rate, pressure, cost


def termination_penalty(remaining_periods: int) -> float:
    """Reward added on termination: -1 per control period the episode would still have run."""
    return -float(max(remaining_periods, 0))


def at_rest(reference_velocity_m_s: float, reference_acceleration_m_s2: float) -> bool:
    """Whether a period counts as a dwell: the reference's velocity and acceleration both exactly 0.

    Exact, because every built reference holds both at 0.0 while at rest (the rests before and
    the dwells between and after strokes, the sinusoid's ends) and never both while it moves;
    a user reference counts where its own samples are exactly at rest."""
    return reference_velocity_m_s == 0.0 and reference_acceleration_m_s2 == 0.0


class EpisodeMetrics:
    """Running metrics over the trajectory's evaluation window (SI inside, mm and bar out).

    ``energy_start`` / ``energy_end`` are snapshots of the plant's energy ledger
    (:data:`svdp_gym.plant.integrator.ENERGY_NAMES`); :meth:`summary` reports each term's change over
    the window under its ledger name, the pump's as ``hydraulic_energy_j``. Signs as in the
    ledger: losses > 0, stored and piston energies > 0 while they grow, and
    ``hydraulic_energy_j`` = valve + relief + spring check + check + suction + leakage + tank
    return + compression + piston work, ``piston_work_j`` = friction + end stop + potential +
    kinetic, each up to the integrator's error.

    ``rms_dwell_position_error_mm`` and ``dwell_duration_s`` cover the window's periods at rest
    (:func:`at_rest`), where holding position and correcting offsets is the whole task; a window
    without a dwell reports 0.0 for both."""

    __slots__ = ("samples", "velocity_sq", "velocity_max", "position_sq", "position_max", "rest_samples",
                 "rest_position_sq", "pressure_sq", "limit_samples", "limit_max_bar", "energy_start", "energy_end",
                 "dt")

    def __init__(self, dt_s: float) -> None:
        self.dt = dt_s
        self.samples = 0
        self.velocity_sq = 0.0
        self.velocity_max = 0.0
        self.position_sq = 0.0
        self.position_max = 0.0
        self.rest_samples = 0
        self.rest_position_sq = 0.0
        self.pressure_sq = 0.0
        self.limit_samples = 0
        self.limit_max_bar = 0.0
        self.energy_start = None
        self.energy_end = None

    def add(self, velocity_error: float, position_error: float, p_piston_pa: float, cost_bar: float,
            rest: bool = False) -> None:
        """One period of the window; ``rest``: the reference is at rest in it (:func:`at_rest`)."""
        self.samples += 1
        self.velocity_sq += velocity_error * velocity_error
        self.velocity_max = max(self.velocity_max, abs(velocity_error))
        position_sq = position_error * position_error
        self.position_sq += position_sq
        self.position_max = max(self.position_max, abs(position_error))
        if rest:
            self.rest_samples += 1
            self.rest_position_sq += position_sq
        pressure_error = p_piston_pa - PRESSURE_LIMIT_BAR * BAR  # the pressure loops' reference (chapter 7)
        self.pressure_sq += pressure_error * pressure_error
        if cost_bar > 0.0:
            self.limit_samples += 1
            self.limit_max_bar = max(self.limit_max_bar, cost_bar)

    def summary(self) -> dict[str, float]:
        n = max(self.samples, 1)
        start = self.energy_start if self.energy_start is not None else (0.0,) * len(ENERGY_NAMES)
        end = self.energy_end if self.energy_end is not None else start
        energy = {name: end[i] - start[i] for i, name in enumerate(ENERGY_NAMES)}
        return {
            "rms_velocity_error_mm_s": 1e3 * math.sqrt(self.velocity_sq / n),
            "max_velocity_error_mm_s": 1e3 * self.velocity_max,
            "rms_position_error_mm": 1e3 * math.sqrt(self.position_sq / n),
            "max_position_error_mm": 1e3 * self.position_max,
            "rms_dwell_position_error_mm": 1e3 * math.sqrt(self.rest_position_sq / max(self.rest_samples, 1)),
            "dwell_duration_s": self.rest_samples * self.dt,
            "rms_p_piston_error_to_25bar_bar": math.sqrt(self.pressure_sq / n) / BAR,
            "time_above_limit_s": self.limit_samples * self.dt,
            "max_limit_excess_bar": self.limit_max_bar,
            "hydraulic_energy_j": energy.pop("pump_hydraulic_energy_j"),
            **energy,
            "window_duration_s": self.samples * self.dt,
        }
