"""The reference type of the task: a trajectory sampled on a fixed grid, and its shared checks.

A :class:`Trajectory` holds position, velocity and acceleration on ``time_s = k dt_s``, the
evaluation window of its metrics, its direction and a plain description; the thesis'
trajectories (:mod:`svdp_gym.task.trajectories`), the drawn references
(:mod:`svdp_gym.task.references`) and the user's (:mod:`svdp_gym.task.user_trajectories`) are
all of this type.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL


@dataclass(frozen=True)
class Trajectory:
    """A reference sampled every ``dt_s`` from t = 0; arrays are read-only float64."""

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    evaluation_window: tuple[int, int]
    direction: int
    name: str
    dt_s: float = CONTROL_PERIOD_S
    description: Mapping[str, float | int | str] = field(default_factory=dict, compare=False)
    """Plain values that say how the reference was built (family, start_m, speed_m_s, ...), for
    logs and the env's reset info; kept as a copy, ignored by ``==``."""
    _final: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_positive_float("dt_s", self.dt_s)
        arrays = {}
        for key in ("time_s", "position_m", "velocity_m_s", "acceleration_m_s2"):
            arr = np.array(getattr(self, key), dtype=np.float64)  # copy: the caller keeps theirs
            if arr.ndim != 1:
                raise ValueError(f"{key} must be 1-D, got shape {arr.shape}")
            if arr.size < 2:
                raise ValueError(f"{key} must have at least 2 samples, got {arr.size}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{key} must be finite")
            arr.flags.writeable = False
            arrays[key] = arr
        n = arrays["time_s"].size
        for key, arr in arrays.items():
            if arr.size != n:
                raise ValueError(f"{key} has {arr.size} samples, time_s has {n}: lengths must match")
        t = arrays["time_s"]
        if abs(t[0]) > 1e-9 or np.max(np.abs(np.diff(t) - self.dt_s)) > 1e-6 * self.dt_s + 1e-12:
            raise ValueError(f"time_s must start at 0 and be spaced by dt_s = {self.dt_s} s")
        pos = arrays["position_m"]
        if pos.min() < 0.0 or pos.max() > NOMINAL.stroke_m:
            raise ValueError(
                f"position_m must lie in [0, {NOMINAL.stroke_m}] m (the stroke L_c), got [{pos.min():.4f}, {pos.max():.4f}]"
            )
        if isinstance(self.direction, bool) or not isinstance(self.direction, (int, np.integer)):
            raise TypeError(f"direction must be an int in (-1, 0, 1), got {self.direction!r}")
        if int(self.direction) not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or +1, got {self.direction}")
        window = tuple(self.evaluation_window)
        if len(window) != 2 or not all(isinstance(i, (int, np.integer)) for i in window):
            raise TypeError(f"evaluation_window must be a tuple of two ints, got {self.evaluation_window!r}")
        start, stop = int(window[0]), int(window[1])
        if not 0 <= start < stop <= n:
            raise ValueError(f"evaluation_window must satisfy 0 <= start < stop <= {n}, got {window}")
        if not isinstance(self.name, str):
            raise TypeError(f"name must be a str, got {type(self.name).__name__}")
        object.__setattr__(self, "description", _plain_description(self.description))
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "direction", int(self.direction))
        object.__setattr__(self, "evaluation_window", (start, stop))
        object.__setattr__(self, "dt_s", float(self.dt_s))
        object.__setattr__(self, "_final", (float(pos[-1]), 0.0, 0.0))

    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        """Time of the last sample."""
        return float(self.time_s[-1])

    def sample(self, k: int) -> tuple[float, float, float]:
        """(position, velocity, acceleration) at step k; after the end hold the final position at rest."""
        if k < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        if k >= self.time_s.size:
            return self._final
        return (float(self.position_m[k]), float(self.velocity_m_s[k]), float(self.acceleration_m_s2[k]))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return (
            self.name == other.name
            and self.direction == other.direction
            and self.evaluation_window == other.evaluation_window
            and self.dt_s == other.dt_s
            and all(
                np.array_equal(getattr(self, k), getattr(other, k))
                for k in ("time_s", "position_m", "velocity_m_s", "acceleration_m_s2")
            )
        )


def _plain_description(description: Any) -> dict[str, float | int | str]:
    """A copy of ``description`` with str keys and finite float / int / str values only."""
    if not isinstance(description, Mapping):
        raise TypeError(f"description must be a mapping of str to float, int or str, got {type(description).__name__}")
    out: dict[str, float | int | str] = {}
    for key, value in description.items():
        if not isinstance(key, str):
            raise TypeError(f"description keys must be str, got {key!r}")
        if isinstance(value, str):
            out[key] = value
        elif isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
            out[key] = int(value)
        elif isinstance(value, (float, np.floating)) and math.isfinite(value):
            out[key] = float(value)
        else:
            raise TypeError(f"description[{key!r}] must be a finite float, an int or a str, got {value!r}")
    return out


def _check_positive_float(name: str, value: Any, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value}")
    return value


def _check_direction(direction: Any, accepted: tuple[int, ...] = (1, -1)) -> int:
    if isinstance(direction, bool) or not isinstance(direction, (int, np.integer)):
        raise TypeError(f"direction must be an int in {accepted}, got {direction!r}")
    if int(direction) not in accepted:
        raise ValueError(f"direction must be one of {accepted}, got {direction}")
    return int(direction)
