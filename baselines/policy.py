"""Thesis controllers behind the stable-baselines3 ``predict`` interface.

The policy reads only the observation vector (``svdp_gym.observation`` layout) and keeps one
controller state row per environment, so it drops into ``evaluate_policy`` or a hand-written
loop over a ``VectorEnv`` unchanged.
"""
from __future__ import annotations

import numpy as np

from svdp_gym.observation import INDEX, PREVIEW_STEPS, SCALES, SIZE

from .controllers import (
    CONTROLLER_DESIGNS,
    BlendedController,
    CascadeController,
    Signals,
    SwitchedController,
)

_PREVIEW_IDX = [INDEX[f"reference_velocity_preview_{k}ms"] for k in PREVIEW_STEPS]


def observation_signals(obs: np.ndarray) -> Signals:
    """Physical controller inputs (SI) from a batch of observations, shape (n, SIZE)."""
    phys = obs.astype(np.float64) * SCALES
    return Signals(
        position=phys[:, INDEX["position"]],
        velocity=phys[:, INDEX["velocity"]],
        p_piston=phys[:, INDEX["p_piston"]],
        p_rod=phys[:, INDEX["p_rod"]],
        reference_position=phys[:, INDEX["reference_position"]],
        reference_velocity=phys[:, INDEX["reference_velocity"]],
        reference_velocity_previews=phys[:, _PREVIEW_IDX],
    )


class BaselinePolicy:
    """A thesis controller as a policy: ``predict(obs, state, episode_start, deterministic)``.

    ``state`` is the controller state, an array of shape (n_envs, state_size). Pass back
    what ``predict`` returned (as ``evaluate_policy`` does) or pass None to use the state
    the policy keeps itself; either way the returned state is also kept internally. Rows
    whose ``episode_start`` is True (and all rows of a fresh state) are reset before the
    step, with the integrator preset so the first command has no damping bump. ``deterministic`` is
    accepted for compatibility; the controllers are deterministic anyway.
    """

    def __init__(self, controller, name: str, direction: str) -> None:
        self.controller = controller
        self.name = name
        self.direction = direction
        self._state: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"BaselinePolicy(name={self.name!r}, direction={self.direction!r})"

    def reset(self) -> None:
        """Forget all controller states (integrators, filters, selected set)."""
        self._state = None

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Action(s) in [-1, 1]: shape (2,) for one observation, (n_envs, 2) for a batch."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
        if obs.ndim != 2 or obs.shape[1] != SIZE:
            raise ValueError(f"observation must have shape ({SIZE},) or (n_envs, {SIZE}), got {np.shape(observation)}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation must be finite (no NaN or inf entries)")
        n = obs.shape[0]
        if state is None:
            state = self._state
        if state is None or np.shape(state) != (n, self.controller.state_size):
            if state is not None and state is not self._state:
                raise ValueError(f"state must have shape ({n}, {self.controller.state_size}), got {np.shape(state)}")
            state = self.controller.initial_state(n)
            fresh = True
        else:
            fresh = False
        state = np.array(state, dtype=np.float64, copy=True)
        if episode_start is not None:
            starts = np.array(episode_start, dtype=bool).reshape(-1)  # a copy: never write to the caller's array
            if starts.size == 1 and n > 1:
                starts = np.repeat(starts, n)
            if starts.size != n:
                raise ValueError(f"episode_start must have {n} entries, got {starts.size}")
        else:
            starts = np.zeros(n, dtype=bool)
        if fresh:
            starts[:] = True
        signals = observation_signals(obs)
        if starts.any():
            self.controller.start(signals, starts, state)
        servo, spool, state = self.controller.step(signals, state)
        action = np.empty((n, 2), dtype=np.float32)
        action[:, 0] = servo / self._servo_scale()
        action[:, 1] = 2.0 * spool - 1.0  # spool fraction [0, 1] -> action [-1, 1]
        np.clip(np.nan_to_num(action, nan=0.0), -1.0, 1.0, out=action)
        self._state = state
        return (action[0] if single else action), state

    def _servo_scale(self) -> float:
        return float(SCALES[INDEX["servo_speed"]])


_DIRECTIONS = {
    "conservative": ("positive", "negative", "full"),
    "high_performance": ("positive", "negative", "full"),
    "blended": ("full",),
}


def available() -> list[str]:
    """Names accepted by :func:`make`."""
    return list(_DIRECTIONS)


def make(name: str, direction: str = "full", **kwargs) -> BaselinePolicy:
    """Policy of controller family ``name`` for motion ``direction``.

    "conservative" / "high_performance": the thesis set of that direction; "full" switches
    between the positive and negative set on the sign of the reference velocity
    (:class:`SwitchedController`). "blended": the section 7.4 tanh blend of the two
    high-performance sets, "full" only; ``kwargs`` go to :class:`BlendedController`
    (switching_velocity_m_s, switching_margin_m_s) or :class:`SwitchedController` (deadband_m_s).
    """
    if name not in _DIRECTIONS:
        raise ValueError(f"name must be one of {available()}, got {name!r}")
    if direction not in _DIRECTIONS[name]:
        raise ValueError(f"direction for {name!r} must be one of {_DIRECTIONS[name]}, got {direction!r}")
    if name == "blended":
        controller = BlendedController(**kwargs)
    elif direction == "full":
        controller = SwitchedController(CONTROLLER_DESIGNS[f"{name}_positive"],
                                        CONTROLLER_DESIGNS[f"{name}_negative"], **kwargs)
    else:
        if kwargs:
            raise ValueError(f"{name!r} on direction {direction!r} takes no options, got {sorted(kwargs)}")
        controller = CascadeController(CONTROLLER_DESIGNS[f"{name}_{direction}"])
    return BaselinePolicy(controller, name, direction)
