"""Position sensor and SA2 sliding-mode velocity estimator (thesis section 8.2).

The test rig measures only the piston position; its noise is white (figure 8.1), and the
velocity fed back to the controllers is estimated with the second-order sliding algorithm
(SA2) of Schmidt et al. (2013), eq. (8.5), run at the 1 kHz control rate. The thesis
reports a 5.8 mm/s rms velocity-estimate error but neither the noise level nor the SA2
gain delta, so both are chosen here:

* ``delta_m_s2 = 2.0``: eq. (8.5) converges in finite time for delta > |x''|max. The
  quintic reference peaks at 0.44 m/s^2; the closed loop adds its 8 Hz resonance on top,
  so delta is ~4.5x the reference peak. Larger delta adds chatter: the explicit-Euler
  SA2 at 1 ms chatters by about 0.7 mm/s rms per m/s^2 of delta even without noise
  (1.4 mm/s at delta = 2, 7 mm/s at delta = 10), which would leave no room for the 5.8 mm/s
  budget. During the ramp's velocity steps the estimate is slew-limited (z moves at
  1.1 delta) and lags for some tens of ms, as a real SA2 would. That slew-rate lag is what
  makes the high-performance loops bistable under noise at delta = 2 (a 13-28 Hz limit
  cycle; delta >= 4 removes it on the thesis quintic): docs/hp_noise.md.
* the position noise std ``SA2_CALIBRATED_NOISE_STD_M``: chosen with
  :func:`calibrate_noise_std` so that SA2, fed the positive quintic reference position plus
  Gaussian noise, has 5.8 mm/s rms velocity error.

All randomness comes from a ``numpy.random.Generator`` supplied by the caller.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.task.trajectories import Trajectory, quintic

SA2_TARGET_RMS_M_S = 5.8e-3
"""SA2 velocity-estimate rms error measured on the rig (section 8.2)."""

SA2_CALIBRATED_NOISE_STD_M = 9.4e-6
"""Position noise std giving SA2_TARGET_RMS_M_S with the default SensorConfig on quintic(+1).

Reproduce with:
    python -c "from svdp_gym.task.sensors import calibrate_noise_std; print(calibrate_noise_std())"
