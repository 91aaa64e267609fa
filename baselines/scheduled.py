"""Both thesis sets scheduled on the position sensor's noise, with a flow feed-forward.

The high-performance sets are the better ones on a clean sensor and fall into a limit cycle
on a noisy one (docs/hp_noise.md); the conservative sets are the robust ones. Which sensor
an episode has shows in the measured position itself: its third difference over 1 ms
samples is below 0.5 um rms on every clean validation episode that does not oscillate (its
running mean reaches some 5 um at the ramps' velocity steps) and about sqrt(20) times the noise
std, 43 um, with the calibrated sensor (section 8.2). :class:`ScheduledController` keeps a
running mean of its square (time constant 20 ms), hands over from the conservative set
(where every episode starts) to the high-performance one within 50 ms once that rms falls
below 10 um, and back when it rises above.

On a clean sensor the same figure shows the high-performance sets' other failure: on some
randomised plants (the negative set, and the blend on it) they fall into a growing oscillation,
1.7-4.5 um rms in the third difference, with no noise at all. On the validation suite's clean
episodes that rms stayed above 1 um for at most 0.23 s at a stretch where nothing oscillated
(the ramps' velocity steps) and for 2.0-2.9 s where it did; after 0.5 s above 1 um on a clean
sensor the conservative set takes over for the rest of the episode.

Either way a flow feed-forward is added to the servo command, the speed at which the piston
pump alone delivers the reference flow 10 ms ahead (the observation's first velocity
preview), ``gain * A_p v_ref(t + 10 ms) / (D_p / 2 pi)`` (table A.1's A_p and D_p, eq. 2.6
without leakage and compression): the lead makes up for the servo's and the pressure
build-up's lag, which the ramps' velocity steps show (validation ramps 11.1 -> 8.3 mm/s
positive, 13.7 -> 10.3 negative against the feed-forward on v_ref(t)). The thesis sets have
only the velocity feed-forward into their velocity loop (section 7.1). The gain per
direction was chosen on the validation suite (docs/agents.md, "The scheduled base").

This is not a thesis controller: it is reported beside the thesis sets, never in place of
them, and is a base for residual RL (``train.py --residual scheduled``).
"""
from __future__ import annotations

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL

from .controllers import ServoLimit, Signals
from .designs import ACTIVE_DAMPING_FLOW_GAIN_M3_RAD, PISTON_AREA_M2

NOISE_THRESHOLD_M = 10e-6
"""rms third difference of the measured position above which the sensor counts as noisy."""
NOISE_TIME_CONSTANT_S = 0.02
"""Time constant of the running mean of the squared third difference."""
HANDOVER_S = 0.05
"""Time the output takes to move from one set to the other."""
OSCILLATION_THRESHOLD_M = 1e-6
"""rms third difference above which a clean-sensor episode counts as oscillating ..."""
OSCILLATION_HOLD_S = 0.5
"""... once it has stayed there this long (then the conservative set runs to the episode's end)."""
FEED_FORWARD_GAINS = {"positive": 1.0, "negative": 0.9, "full": 1.0}
"""Flow feed-forward gain per direction (1 = the piston pump's ideal flow)."""
_FLOW_SPEED_RAD_S_PER_M_S = PISTON_AREA_M2 / ACTIVE_DAMPING_FLOW_GAIN_M3_RAD
"""A_p / K_q: servo speed per m/s of piston velocity at the piston pump's ideal flow."""
_OWN = 7
"""State columns of the schedule: [weight of the clean set, mean square, x(k-1), x(k-2), x(k-3),
time above the oscillation threshold, 1 once it has been held]."""


class ScheduledController:
    """The clean-sensor set (``clean``), the noisy-sensor set (``noisy``) and the flow
    feed-forward; any two controllers of :mod:`baselines.controllers` (same interface)."""

    def __init__(self, clean, noisy, feed_forward_gain: float, sample_time_s: float = CONTROL_PERIOD_S) -> None:
        if isinstance(feed_forward_gain, bool) or not isinstance(feed_forward_gain, (int, float)) \
                or not 0.0 <= feed_forward_gain <= 2.0:
            raise ValueError(f"feed_forward_gain must be a number in [0, 2], got {feed_forward_gain!r}")
        self.clean = clean
        self.noisy = noisy
        self.feed_forward_gain = float(feed_forward_gain)
        self._sample_time_s = sample_time_s
        self._mean_rate = sample_time_s / NOISE_TIME_CONSTANT_S
        self._handover_rate = sample_time_s / HANDOVER_S
        self._split = _OWN + clean.state_size
        self.state_size = self._split + noisy.state_size

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, self.state_size))

    def _parts(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return state[:, _OWN:self._split], state[:, self._split:]

    def start(self, s: Signals, rows: np.ndarray, state: np.ndarray) -> None:
        """Reset ``rows`` in place: on the noisy set, the sensor taken as noisy until shown clean."""
        state[rows, 0] = 0.0
        state[rows, 1] = (2.0 * NOISE_THRESHOLD_M) ** 2
        state[rows, 2:5] = s.position[rows, None]
        state[rows, 5:_OWN] = 0.0
        clean, noisy = self._parts(state)
        self.clean.start(s, rows, clean)
        self.noisy.start(s, rows, noisy)

    def clean_weight(self, state: np.ndarray) -> np.ndarray:
        """Share of the clean-sensor set in each row's output (0: noisy set only)."""
        return state[:, 0].copy()

    def step(self, s: Signals, state: np.ndarray,
             servo_limit_rad_s: ServoLimit = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(servo speed rad/s, spool fraction in [0, 1], next state), as the thesis sets'."""
        third_difference = s.position - 3.0 * state[:, 2] + 3.0 * state[:, 3] - state[:, 4]
        mean_square = state[:, 1] + self._mean_rate * (third_difference * third_difference - state[:, 1])
        clean = mean_square < NOISE_THRESHOLD_M ** 2
        oscillating = clean & (mean_square >= OSCILLATION_THRESHOLD_M ** 2)
        above_s = np.where(oscillating, state[:, 5] + self._sample_time_s, 0.0)
        latched = (state[:, 6] > 0.0) | (above_s >= OSCILLATION_HOLD_S)
        target = (clean & ~latched).astype(np.float64)
        weight = state[:, 0] + np.clip(target - state[:, 0], -self._handover_rate, self._handover_rate)
        clean_state, noisy_state = self._parts(state)
        servo_clean, spool_clean, clean_next = self.clean.step(s, clean_state, servo_limit_rad_s)
        servo_noisy, spool_noisy, noisy_next = self.noisy.step(s, noisy_state, servo_limit_rad_s)
        ahead = s.reference_velocity_previews[:, 0] if s.reference_velocity_previews.size else s.reference_velocity
        feed_forward = self.feed_forward_gain * _FLOW_SPEED_RAD_S_PER_M_S * ahead
        servo = weight * servo_clean + (1.0 - weight) * servo_noisy + feed_forward
        limit = NOMINAL.servo_speed_limit_rad_s if servo_limit_rad_s is None else servo_limit_rad_s
        servo = np.clip(servo, -limit, limit)
        new = np.empty_like(state)
        new[:, 0], new[:, 1] = weight, mean_square
        new[:, 2], new[:, 3], new[:, 4] = s.position, state[:, 2], state[:, 3]
        new[:, 5], new[:, 6] = above_s, latched
        new[:, _OWN:self._split], new[:, self._split:] = clean_next, noisy_next
        return servo, weight * spool_clean + (1.0 - weight) * spool_noisy, new
