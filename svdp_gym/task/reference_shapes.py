"""The reference shapes the distribution draws and the benchmark builds: strokes, multi-segment
motions and sinusoids, each from its parameters (:mod:`svdp_gym.task.references` draws them).

Every builder checks its arguments (ValueError / TypeError naming the argument), keeps its
positions inside the stroke L_c, evaluates the motion analytically on the grid (the 5th-order
smoothstep of :mod:`svdp_gym.task.trajectories` for quintic blends) and returns a Trajectory
whose ``description`` holds the values it was built from and whose evaluation window is the
whole trajectory.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.trajectories import KINDS, Trajectory, _smoothstep, _smoothstep_integral, _smoothstep_rate


def stroke(start_m: float, end_m: float, speed_m_s: float, *, kind: str = "quintic", blend_time_s: float = 0.8,
           initial_rest_s: float = 1.0, final_dwell_s: float = 1.0, name: str | None = None,
           dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """One stroke start_m -> end_m at cruise speed ``speed_m_s`` (> 0), direction sign(end - start).

    Rest ``initial_rest_s`` at start_m, move, dwell ``final_dwell_s`` at end_m. ``kind``
    "quintic" blends over ``blend_time_s`` (at most |end - start| / speed), "ramp" steps the
    velocity (``blend_time_s`` is then ignored). The evaluation window is the whole trajectory.
    """
    _check_kind(kind)
    length = float(end_m) - float(start_m)
    if length == 0.0:
        raise ValueError(f"end_m must differ from start_m, both are {start_m}")
    sign = 1 if length > 0 else -1
    traj = multi_segment(start_m, [end_m], [speed_m_s], [final_dwell_s], kind=kind, blend_time_s=blend_time_s,
                         initial_rest_s=initial_rest_s, direction=sign, name=name or f"stroke_{kind}", dt_s=dt_s)
    built = traj.description
    description = {"family": "stroke", "kind": kind, "start_m": built["start_m"], "end_m": built["end1_m"],
                   "speed_m_s": built["speed1_m_s"], "blend_s": built["blend1_s"],
                   "initial_rest_s": built["initial_rest_s"], "final_dwell_s": built["dwell1_s"]}
    return _with_description(traj, description)


def multi_segment(start_m: float, ends_m: Sequence[float], speeds_m_s: Sequence[float], dwells_s: Sequence[float], *,
                  kind: str = "quintic", blend_time_s: float | Sequence[float] = 0.8, initial_rest_s: float = 1.0,
                  direction: int = 0, name: str = "multi_segment", dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """Strokes start_m -> ends_m[0] -> ends_m[1] ..., stroke i at speeds_m_s[i], then a dwell dwells_s[i].

    ``blend_time_s`` is one value or one per stroke (quintic only; each at most the stroke's
    length / speed). ``direction`` (+1, -1 or 0) must be 0 unless every stroke moves that way.
    The evaluation window is the whole trajectory.
    """
    _check_kind(kind)
    d = _check_direction(direction, (-1, 0, 1))
    stroke_m = NOMINAL.stroke_m
    ends = [_real(f"ends_m[{i}]", e) for i, e in enumerate(ends_m)]
    speeds = [_real(f"speeds_m_s[{i}]", v) for i, v in enumerate(speeds_m_s)]
    dwells = [_real(f"dwells_s[{i}]", w) for i, w in enumerate(dwells_s)]
    if not ends or len(speeds) != len(ends) or len(dwells) != len(ends):
        raise ValueError(f"ends_m, speeds_m_s and dwells_s must be non-empty and of equal length, "
                         f"got {len(ends)}, {len(speeds)}, {len(dwells)}")
    if isinstance(blend_time_s, (int, float, np.integer, np.floating)) and not isinstance(blend_time_s, bool):
        blends = [float(blend_time_s)] * len(ends)
    else:
        blends = [_real(f"blend_time_s[{i}]", b) for i, b in enumerate(blend_time_s)]
        if len(blends) != len(ends):
            raise ValueError(f"blend_time_s must be one value or {len(ends)} values, got {len(blends)}")
    x = _real("start_m", start_m)
    rest = _real("initial_rest_s", initial_rest_s)
    if rest < 0.0:
        raise ValueError(f"initial_rest_s must be >= 0, got {rest}")
    for value, label in [(x, "start_m")] + [(e, f"ends_m[{i}]") for i, e in enumerate(ends)]:
        if not 0.0 <= value <= stroke_m:
            raise ValueError(f"{label} must lie in [0, {stroke_m}] m (the stroke L_c), got {value}")
    pieces: list[tuple[float, int, float, float, float]] = []  # (start time, sign, speed, blend, duration)
    t = rest
    previous = x
    for i, (end, v, dwell, blend) in enumerate(zip(ends, speeds, dwells, blends)):
        length = abs(end - previous)
        if length == 0.0:
            raise ValueError(f"ends_m[{i}] = {end} repeats the position before it: every stroke must move")
        if v <= 0.0:
            raise ValueError(f"speeds_m_s[{i}] must be > 0, got {v}")
        if dwell < 0.0:
            raise ValueError(f"dwells_s[{i}] must be >= 0, got {dwell}")
        sign = 1 if end > previous else -1
        if d != 0 and sign != d:
            raise ValueError(f"stroke {i} moves {sign:+d} but direction is {d:+d}: use direction=0 for both ways")
        if kind == "quintic":
            if not 0.0 < blend <= length / v * (1.0 + 1e-12):
                raise ValueError(f"blend_time_s[{i}] must be in (0, {length / v:.4f}] s (stroke / speed), got {blend}")
            blend = min(blend, length / v)
            duration = length / v + blend
        else:
            blend = 0.0
            duration = length / v
        pieces.append((t, sign, v, blend, duration))
        t += duration + dwell
        previous = end
    n = int(math.floor(t / dt_s + 1e-9)) + 1
    grid = np.arange(n) * dt_s
    pos = np.full(n, x)
    vel = np.zeros(n)
    acc = np.zeros(n)
    for t0, sign, v, blend, duration in pieces:
        tau = grid - t0
        if kind == "quintic":
            u_up = tau / blend
            u_down = (tau - (duration - blend)) / blend
            pos += sign * v * blend * (_smoothstep_integral(u_up) - _smoothstep_integral(u_down))
            vel += sign * v * np.maximum(_smoothstep(u_up) - _smoothstep(u_down), 0.0)  # no -1e-17 from rounding
            acc += sign * v / blend * (_smoothstep_rate(u_up) - _smoothstep_rate(u_down))
        else:
            pos += sign * v * np.clip(tau, 0.0, duration)
            vel += np.where((tau >= 0.0) & (tau < duration), sign * v, 0.0)
    np.clip(pos, 0.0, stroke_m, out=pos)  # rounding only: the analytic path stays inside
    description: dict[str, float | int | str] = {
        "family": "multi_segment", "kind": kind, "start_m": x, "n_strokes": len(ends), "initial_rest_s": rest}
    for i, (end, v, dwell, piece) in enumerate(zip(ends, speeds, dwells, pieces), start=1):
        description.update({f"end{i}_m": end, f"speed{i}_m_s": v, f"blend{i}_s": piece[3], f"dwell{i}_s": dwell})
    return Trajectory(grid, pos, vel, acc, (0, n), d, name, dt_s, description)


def sinusoid(centre_m: float, amplitude_m: float, frequency_hz: float, cycles: int, *, start: str = "low",
             initial_rest_s: float = 1.0, final_dwell_s: float = 1.0, name: str = "sinusoid",
             dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """``cycles`` whole periods of x = centre -+ amplitude cos(2 pi f t), direction 0.

    start "low" begins (and ends) at rest at centre - amplitude and moves up first, "high" at
    centre + amplitude moving down. Velocity is continuous; the acceleration steps by
    amplitude (2 pi f)^2 where the motion starts and stops. Window: the whole trajectory.
    """
    if start not in ("low", "high"):
        raise ValueError(f"start must be 'low' or 'high', got {start!r}")
    c = _real("centre_m", centre_m)
    a = _real("amplitude_m", amplitude_m)
    f = _real("frequency_hz", frequency_hz)
    rest = _real("initial_rest_s", initial_rest_s)
    dwell = _real("final_dwell_s", final_dwell_s)
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise ValueError(f"cycles must be an integer >= 1, got {cycles!r}")
    if a <= 0.0 or f <= 0.0:
        raise ValueError(f"amplitude_m and frequency_hz must be > 0, got {a}, {f}")
    if rest < 0.0 or dwell < 0.0:
        raise ValueError(f"initial_rest_s and final_dwell_s must be >= 0, got {rest}, {dwell}")
    if c - a < 0.0 or c + a > NOMINAL.stroke_m:
        raise ValueError(f"centre_m +- amplitude_m must lie in [0, {NOMINAL.stroke_m}] m, got [{c - a}, {c + a}]")
    s = 1.0 if start == "low" else -1.0
    omega = 2.0 * math.pi * f
    motion_s = int(cycles) / f
    n = int(math.floor((rest + motion_s + dwell) / dt_s + 1e-9)) + 1
    grid = np.arange(n) * dt_s
    phase = omega * np.clip(grid - rest, 0.0, motion_s)
    moving = (grid > rest) & (grid < rest + motion_s)
    pos = c - s * a * np.cos(phase)
    vel = np.where(moving, s * a * omega * np.sin(phase), 0.0)
    acc = np.where(moving, s * a * omega * omega * np.cos(phase), 0.0)
    description = {"family": "sinusoid", "centre_m": c, "amplitude_m": a, "frequency_hz": f, "cycles": int(cycles),
                   "start": start, "speed_m_s": a * omega, "initial_rest_s": rest, "final_dwell_s": dwell}
    return Trajectory(grid, np.clip(pos, 0.0, NOMINAL.stroke_m), vel, acc, (0, n), 0, name, dt_s, description)


def _with_description(traj: Trajectory, description: dict[str, Any]) -> Trajectory:
    return Trajectory(traj.time_s, traj.position_m, traj.velocity_m_s, traj.acceleration_m_s2, traj.evaluation_window,
                      traj.direction, traj.name, traj.dt_s, description)


def _check_kind(kind: Any) -> None:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")


def _check_direction(direction: Any, accepted: tuple[int, ...]) -> int:
    if isinstance(direction, bool) or not isinstance(direction, (int, np.integer)) or int(direction) not in accepted:
        raise ValueError(f"direction must be one of {accepted}, got {direction!r}")
    return int(direction)


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise TypeError(f"{name} must be a finite real number, got {value!r}")
    return float(value)