"""

VELOCITY_SOURCES = ("sa2", "true")


FILTER_CUTOFF_RANGE_RAD_S = (1.0, 3000.0)
"""Accepted cut-off of the velocity low-pass (0 switches it off): below the 3142 rad/s Nyquist
frequency of the 1 kHz sampling."""


@dataclass(frozen=True)
class SensorConfig:
    """Position-sensor noise, the SA2 estimator of eq. (8.5) and an optional low-pass on its output.

    position_noise_std_m: white Gaussian noise on the measured position, [0, 0.01] m (0 = ideal sensor).
    delta_m_s2: the SA2 design parameter delta (an acceleration bound, see module docs), (0, 1e4].
    k1, k2: the fixed SA2 coefficients 1.5 and 1.1 of eq. (8.5), each in (0, 100].
    sample_time_s: the SA2 (and filter) step; must be the control period, since the env runs
    the sensor once per 1 ms period (chapter 8's 1 kHz PLC), and a different step would
    integrate eq. (8.5) with a period the measurements do not have.
    velocity_source: "sa2" (the rig's estimate) or "true" (the perfect velocity signal the
    high-performance designs of section 7.3 assume).
    velocity_filter_cutoff_rad_s: cut-off of a second-order low-pass on the SA2 estimate
    (section 8.2 places the rig's at 500 rad/s), 0 = none, else in [1, 3000] rad/s; "sa2" only.
    velocity_filter_damping: its damping ratio, [0.1, 5]; the default 1/sqrt(2) (Butterworth)
    puts the -3 dB point at the cut-off.
    """

    position_noise_std_m: float = SA2_CALIBRATED_NOISE_STD_M
    delta_m_s2: float = 2.0
    k1: float = 1.5
    k2: float = 1.1
    sample_time_s: float = CONTROL_PERIOD_S
    velocity_source: str = "sa2"
    velocity_filter_cutoff_rad_s: float = 0.0
    velocity_filter_damping: float = 1.0 / math.sqrt(2.0)

    def __post_init__(self) -> None:
        checked = {
            "position_noise_std_m": _real("position_noise_std_m", self.position_noise_std_m, lower=0.0, upper=1e-2,
                                          allow_lower=True),
            "delta_m_s2": _real("delta_m_s2", self.delta_m_s2, lower=0.0, upper=1e4),
            "k1": _real("k1", self.k1, lower=0.0, upper=100.0),
            "k2": _real("k2", self.k2, lower=0.0, upper=100.0),
            "sample_time_s": _real("sample_time_s", self.sample_time_s, lower=0.0, upper=0.1),
            "velocity_filter_cutoff_rad_s": _real("velocity_filter_cutoff_rad_s", self.velocity_filter_cutoff_rad_s,
                                                  lower=0.0, upper=FILTER_CUTOFF_RANGE_RAD_S[1], allow_lower=True),
            "velocity_filter_damping": _real("velocity_filter_damping", self.velocity_filter_damping,
                                             lower=0.1, upper=5.0, allow_lower=True),
        }
        if abs(checked["sample_time_s"] - CONTROL_PERIOD_S) > 1e-6 * CONTROL_PERIOD_S:
            raise ValueError(
                f"sample_time_s must be the control period {CONTROL_PERIOD_S} s (the env runs the sensor once per "
                f"period), got {self.sample_time_s}"
            )
        checked["sample_time_s"] = CONTROL_PERIOD_S  # a float32 copy of it steps with the exact period
        cutoff = checked["velocity_filter_cutoff_rad_s"]
        if 0.0 < cutoff < FILTER_CUTOFF_RANGE_RAD_S[0]:
            raise ValueError(
                f"velocity_filter_cutoff_rad_s must be 0 (no filter) or in [{FILTER_CUTOFF_RANGE_RAD_S[0]}, "
                f"{FILTER_CUTOFF_RANGE_RAD_S[1]}] rad/s, got {self.velocity_filter_cutoff_rad_s}"
            )
        if not isinstance(self.velocity_source, str):
            raise TypeError(f"velocity_source must be a str, one of {VELOCITY_SOURCES}, got "
                            f"{type(self.velocity_source).__name__}")
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f"velocity_source must be one of {VELOCITY_SOURCES}, got {self.velocity_source!r}")
        if cutoff > 0.0 and self.velocity_source != "sa2":
            raise ValueError(
                f"velocity_filter_cutoff_rad_s filters the SA2 estimate: it must be 0 with velocity_source="
                f"{self.velocity_source!r}, got {cutoff}"
            )
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def ideal(cls) -> "SensorConfig":
        """Noise-free position and the true velocity."""
        return cls(position_noise_std_m=0.0, velocity_source="true")


def _real(name: str, value: Any, *, lower: float, upper: float, allow_lower: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    low_ok = v >= lower if allow_lower else v > lower
    if not (math.isfinite(v) and low_ok and v <= upper):
        bracket = "[" if allow_lower else "("
        raise ValueError(f"{name} must be in {bracket}{lower}, {upper}], got {value}")
    return v


class LowPass2:
    """Second-order low-pass w^2 / (s^2 + 2 zeta w s + w^2), discretised with Tustin (eq. 8.1) as
    the rig's PLC filters were (section 8.1); transposed direct form II, plain floats."""

    __slots__ = ("_b0", "_b1", "_b2", "_a1", "_a2", "_s1", "_s2")

    def __init__(self, cutoff_rad_s: float, damping: float, sample_time_s: float = CONTROL_PERIOD_S) -> None:
        ts = _real("sample_time_s", sample_time_s, lower=0.0, upper=0.1)
        w = _real("cutoff_rad_s", cutoff_rad_s, lower=0.0, upper=math.pi / ts)  # below Nyquist
        zeta = _real("damping", damping, lower=0.0, upper=100.0)
        k = 2.0 / ts
        a0 = k * k + 2.0 * zeta * w * k + w * w
        self._b0 = w * w / a0
        self._b1 = 2.0 * self._b0
        self._b2 = self._b0
        self._a1 = (2.0 * w * w - 2.0 * k * k) / a0
        self._a2 = (k * k - 2.0 * zeta * w * k + w * w) / a0
        self.reset(0.0)

    def reset(self, value: float) -> None:
        """Steady state at ``value`` (input = output = value)."""
        self._s1 = (1.0 - self._b0) * value
        self._s2 = (self._b2 - self._a2) * value

    def update(self, value: float) -> float:
        y = self._b0 * value + self._s1
        self._s1 = self._b1 * value - self._a1 * y + self._s2
        self._s2 = self._b2 * value - self._a2 * y
        return y

    def __getstate__(self) -> tuple[float, ...]:
        return (self._b0, self._b1, self._b2, self._a1, self._a2, self._s1, self._s2)

    def __setstate__(self, state: tuple[float, ...]) -> None:
        self._b0, self._b1, self._b2, self._a1, self._a2, self._s1, self._s2 = state


def velocity_filter(config: SensorConfig) -> LowPass2 | None:
    """The configured low-pass on the SA2 estimate, or None without one."""
    if config.velocity_filter_cutoff_rad_s == 0.0:
        return None
    return LowPass2(config.velocity_filter_cutoff_rad_s, config.velocity_filter_damping, config.sample_time_s)


class SA2Differentiator:
    """Explicit-Euler SA2 of eq. (8.5); plain floats so one update costs about a microsecond.

    State: x_hat (estimated position) and z (the integral term, an acceleration integral).
    The returned estimate is d(x_hat)/dt, the output the thesis feeds back.
    Picklable and deep-copyable (only floats in slots).
    """

    __slots__ = ("_c1", "_c2", "_ts", "x_hat", "z", "velocity")

    def __init__(self, config: SensorConfig | None = None, position_m: float = 0.0) -> None:
        cfg = SensorConfig() if config is None else config
        if not isinstance(cfg, SensorConfig):
            raise TypeError(f"config must be a SensorConfig, got {type(cfg).__name__}")
        self._c1 = cfg.k1 * math.sqrt(cfg.delta_m_s2)
        self._c2 = cfg.k2 * cfg.delta_m_s2
        self._ts = cfg.sample_time_s
        self.reset(position_m)

    def reset(self, position_m: float, velocity_m_s: float = 0.0) -> None:
        """Start at rest (or at a known velocity) on the given position."""
        x = float(position_m)
        v = float(velocity_m_s)
        if not (math.isfinite(x) and math.isfinite(v)):
            raise ValueError(f"position_m and velocity_m_s must be finite, got {position_m}, {velocity_m_s}")
        self.x_hat = x
        self.z = v
        self.velocity = v

    def update(self, measured_position_m: float) -> float:
        """One 1 kHz step with a new position measurement; returns the velocity estimate."""
        e = self.x_hat - measured_position_m  # eq. (8.5)
        if e > 0.0:
            xdot = self.z - self._c1 * math.sqrt(e)
            self.z -= self._c2 * self._ts
        elif e < 0.0:
            xdot = self.z + self._c1 * math.sqrt(-e)
            self.z += self._c2 * self._ts
        elif e == 0.0:
            xdot = self.z
        else:  # NaN
            raise ValueError(f"measured_position_m must be finite, got {measured_position_m}")
        self.x_hat += xdot * self._ts
        self.velocity = xdot
        return xdot

    def state(self) -> tuple[float, float, float]:
        """(x_hat, z, last estimate), enough to resume exactly."""
        return (self.x_hat, self.z, self.velocity)

    def set_state(self, state: tuple[float, float, float]) -> None:
        """Restore a tuple from :meth:`state`."""
        x_hat, z, velocity = (float(s) for s in state)
        self.x_hat, self.z, self.velocity = x_hat, z, velocity

    def __getstate__(self) -> tuple[float, float, float, float, float, float]:
        return (self._c1, self._c2, self._ts, self.x_hat, self.z, self.velocity)

    def __setstate__(self, state: tuple[float, float, float, float, float, float]) -> None:
        self._c1, self._c2, self._ts, self.x_hat, self.z, self.velocity = state


class PositionSensor:
    """Noisy position measurement plus the configured velocity signal, one call per step."""

    __slots__ = ("config", "_std", "_use_sa2", "sa2", "filter")

    def __init__(self, config: SensorConfig | None = None) -> None:
        self.config = SensorConfig() if config is None else config
        if not isinstance(self.config, SensorConfig):
            raise TypeError(f"config must be a SensorConfig, got {type(self.config).__name__}")
        self._std = self.config.position_noise_std_m
        self._use_sa2 = self.config.velocity_source == "sa2"
        self.sa2 = SA2Differentiator(self.config)
        self.filter = velocity_filter(self.config)

    def reset(self, position_m: float, velocity_m_s: float = 0.0) -> None:
        """Restart the estimator (and its filter) on the true initial state (the rig starts at rest)."""
        self.sa2.reset(position_m, velocity_m_s)
        if self.filter is not None:
            self.filter.reset(float(velocity_m_s))

    def measure(
        self, position_m: float, velocity_m_s: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """(measured position, velocity signal) from the true state; draws one normal if noisy."""
        x = position_m + self._std * rng.standard_normal() if self._std > 0.0 else position_m
        if not self._use_sa2:
            return x, velocity_m_s
        v = self.sa2.update(x)
        return x, (v if self.filter is None else self.filter.update(v))

    def __getstate__(self) -> tuple[SensorConfig, SA2Differentiator, LowPass2 | None]:
        return (self.config, self.sa2, self.filter)

    def __setstate__(self, state: tuple[SensorConfig, SA2Differentiator, LowPass2 | None]) -> None:
        self.config, self.sa2, self.filter = state
        self._std = self.config.position_noise_std_m
        self._use_sa2 = self.config.velocity_source == "sa2"


def sa2_velocity_rms_error(
    noise_std_m: float,
    trajectory: Trajectory | None = None,
    config: SensorConfig | None = None,
    seed: int = 0,
) -> float:
    """RMS of (velocity estimate - reference velocity) over the whole trajectory, in m/s.

    The estimate is SA2's, passed through the config's low-pass if it has one. The estimator
    is fed the trajectory's own position plus N(0, noise_std_m^2) noise drawn from
    ``np.random.default_rng(seed)``, and starts on the first position at rest.
    """
    _real("noise_std_m", noise_std_m, lower=0.0, upper=1e-2, allow_lower=True)
    traj = quintic(1) if trajectory is None else trajectory
    if not isinstance(traj, Trajectory):
        raise TypeError(f"trajectory must be a Trajectory, got {type(traj).__name__}")
    cfg = SensorConfig() if config is None else config
    if not isinstance(cfg, SensorConfig):
        raise TypeError(f"config must be a SensorConfig, got {type(cfg).__name__}")
    if abs(traj.dt_s - cfg.sample_time_s) > 1e-9 * cfg.sample_time_s:
        raise ValueError(f"trajectory.dt_s must equal the sensor's sample_time_s {cfg.sample_time_s} s, got {traj.dt_s}")
    sa2 = SA2Differentiator(cfg, float(traj.position_m[0]))
    noise = np.random.default_rng(seed).standard_normal(len(traj)) * float(noise_std_m)
    measured = (traj.position_m + noise).tolist()
    update = sa2.update
    lowpass = velocity_filter(cfg)
    if lowpass is None:
        est = np.fromiter((update(x) for x in measured), dtype=np.float64, count=len(measured))
    else:
        smooth = lowpass.update
        est = np.fromiter((smooth(update(x)) for x in measured), dtype=np.float64, count=len(measured))
    return float(np.sqrt(np.mean((est - traj.velocity_m_s) ** 2)))


def calibrate_noise_std(
    target_rms_m_s: float = SA2_TARGET_RMS_M_S,
    trajectory: Trajectory | None = None,
    config: SensorConfig | None = None,
    seed: int = 0,
    rel_tol: float = 1e-3,
) -> float:
    """Position noise std (m) that gives SA2 ``target_rms_m_s`` rms velocity error.

    Why: the thesis gives the estimate's 5.8 mm/s rms error, not the sensor noise, so the
    noise is backed out of it. Bisection in log(std) on :func:`sa2_velocity_rms_error`
    with common random numbers (one seed), default trajectory quintic(+1). The result for
    the defaults is stored as SA2_CALIBRATED_NOISE_STD_M (rounded to 2 digits).
    """
    target = _real("target_rms_m_s", target_rms_m_s, lower=0.0, upper=1.0)
    floor = sa2_velocity_rms_error(0.0, trajectory, config, seed)
    if target <= floor:
        raise ValueError(
            f"target_rms_m_s must exceed the noise-free SA2 error {floor:.3e} m/s, got {target}"
        )
    lo, hi = 1e-9, 1e-2
    if sa2_velocity_rms_error(hi, trajectory, config, seed) < target:
        raise ValueError(f"target_rms_m_s = {target} is not reached below 1e-2 m of noise")
    while hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        if sa2_velocity_rms_error(mid, trajectory, config, seed) < target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)
