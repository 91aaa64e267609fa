"""Thesis controllers behind the stable-baselines3 ``predict`` interface.

The policy reads only the observation vector (``svdp_gym.task.observation`` layout) and keeps one
controller state row per environment, so it drops into ``evaluate_policy`` or a hand-written
loop over a ``VectorEnv`` unchanged.

Action[0] is servo speed / the env's servo limit (``SvdpEnv.servo_speed_limit_rad_s``: the
episode's ``SvdpParameters.servo_speed_limit_rad_s``, e.g. set through ``params``). The
observation does not carry that limit, so the policy is told it: ``make(...,
servo_limit_rad_s=...)`` or, after each ``env.reset``,
``policy.set_servo_limit(env.unwrapped.servo_speed_limit_rad_s)``.
The default is the nominal limit (``svdp_gym.constants.NOMINAL``).
"""
from __future__ import annotations

import numpy as np

from svdp_gym.constants import DIRECTION_SIGNS
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.observation import INDEX, PREVIEW_STEPS, SCALES, SIZE

from .controllers import BlendedController, CascadeController, Signals, SwitchedController
from .designs import CONTROLLER_DESIGNS
from .scheduled import FEED_FORWARD_GAINS, ScheduledController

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

    ``servo_limit_rad_s`` is the env's servo speed limit: the controller saturates (and its
    anti-windup acts) there, and action[0] = servo speed / limit. A scalar, or one value per
    env row for a ``VectorEnv`` whose envs draw different limits.
    """

    def __init__(self, controller, name: str, direction: str,
                 servo_limit_rad_s: float | np.ndarray = NOMINAL.servo_speed_limit_rad_s) -> None:
        self.controller = controller
        self.name = name
        self.direction = direction
        self._state: np.ndarray | None = None
        self.set_servo_limit(servo_limit_rad_s)

    def __repr__(self) -> str:
        return f"BaselinePolicy(name={self.name!r}, direction={self.direction!r})"

    @property
    def servo_limit_rad_s(self) -> float | np.ndarray:
        """Servo speed limit (rad/s) the commands are limited to and scaled by."""
        return self._servo_limit

    def set_servo_limit(self, servo_limit_rad_s: float | np.ndarray) -> None:
        """Use the env's limit from now on (call after each ``reset`` of a randomised env).

        Controller states are kept, so it may be called between ``reset`` and the first
        ``predict`` of an episode as well as mid-episode.
        """
        try:
            if servo_limit_rad_s is None or isinstance(servo_limit_rad_s, (bool, np.bool_)):
                raise TypeError
            lim = np.asarray(servo_limit_rad_s, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"servo_limit_rad_s must be a number or a 1-D array of numbers (rad/s), "
                            f"got {type(servo_limit_rad_s).__name__}") from None
        if lim.ndim > 1 or lim.size == 0 or not np.all(np.isfinite(lim)) or not np.all(lim > 0.0):
            raise ValueError("servo_limit_rad_s must be a finite value > 0 (rad/s) or a 1-D array of them, "
                             f"got {servo_limit_rad_s!r}")
        self._servo_limit = float(lim) if lim.ndim == 0 else lim.copy()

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
        lim = self._servo_limit
        if np.ndim(lim) == 1 and np.size(lim) != n:
            raise ValueError(f"servo_limit_rad_s has {np.size(lim)} entries, the observation batch {n} rows")
        signals = observation_signals(obs)
        if starts.any():
            self.controller.start(signals, starts, state)
        servo, spool, state = self.controller.step(signals, state, lim)
        action = np.empty((n, 2), dtype=np.float32)
        action[:, 0] = servo / lim
        action[:, 1] = 2.0 * spool - 1.0  # spool fraction [0, 1] -> action [-1, 1]
        np.clip(np.nan_to_num(action, nan=0.0), -1.0, 1.0, out=action)
        self._state = state
        return (action[0] if single else action), state


_ALL_DIRECTIONS = tuple(DIRECTION_SIGNS)
_DIRECTIONS = {
    "conservative": _ALL_DIRECTIONS,
    "high_performance": _ALL_DIRECTIONS,
    "blended": tuple(d for d, sign in DIRECTION_SIGNS.items() if sign == 0),
    "scheduled": _ALL_DIRECTIONS,
}


def _scheduled(direction: str, feed_forward_gain: float | None = None) -> ScheduledController:
    clean = BlendedController() if direction == "full" else CascadeController(
        CONTROLLER_DESIGNS[f"high_performance_{direction}"])
    noisy = SwitchedController(CONTROLLER_DESIGNS["conservative_positive"], CONTROLLER_DESIGNS["conservative_negative"]) \
        if direction == "full" else CascadeController(CONTROLLER_DESIGNS[f"conservative_{direction}"])
    gain = FEED_FORWARD_GAINS[direction] if feed_forward_gain is None else feed_forward_gain
    return ScheduledController(clean, noisy, gain)


def available() -> list[str]:
    """Names accepted by :func:`make`."""
    return list(_DIRECTIONS)


def make(name: str, direction: str = "full", servo_limit_rad_s: float | np.ndarray | None = None,
         **kwargs) -> BaselinePolicy:
    """Policy of controller family ``name`` for motion ``direction``.

    "conservative" / "high_performance": the thesis set of that direction; "full" switches
    between the positive and negative set on the sign of the reference velocity
    (:class:`SwitchedController`). "blended": the section 7.4 tanh blend of the two
    high-performance sets, "full" only; ``kwargs`` go to :class:`BlendedController`
    (switching_velocity_m_s, switching_margin_m_s) or :class:`SwitchedController` (deadband_m_s).
    "scheduled": not a thesis set (:mod:`baselines.scheduled`), reported beside them:
    conservative on a noisy sensor, high-performance (the blend on "full") on a clean one,
    plus a flow feed-forward; ``feed_forward_gain`` (default per direction) is its option.
    ``servo_limit_rad_s``: the env's servo speed limit (default nominal, see
    :meth:`BaselinePolicy.set_servo_limit`).
    """
    if name not in _DIRECTIONS:
        raise ValueError(f"name must be one of {available()}, got {name!r}")
    if direction not in _DIRECTIONS[name]:
        raise ValueError(f"direction for {name!r} must be one of {_DIRECTIONS[name]}, got {direction!r}")
    if name == "scheduled":
        controller = _scheduled(direction, **kwargs)
    elif name == "blended":
        controller = BlendedController(**kwargs)
    elif direction == "full":
        controller = SwitchedController(CONTROLLER_DESIGNS[f"{name}_positive"],
                                        CONTROLLER_DESIGNS[f"{name}_negative"], **kwargs)
    else:
        if kwargs:
            raise ValueError(f"{name!r} on direction {direction!r} takes no options, got {sorted(kwargs)}")
        controller = CascadeController(CONTROLLER_DESIGNS[f"{name}_{direction}"])
    if servo_limit_rad_s is None:
        servo_limit_rad_s = NOMINAL.servo_speed_limit_rad_s
    return BaselinePolicy(controller, name, direction, servo_limit_rad_s)
