"""Position sensor and SA2 sliding-mode velocity estimator (thesis section 8.2).

The test rig measures only the piston position; its noise is white (figure 8.1), and the
velocity fed back to the controllers is estimated with the second-order sliding algorithm
(SA2) of Schmidt et al. (2013), eq. (8.5), run at the 1 kHz control rate. The thesis
reports a 5.8 mm/s rms velocity-estimate error but neither the noise level nor the SA2
gain delta, so both are chosen here:

* ``delta_m_s2 = 2.0``: eq. (8.5) converges in finite time for delta > |x''|max. The
  quintic reference peaks at 0.44 m/s^2; the closed loop adds its 8 Hz resonance on top,
  so delta is ~4.5x the reference peak. Larger delta only adds chatter: the explicit-Euler
  SA2 at 1 ms chatters by about 0.7 mm/s rms per m/s^2 of delta even without noise
  (1.4 mm/s at delta = 2, 7 mm/s at delta = 10), which would leave no room for the 5.8 mm/s
  budget. During the ramp's velocity steps the estimate is slew-limited (z moves at
  1.1 delta) and lags for some tens of ms, as a real SA2 would.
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
from svdp_gym.trajectories import Trajectory, quintic

SA2_TARGET_RMS_M_S = 5.8e-3
"""SA2 velocity-estimate rms error measured on the rig (section 8.2)."""

SA2_CALIBRATED_NOISE_STD_M = 9.4e-6
"""Position noise std giving SA2_TARGET_RMS_M_S with the default SensorConfig on quintic(+1).

Reproduce with:
    python -c "from svdp_gym.sensors import calibrate_noise_std; print(calibrate_noise_std())"
"""

VELOCITY_SOURCES = ("sa2", "true")


@dataclass(frozen=True)
class SensorConfig:
    """Position-sensor noise and the SA2 estimator of eq. (8.5).

    position_noise_std_m: white Gaussian noise on the measured position (0 = ideal sensor).
    delta_m_s2: the SA2 design parameter delta (an acceleration bound, see module docs).
    k1, k2: the fixed SA2 coefficients 1.5 and 1.1 of eq. (8.5).
    velocity_source: "sa2" (the rig's estimate) or "true" (the perfect velocity signal the
    high-performance designs of section 7.3 assume).
    """

    position_noise_std_m: float = SA2_CALIBRATED_NOISE_STD_M
    delta_m_s2: float = 2.0
    k1: float = 1.5
    k2: float = 1.1
    sample_time_s: float = CONTROL_PERIOD_S
    velocity_source: str = "sa2"

    def __post_init__(self) -> None:
        _real("position_noise_std_m", self.position_noise_std_m, lower=0.0, upper=1e-2, allow_lower=True)
        _real("delta_m_s2", self.delta_m_s2, lower=0.0, upper=1e4)
        _real("k1", self.k1, lower=0.0, upper=100.0)
        _real("k2", self.k2, lower=0.0, upper=100.0)
        _real("sample_time_s", self.sample_time_s, lower=0.0, upper=0.1)
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f"velocity_source must be one of {VELOCITY_SOURCES}, got {self.velocity_source!r}")

    @classmethod
    def ideal(cls) -> "SensorConfig":
        """Noise-free position and the true velocity."""
        return cls(position_noise_std_m=0.0, velocity_source="true")


def _real(name: str, value: Any, *, lower: float, upper: float, allow_lower: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    low_ok = v >= lower if allow_lower else v > lower
    if not (math.isfinite(v) and low_ok and v <= upper):
        bracket = "[" if allow_lower else "("
        raise ValueError(f"{name} must be in {bracket}{lower}, {upper}], got {value}")
    return v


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

    __slots__ = ("config", "_std", "_use_sa2", "sa2")

    def __init__(self, config: SensorConfig | None = None) -> None:
        self.config = SensorConfig() if config is None else config
        if not isinstance(self.config, SensorConfig):
            raise TypeError(f"config must be a SensorConfig, got {type(self.config).__name__}")
        self._std = self.config.position_noise_std_m
        self._use_sa2 = self.config.velocity_source == "sa2"
        self.sa2 = SA2Differentiator(self.config)

    def reset(self, position_m: float, velocity_m_s: float = 0.0) -> None:
        """Restart the estimator on the true initial state (the rig starts at rest)."""
        self.sa2.reset(position_m, velocity_m_s)

    def measure(
        self, position_m: float, velocity_m_s: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """(measured position, velocity signal) from the true state; draws one normal if noisy."""
        x = position_m + self._std * rng.standard_normal() if self._std > 0.0 else position_m
        v = self.sa2.update(x) if self._use_sa2 else velocity_m_s
        return x, v

    def __getstate__(self) -> tuple[SensorConfig, SA2Differentiator]:
        return (self.config, self.sa2)

    def __setstate__(self, state: tuple[SensorConfig, SA2Differentiator]) -> None:
        self.config, self.sa2 = state
        self._std = self.config.position_noise_std_m
        self._use_sa2 = self.config.velocity_source == "sa2"


def sa2_velocity_rms_error(
    noise_std_m: float,
    trajectory: Trajectory | None = None,
    config: SensorConfig | None = None,
    seed: int = 0,
) -> float:
    """RMS of (SA2 estimate - reference velocity) over the whole trajectory, in m/s.

    The estimator is fed the trajectory's own position plus N(0, noise_std_m^2) noise
    drawn from ``np.random.default_rng(seed)``, and starts on the first position at rest.
    """
    _real("noise_std_m", noise_std_m, lower=0.0, upper=1e-2, allow_lower=True)
    traj = quintic(1) if trajectory is None else trajectory
    if not isinstance(traj, Trajectory):
        raise TypeError(f"trajectory must be a Trajectory, got {type(traj).__name__}")
    sa2 = SA2Differentiator(config, float(traj.position_m[0]))
    noise = np.random.default_rng(seed).standard_normal(len(traj)) * float(noise_std_m)
    measured = (traj.position_m + noise).tolist()
    update = sa2.update
    est = np.fromiter((update(x) for x in measured), dtype=np.float64, count=len(measured))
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
