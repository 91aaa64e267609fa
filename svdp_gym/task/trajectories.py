"""Reference trajectories of thesis chapter 4, sampled on the 1 kHz control grid.

The thesis prints the trajectories only as figures (4.1, 4.4): strokes 100 -> 650 mm and
back (positive, starts at 100 mm) or 650 -> 100 mm and back (negative, starts at 650 mm),
cruise speed 2500 rpm at 100 % pump efficiency, i.e. 2500/60 * D_p / A_p = 187.5 mm/s.
Blend and dwell times are not printed, so they are keyword parameters whose defaults are
fixed here once and for all (change them only by passing arguments):

* ``blend_time_s = 0.8``: 0 -> 187.5 mm/s along a 5th-order smoothstep in 0.8 s (peak
  acceleration 15/8 * v / T = 0.44 m/s^2). A linear closed-loop simulation of G_s+ with the
  conservative positive controller on this stroke gives 16.2 / 37.6 mm/s rms / max velocity
  error, next to the thesis' 15.44 / 38 mm/s (section 7.1.3); see tests.
* ``initial_dwell_s = 1.0``: the lab text (section 8.3) has the system at rest "during the
  first second", and with 1 s the positive stroke (3.73 s long) decelerates during
  3.93-4.73 s, where the thesis sees its cavitation undershoot at 4.4 s "near the end of
  the positive stroke".
* ``middle_dwell_s = 1.0`` at the far end, ``final_dwell_s = 0.5`` back at the start.

Quintic trajectories have continuous velocity and acceleration (the smoothstep's
derivative also vanishes at the blend ends, so even the jerk is finite). Ramp trajectories
use the same strokes, speed and dwells with velocity steps (so each stroke lasts
(high - low) / v = 2.93 s, 0.8 s shorter than the quintic one); their reported
acceleration is 0 everywhere, because the true acceleration is a Dirac impulse at the
steps and a finite-difference spike (v / dt = 187.5 m/s^2) would be meaningless as a
feed-forward or observation signal.

``Trajectory.evaluation_window`` is the sample range [start, stop) over which the
direction's metrics are computed, "the direction's part of the trajectory" of section
7.1.3: for a positive trajectory the positive-velocity stroke from the first moving sample
until the return stroke starts (the stroke plus the dwell at the far end, so the settling
after the stroke counts); for a negative one the same with the negative stroke; for a
"full" (both directions, direction 0) or user trajectory the whole trajectory.

The :class:`Trajectory` type is :mod:`svdp_gym.task.trajectory`'s, the user trajectories
(:func:`from_arrays`, :func:`from_callable`, dicts) :mod:`svdp_gym.task.user_trajectories`';
both are importable from here. :func:`make_trajectory` turns any ``trajectory=`` value into one.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S, END_STOP_TOLERANCE_M
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.trajectory import Trajectory, _check_direction, _check_positive_float
from svdp_gym.task.user_trajectories import _from_mapping, from_arrays, from_callable

__all__ = ["CRUISE_SPEED_M_S", "LOW_M", "HIGH_M", "BLEND_TIME_S", "INITIAL_DWELL_S", "MIDDLE_DWELL_S", "FINAL_DWELL_S",
           "KINDS", "STARTS", "Trajectory", "quintic", "ramp", "full", "from_arrays", "from_callable",
           "check_end_stop_margin", "make_trajectory"]

CRUISE_SPEED_M_S = 0.1875
"""2500 rpm * 28 cm^3/rev / 6.2e-3 m^2 at 100 % efficiency (chapter 4)."""
LOW_M = 0.100
HIGH_M = 0.650
BLEND_TIME_S = 0.8
INITIAL_DWELL_S = 1.0
MIDDLE_DWELL_S = 1.0
FINAL_DWELL_S = 0.5

KINDS = ("quintic", "ramp")
STARTS = ("100mm", "650mm")


# ----------------------------------------------------------------------------- thesis trajectories


def _first_sign(direction: int, start: str | None) -> int:
    """Sign of the first stroke: the direction's own unless ``start`` names the other end."""
    if start is None:
        return direction
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS} or None, got {start!r}")
    return 1 if start == "100mm" else -1


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _smoothstep_rate(u: np.ndarray) -> np.ndarray:
    inside = (u > 0.0) & (u < 1.0)
    u = np.clip(u, 0.0, 1.0)
    return np.where(inside, 30.0 * u * u * (1.0 - u) ** 2, 0.0)


