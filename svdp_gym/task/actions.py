"""The env's action: checked before anything advances (a refused action leaves the env as it was)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def validate_action(action: Any) -> tuple[float, float]:
    """The two entries of ``action`` as floats, or ValueError if it is not two finite real numbers.

    The common case, a float or integer numpy array of shape (2,), is checked first and fast.
    """
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind in "fiu":
        a0, a1 = action.tolist()
    else:
        if isinstance(action, (str, bytes, dict)):
            raise ValueError(f"action must be an array of shape (2,), got {type(action).__name__}")
        raw = np.asarray(action, dtype=object if not isinstance(action, np.ndarray) else None)
        if raw.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {raw.shape}")
        if raw.dtype.kind == "b" or any(isinstance(a, (bool, np.bool_)) for a in raw.tolist()):
            raise ValueError(f"action must hold real numbers in [-1, 1], not booleans, got {action!r}")
        if raw.dtype.kind not in "fiuO" or any(
                not isinstance(a, (int, float, np.integer, np.floating)) for a in raw.tolist()):
            raise ValueError(f"action must hold real numbers in [-1, 1], got {action!r}")
        try:
            arr = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"action must be an array of shape (2,) of real numbers, got {action!r}") from exc
        a0, a1 = arr.tolist()
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise ValueError(f"action must be finite, got [{a0}, {a1}]")
    return a0, a1
