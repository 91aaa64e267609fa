"""User trajectories: arrays, a dict of arrays or a function, resampled onto the control period."""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.task.trajectory import Trajectory, _check_direction, _check_positive_float


def from_arrays(
    time_s: Any,
    position_m: Any,
    velocity_m_s: Any = None,
    acceleration_m_s2: Any = None,
    dt_s: float = CONTROL_PERIOD_S,
    *,
    direction: int = 0,
    name: str = "custom",
) -> Trajectory:
    """Resample a user trajectory (any strictly increasing times) onto the dt_s grid.

    Times are shifted to start at 0; the grid ends at the last whole step inside the data.
    Missing velocity / acceleration come from np.gradient on the user's own samples (second
    order, non-uniform spacing allowed) and are then interpolated linearly like the position.
    The evaluation window is the whole trajectory.
    """
    dt_s = _check_positive_float("dt_s", dt_s)
    t = _as_1d("time_s", time_s)
    x = _as_1d("position_m", position_m)
    if x.size != t.size:
        raise ValueError(f"position_m has {x.size} samples, time_s has {t.size}: lengths must match")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("time_s must be strictly increasing")
    v = np.gradient(x, t) if velocity_m_s is None else _same_length("velocity_m_s", velocity_m_s, t.size)
    a = np.gradient(v, t) if acceleration_m_s2 is None else _same_length("acceleration_m_s2", acceleration_m_s2, t.size)
    t = t - t[0]
    n = int(math.floor(t[-1] / dt_s + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"time_s must span at least one step dt_s = {dt_s} s, spans {t[-1]} s")
    grid = np.arange(n) * dt_s
    return Trajectory(
        grid, np.interp(grid, t, x), np.interp(grid, t, v), np.interp(grid, t, a),
        (0, n), _check_direction(direction, (-1, 0, 1)), name, dt_s,
    )


def from_callable(
    fn: Callable[[float], tuple[float, float, float]],
    duration_s: float,
    dt_s: float = CONTROL_PERIOD_S,
    *,
    direction: int = 0,
    name: str = "callable",
) -> Trajectory:
    """Sample fn(t) -> (position, velocity, acceleration) at t = 0, dt_s, ... <= duration_s."""
    if not callable(fn):
        raise TypeError(f"fn must be callable, got {type(fn).__name__}")
    duration_s = _check_positive_float("duration_s", duration_s)
    dt_s = _check_positive_float("dt_s", dt_s)
    n = int(math.floor(duration_s / dt_s + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"duration_s must be >= dt_s = {dt_s} s, got {duration_s}")
    grid = np.arange(n) * dt_s
    values = np.empty((n, 3))
    for k, tk in enumerate(grid):
        values[k] = _callable_sample(fn(float(tk)), float(tk))
    return Trajectory(
        grid, values[:, 0], values[:, 1], values[:, 2], (0, n),
        _check_direction(direction, (-1, 0, 1)), name, dt_s,
    )


def _callable_sample(out: Any, t: float) -> tuple[float, float, float]:
    """fn(t)'s value as three floats, or a TypeError that says what fn must return."""
    expected = "fn(t) must return a sequence (position_m, velocity_m_s, acceleration_m_s2) of 3 real numbers"
    if isinstance(out, (str, bytes, Mapping)) or not isinstance(out, (tuple, list, np.ndarray)):
        raise TypeError(f"{expected}, got {type(out).__name__} {out!r} at t = {t} s")
    if (isinstance(out, np.ndarray) and out.ndim != 1) or len(out) != 3:
        raise TypeError(f"{expected}, got {np.shape(out)} values at t = {t} s")
    if any(isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) for v in out):
        raise TypeError(f"{expected}, got {out!r} at t = {t} s")
    return (float(out[0]), float(out[1]), float(out[2]))


def _as_1d(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a 1-D array of real numbers") from exc
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(f"{name} must be 1-D with at least 2 samples, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _same_length(name: str, value: Any, size: int) -> np.ndarray:
    arr = _as_1d(name, value)
    if arr.size != size:
        raise ValueError(f"{name} has {arr.size} samples, time_s has {size}: lengths must match")
    return arr


_ARRAY_KEYS = ("time_s", "position_m", "velocity_m_s", "acceleration_m_s2", "dt_s")


def _from_mapping(spec: Mapping[str, Any], direction: int) -> Trajectory:
    """A dict spec resampled onto the control period: its ``dt_s`` is the spacing of the user's
    own samples (time_s = k dt_s when time_s is left out), never the env's period."""
    unknown = set(spec) - set(_ARRAY_KEYS)
    if unknown or "position_m" not in spec or not ({"time_s", "dt_s"} & set(spec)):
        raise ValueError(
            f"a dict spec needs position_m and time_s or dt_s (the spacing of its samples), optional keys "
            f"velocity_m_s, acceleration_m_s2; got {sorted(map(str, spec))}"
        )
    arrays = {key: spec[key] for key in _ARRAY_KEYS[:4] if key in spec}
    if "dt_s" in spec:
        spacing = _check_positive_float("dt_s", spec["dt_s"])
        if "time_s" in spec:
            t = _as_1d("time_s", spec["time_s"])
            if np.max(np.abs(np.diff(t) - spacing)) > 1e-6 * spacing:
                raise ValueError(
                    f"dt_s = {spacing} s is the spacing of the dict's samples, but time_s is not spaced by it: "
                    "give time_s or dt_s, or both in agreement"
                )
        else:
            n = _as_1d("position_m", spec["position_m"]).size
            arrays["time_s"] = np.arange(n) * spacing
    return from_arrays(**arrays, dt_s=CONTROL_PERIOD_S, direction=direction)