def _smoothstep_integral(u: np.ndarray) -> np.ndarray:
    """Integral of the smoothstep from 0 to u (u - 1/2 once the blend is over)."""
    uc = np.clip(u, 0.0, 1.0)
    inside = uc**4 * (2.5 - 3.0 * uc + uc * uc)
    return np.where(u >= 1.0, u - 0.5, inside)


def _check_geometry(low_m: float, high_m: float, cruise_speed_m_s: float) -> None:
    low_m = float(low_m)
    high_m = float(high_m)
    if not (0.0 <= low_m < high_m <= NOMINAL.stroke_m):
        raise ValueError(f"low_m and high_m must satisfy 0 <= low_m < high_m <= {NOMINAL.stroke_m} m, got {low_m}, {high_m}")
    _check_positive_float("cruise_speed_m_s", cruise_speed_m_s)


def _build(
    kind: str,
    first_sign: int,
    direction: int,
    *,
    blend_time_s: float,
    initial_dwell_s: float,
    middle_dwell_s: float,
    final_dwell_s: float,
    cruise_speed_m_s: float,
    low_m: float,
    high_m: float,
    dt_s: float,
) -> Trajectory:
    """Two strokes (first_sign, then -first_sign) with dwells, evaluated analytically on the grid."""
    dt_s = _check_positive_float("dt_s", dt_s)
    initial_dwell_s = _check_positive_float("initial_dwell_s", initial_dwell_s, allow_zero=True)
    middle_dwell_s = _check_positive_float("middle_dwell_s", middle_dwell_s, allow_zero=True)
    final_dwell_s = _check_positive_float("final_dwell_s", final_dwell_s, allow_zero=True)
    _check_geometry(low_m, high_m, cruise_speed_m_s)
    v = float(cruise_speed_m_s)
    length = float(high_m) - float(low_m)
    if kind == "quintic":
        blend = _check_positive_float("blend_time_s", blend_time_s)
        if blend > length / v:
            raise ValueError(
                f"blend_time_s must be in (0, {length / v:.4f}] s (stroke / cruise speed), got {blend}"
            )
        stroke_s = length / v + blend  # accelerate, cruise, decelerate: v * (blend + cruise) = length
    else:
        blend = 0.0
        stroke_s = length / v
    t1 = initial_dwell_s
    t2 = t1 + stroke_s + middle_dwell_s
    total = t2 + stroke_s + final_dwell_s
    n = int(math.floor(total / dt_s + 1e-9)) + 1
    t = np.arange(n) * dt_s
    x0 = float(low_m) if first_sign > 0 else float(high_m)
    pos = np.full(n, x0)
    vel = np.zeros(n)
    acc = np.zeros(n)
    for start, sign in ((t1, first_sign), (t2, -first_sign)):
        tau = t - start
        if kind == "quintic":
            u_up = tau / blend
            u_down = (tau - (stroke_s - blend)) / blend
            pos += sign * v * blend * (_smoothstep_integral(u_up) - _smoothstep_integral(u_down))
            vel += sign * v * (_smoothstep(u_up) - _smoothstep(u_down))
            acc += sign * v / blend * (_smoothstep_rate(u_up) - _smoothstep_rate(u_down))
        else:
            pos += sign * v * np.clip(tau, 0.0, stroke_s)
            vel += np.where((tau >= 0.0) & (tau < stroke_s), sign * v, 0.0)
    np.clip(pos, float(low_m), float(high_m), out=pos)  # rounding only: the analytic path stays inside
    if direction == 0:
        window = (0, n)
    else:
        start_k = int(math.ceil(t1 / dt_s - 1e-9))
        stop_k = int(math.ceil(t2 / dt_s - 1e-9))
        window = (start_k, stop_k) if direction == first_sign else (stop_k, n)
    if direction == 0:
        name = f"full_{kind}_{'100mm' if first_sign > 0 else '650mm'}"
    else:
        name = f"{'positive' if direction > 0 else 'negative'}_{kind}"
        if direction != first_sign:
            name += f"_from_{'100mm' if first_sign > 0 else '650mm'}"
    return Trajectory(t, pos, vel, acc, window, direction, name, dt_s)


