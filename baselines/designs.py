"""The four controller sets of chapter 7 and their Tustin images at 1 ms (section 8.1).

A set is its continuous design (``ControllerDesign``: C_v(s), K_pos, K_pp, C_L, K_t); the
table ``CONTROLLER_DESIGNS`` holds the thesis' four, each next to the equations it takes
its gains from. ``discretise`` gives what the controllers of ``baselines.controllers`` run:
C_v(s) is split into a proportional part P and a proper F(s) in front of a free
integrator (for the conservative sets F is the second-order input filter K/(s+a)^2 and
P = 0, for the high-performance PI sets F = K_i and P = K_p). F and the integrator are
discretised separately with ``scipy.signal.cont2discrete(method="bilinear")``; since Tustin
is a substitution of s, the product of the two is exactly the Tustin image of C_v.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from svdp_gym.constants import BAR_TO_PA, CONTROL_PERIOD_S, DIRECTION_SIGNS, PRESSURE_LIMIT_BAR
from svdp_gym.plant.parameters import NOMINAL

SERVO_LIMIT_RAD_S = NOMINAL.servo_speed_limit_rad_s
"""Nominal servo speed limit (+-3000 rpm); an episode's own limit is passed to ``step``."""
PISTON_AREA_M2 = NOMINAL.piston_area_m2
AREA_RATIO = NOMINAL.rod_area_m2 / NOMINAL.piston_area_m2
ACTIVE_DAMPING_FLOW_GAIN_M3_RAD = NOMINAL.displacement_piston_m3_rev / (2.0 * np.pi)
"""K_q = D_p / (2 pi) = 4.456e-6 m^3/rad: turns the damping flow C_L p_L into servo speed (fig. 7.20)."""
PRESSURE_REFERENCE_PA = PRESSURE_LIMIT_BAR * BAR_TO_PA
"""p_p reference of the pressure loops (sections 7.2.2, 7.3.3): the 25 bar limit."""
DIRECTIONS = tuple(d for d, sign in DIRECTION_SIGNS.items() if sign != 0)
"""Directions a single controller set is designed for ("positive", "negative")."""


@dataclass(frozen=True)
class ControllerDesign:
    """One continuous controller set of chapter 7 (sections 7.1-7.3, docs/baselines.md).

    velocity_num/den: C_v(s) from velocity error (m/s) to servo speed (rad/s), with one
    free integrator. position_gain: K_pos, position error (m) to velocity correction
    (m/s). pressure_gain: K_pp, p_p error (Pa) to spool fraction (<= 0; 0 = no loop).
    active_damping_m3_s_pa: C_L on p_L. anti_windup_gain: K_t, servo excess (rad/s) to
    equivalent velocity error (m/s), tuned on the linear plant (see ``tune_anti_windup``).
    servo_limit_rad_s: the limit used when ``step`` is given none (nominal plant).
    """

    name: str
    direction: str
    velocity_num: tuple[float, ...]
    velocity_den: tuple[float, ...]
    position_gain: float
    pressure_gain: float = 0.0
    active_damping_m3_s_pa: float = 0.0
    anti_windup_gain: float = 0.0
    pressure_reference_pa: float = PRESSURE_REFERENCE_PA
    damping_flow_gain_m3_rad: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD
    area_ratio: float = AREA_RATIO
    servo_limit_rad_s: float = SERVO_LIMIT_RAD_S

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {self.direction!r}")
        den = np.asarray(self.velocity_den, dtype=float)
        num = np.asarray(self.velocity_num, dtype=float)
        if den.ndim != 1 or den.size < 2 or den[-1] != 0.0 or den[0] == 0.0:
            raise ValueError("velocity_den must be 1-D, highest power first, with a free integrator (last coefficient 0)")
        if num.ndim != 1 or num.size == 0 or num.size > den.size:
            raise ValueError("velocity_num must be 1-D and not of higher degree than velocity_den")
        if self.pressure_gain > 0.0:
            raise ValueError("pressure_gain must be <= 0 (G_22 has negative gain; 0 disables the loop)")
        for name in ("position_gain", "active_damping_m3_s_pa", "anti_windup_gain"):
            if getattr(self, name) < 0.0 or not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
        if self.servo_limit_rad_s <= 0.0 or self.damping_flow_gain_m3_rad <= 0.0:
            raise ValueError("servo_limit_rad_s and damping_flow_gain_m3_rad must be > 0")