def quintic(
    direction: int,
    *,
    start: str | None = None,
    blend_time_s: float = BLEND_TIME_S,
    initial_dwell_s: float = INITIAL_DWELL_S,
    middle_dwell_s: float = MIDDLE_DWELL_S,
    final_dwell_s: float = FINAL_DWELL_S,
    cruise_speed_m_s: float = CRUISE_SPEED_M_S,
    low_m: float = LOW_M,
    high_m: float = HIGH_M,
    dt_s: float = CONTROL_PERIOD_S,
) -> Trajectory:
    """Positive (+1: 100 -> 650 -> 100 mm) or negative (-1: 650 -> 100 -> 650 mm) quintic trajectory.

    Each stroke: smoothstep blend 0 -> v, cruise, blend v -> 0, exactly high - low long.
    The evaluation window is the direction's stroke plus the dwell after it.
    start: None for the direction's own start; the other one ("650mm" for +1, "100mm" for
    -1) gives the other direction's trajectory, still evaluated on this direction's stroke
    (now the second one), as section 8.3.1 tests the positive controller on the trajectory
    from 650 mm (name ``positive_quintic_from_650mm``).
    """
    d = _check_direction(direction)
    return _build(
        "quintic", _first_sign(d, start), d, blend_time_s=blend_time_s, initial_dwell_s=initial_dwell_s,
        middle_dwell_s=middle_dwell_s, final_dwell_s=final_dwell_s,
        cruise_speed_m_s=cruise_speed_m_s, low_m=low_m, high_m=high_m, dt_s=dt_s,
    )


def ramp(
    direction: int,
    *,
    start: str | None = None,
    initial_dwell_s: float = INITIAL_DWELL_S,
    middle_dwell_s: float = MIDDLE_DWELL_S,
    final_dwell_s: float = FINAL_DWELL_S,
    cruise_speed_m_s: float = CRUISE_SPEED_M_S,
    low_m: float = LOW_M,
    high_m: float = HIGH_M,
    dt_s: float = CONTROL_PERIOD_S,
) -> Trajectory:
    """Ramp trajectory: the quintic strokes with velocity steps; reported acceleration is 0.
    ``start`` as for :func:`quintic`."""
    d = _check_direction(direction)
    return _build(
        "ramp", _first_sign(d, start), d, blend_time_s=0.0, initial_dwell_s=initial_dwell_s,
        middle_dwell_s=middle_dwell_s, final_dwell_s=final_dwell_s,
        cruise_speed_m_s=cruise_speed_m_s, low_m=low_m, high_m=high_m, dt_s=dt_s,
    )


def full(kind: str = "quintic", start: str = "100mm", **kwargs: Any) -> Trajectory:
    """Both directions in one episode (direction 0, window = everything).

    start "100mm": 100 -> 650 mm, dwell, back to 100 mm; "650mm": the opposite. Keyword
    arguments are those of :func:`quintic` / :func:`ramp`.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    if kind == "ramp" and "blend_time_s" in kwargs:
        raise TypeError("blend_time_s applies to kind='quintic' only")
    params: dict[str, Any] = dict(
        blend_time_s=BLEND_TIME_S, initial_dwell_s=INITIAL_DWELL_S, middle_dwell_s=MIDDLE_DWELL_S,
        final_dwell_s=FINAL_DWELL_S, cruise_speed_m_s=CRUISE_SPEED_M_S, low_m=LOW_M, high_m=HIGH_M, dt_s=CONTROL_PERIOD_S,
    )
    unknown = set(kwargs) - set(params)
    if unknown:
        raise TypeError(f"unknown keyword arguments {sorted(unknown)}; accepted: {sorted(params)}")
    params.update(kwargs)
    if kind == "ramp":
        params["blend_time_s"] = 0.0
    return _build(kind, 1 if start == "100mm" else -1, 0, **params)


def check_end_stop_margin(traj: Trajectory, stroke_m: float = NOMINAL.stroke_m) -> None:
    """Refuse a reference that comes within END_STOP_TOLERANCE_M of 0 or ``stroke_m``, where
    the env ends the episode (tracking it exactly would terminate)."""
    stroke = _check_positive_float("stroke_m", stroke_m)
    low, high = END_STOP_TOLERANCE_M, stroke - END_STOP_TOLERANCE_M
    x_min, x_max = float(traj.position_m.min()), float(traj.position_m.max())
    if not (low < x_min and x_max < high):
        raise ValueError(
            f"position_m must stay more than {END_STOP_TOLERANCE_M * 1e3:.1f} mm from the end stops, inside "
            f"({low:.4f}, {high:.4f}) m for the stroke {stroke} m (the env ends the episode at an end stop); "
            f"got [{x_min:.5f}, {x_max:.5f}] m"
        )


def make_trajectory(spec: Any, direction: int, start: str | None = None,
                    stroke_m: float = NOMINAL.stroke_m) -> Trajectory:
    """Build the episode reference from a config value, on the 1 ms control period.

    spec: "quintic" | "ramp" | a Trajectory | (fn, duration_s) | a dict with position_m,
    time_s and / or dt_s (the spacing of its samples) and optionally velocity_m_s,
    acceleration_m_s2. A dict is resampled onto the control period (:func:`from_arrays`);
    a Trajectory must already be on it (its samples are played one per period).
    direction +1 / -1 selects the positive / negative trajectory, 0 the full one (both
    directions). start: "100mm" or "650mm"; for the full trajectory it picks the start
    (default "100mm"), for +1 / -1 it must match (100mm / 650mm) if given, and for user
    trajectories it is checked against the first position (1 mm tolerance).
    A Trajectory keeps its own direction; passing a different one raises ValueError.
    stroke_m: the episode's stroke; every reference position must stay more than
    END_STOP_TOLERANCE_M from 0 and stroke_m (:func:`check_end_stop_margin`).
    """
    d = _check_direction(direction, (-1, 0, 1))
    if start is not None and start not in STARTS:
        raise ValueError(f"start must be one of {STARTS} or None, got {start!r}")
    if isinstance(spec, str):
        if spec not in KINDS:
            raise ValueError(f"spec must be one of {KINDS}, a Trajectory, (fn, duration_s) or a dict; got {spec!r}")
        if d == 0:
            traj = full(spec, start or "100mm")
        else:
            expected = "100mm" if d > 0 else "650mm"
            if start is not None and start != expected:
                raise ValueError(f"direction {d:+d} starts at {expected}, got start={start!r}")
            traj = quintic(d) if spec == "quintic" else ramp(d)
        check_end_stop_margin(traj, stroke_m)
        return traj
    if isinstance(spec, Trajectory):
        if spec.direction != d:
            raise ValueError(f"direction {d} does not match the Trajectory's direction {spec.direction}")
        if abs(spec.dt_s - CONTROL_PERIOD_S) > 1e-9 * CONTROL_PERIOD_S:
            raise ValueError(
                f"the Trajectory's dt_s must be the control period {CONTROL_PERIOD_S} s (one sample per period), "
                f"got {spec.dt_s} s; resample it with from_arrays(traj.time_s, traj.position_m, "
                "traj.velocity_m_s, traj.acceleration_m_s2)"
            )
        traj = spec
    elif isinstance(spec, tuple):
        if len(spec) != 2 or not callable(spec[0]):
            raise TypeError("a callable spec must be given as (fn, duration_s)")
        traj = from_callable(spec[0], spec[1], direction=d)
    elif isinstance(spec, Mapping):
        traj = _from_mapping(spec, d)
    elif callable(spec):
        raise TypeError("a callable spec must be given as (fn, duration_s)")
    else:
        raise TypeError(
            f"spec must be one of {KINDS}, a Trajectory, (fn, duration_s) or a dict; got {type(spec).__name__}"
        )
    if start is not None:
        x0 = 0.100 if start == "100mm" else 0.650
        if abs(traj.position_m[0] - x0) > 1e-3:
            raise ValueError(f"start={start!r} but the trajectory starts at {traj.position_m[0] * 1e3:.1f} mm")
    check_end_stop_margin(traj, stroke_m)
    return traj