# K_t: tuned (docs/baselines.md, anti-windup) on the thesis' linear plants: rms velocity error
# over 1.5 s after the saturating 187.5 mm/s step of the ramp trajectory (fig. 7.8). The
# minimum is flat over 1e-3..3e-3 for all four sets (e.g. cons+ 56.9 mm/s at K_t = 0,
# 50.1 at 2e-3; HP+ 21.6 -> 20.1 at 1e-3). The conservative anti-windup loop
# K_t K / (s (s+a)^2) is unstable beyond K_t = 2 a^3 / K (5.0e-3 cons+, 5.4e-3 cons-),
# hence 2e-3 there; for the PI sets 1e-3 is a tracking time constant 1/(K_i K_t) of
# 11 ms (HP+) and 6 ms (HP-).
CONTROLLER_DESIGNS: dict[str, ControllerDesign] = {
    d.name: d
    for d in (
        ControllerDesign(  # eq. (7.2), (7.4)
            "conservative_positive", "positive",
            (15.6e6,), tuple(np.polymul([1.0, 0.0], np.polymul([1.0, 34.0], [1.0, 34.0]))),
            position_gain=4.8, anti_windup_gain=2.0e-3,
        ),
        ControllerDesign(  # eq. (7.11), (7.13), (7.10)
            "conservative_negative", "negative",
            (96.26e6,), tuple(np.polymul([1.0, 0.0], np.polymul([1.0, 64.0], [1.0, 64.0]))),
            position_gain=7.5, pressure_gain=-2e-7, anti_windup_gain=2.0e-3,
        ),
        ControllerDesign(  # eq. (7.26), (7.27), C_L+ section 7.3.1
            "high_performance_positive", "positive",
            (3000.0, 3000.0 * 30.0), (1.0, 0.0),
            position_gain=11.2, active_damping_m3_s_pa=1.215e-9, anti_windup_gain=1.0e-3,
        ),
        ControllerDesign(  # eq. (7.29), (7.30), (7.28), C_L- section 7.3.1
            "high_performance_negative", "negative",
            (2750.0, 2750.0 * 60.0), (1.0, 0.0),
            position_gain=17.8, pressure_gain=-5.8e-7, active_damping_m3_s_pa=727.5e-12,
            anti_windup_gain=1.0e-3,
        ),
    )
}


@dataclass(frozen=True)
class DiscreteParts:
    """Tustin realisation of C_v = P + F(s)/s: state-space (A, B, C, D) of F and of 1/s."""

    proportional: float
    filter_ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    integrator_ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    filter_tf: tuple[np.ndarray, np.ndarray]
    integrator_tf: tuple[np.ndarray, np.ndarray]


def split_integrator(num: np.ndarray, den: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """C(s) = N / (s D) -> (P, F_num, F_den) with C = P + F / s and F proper."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    s_d = den  # = s * D
    d = den[:-1]
    p = num[0] / s_d[0] if num.size == s_d.size else 0.0
    rest = np.polysub(num, p * s_d)  # degree < deg(s D); F = rest / D
    rest = np.trim_zeros(rest, "f")
    if rest.size == 0:
        rest = np.array([0.0])
    return float(p), rest, d


def _tustin(num: np.ndarray, den: np.ndarray, ts: float):
    """Bilinear discretisation, returned as both (num_z, den_z) and discrete (A, B, C, D)."""
    num_z, den_z, _ = signal.cont2discrete((num, den), ts, method="bilinear")
    num_z = np.atleast_1d(np.squeeze(num_z))
    if den.size == 1:  # static gain: no state
        k = float(num[-1] / den[0])
        return (np.array([k]), np.array([1.0])), (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[k]]))
    a, b, c, d = signal.cont2discrete(signal.tf2ss(num, den), ts, method="bilinear")[:4]
    return (num_z, np.atleast_1d(den_z)), (a, b, c, d)


def discretise(design: ControllerDesign, sample_time_s: float = CONTROL_PERIOD_S) -> DiscreteParts:
    """Tustin (eq. 8.1) images of the velocity controller's parts at ``sample_time_s``."""
    if not sample_time_s > 0.0:
        raise ValueError(f"sample_time_s must be > 0, got {sample_time_s}")
    p, f_num, f_den = split_integrator(np.asarray(design.velocity_num), np.asarray(design.velocity_den))
    f_tf, f_ss = _tustin(f_num, f_den, sample_time_s)
    i_tf, i_ss = _tustin(np.array([1.0]), np.array([1.0, 0.0]), sample_time_s)
    return DiscreteParts(p, f_ss, i_ss, f_tf, i_tf)
