"""Physical parameters of the SvDP plant (thesis appendix A, table A.1), SI units.

One frozen dataclass holds every constant of the nonlinear model. Variants and
randomisation use :func:`dataclasses.replace`; :func:`randomize` draws a variant over the
documented ranges from a caller-supplied :class:`numpy.random.Generator`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
BAR_TO_PA = 1e5


@dataclass(frozen=True)
class SvdpParameters:
    """Constants of the nonlinear SvDP model. Each field names its thesis source."""

    # --- cylinder and mechanical load -------------------------------------------------
    piston_area_m2: float = 6.2e-3
    """A_p, table A.1."""
    rod_area_m2: float = 3.1e-3
    """A_r (annulus area), table A.1; alpha = A_r / A_p = 0.5."""
    stroke_m: float = 0.863
    """L_c, table A.1."""
    viscous_friction_positive_n_s_m: float = 9.9e3
    """B_v+ for positive piston velocity, table A.1 (fitted in section 2.2.3)."""
    viscous_friction_negative_n_s_m: float = 19.8e3
    """B_v- for negative piston velocity, table A.1."""
    coulomb_friction_n: float = 450.0
    """F_c, section 2.2.2 / appendix B.3."""
    coulomb_velocity_scale_m_s: float = 2e-3
    """tanh smoothing of Coulomb friction, F_c tanh(v / scale); section 2.1 calls its gradient a
    tuning factor and gives no value. 2 mm/s: below 1 % of the cruise speed."""
    equivalent_mass_scale: float = 1.0
    """Multiplier on the reconstructed M_eq(x_p) table (figure 2.9); randomisation only."""
    end_stop_stiffness_n_m: float = 1e9
    """Stiffness of the end stops at 0 and L_c (not in the thesis: a physical steel stop)."""
    end_stop_damping_n_s_m: float = 2e6
    """Damping of the end stops, about critical for the ~900 kg equivalent mass."""

    # --- lines and leakage ------------------------------------------------------------
    leakage_piston_m3_s_pa: float = 2.25e-12
    """C_pLeak, eq. (2.4), table A.1."""
    leakage_rod_m3_s_pa: float = 0.24e-12
    """C_rLeak, eq. (2.4), table A.1."""
    line_volume_piston_m3: float = 1.11e-3
    """V_pline, table A.1."""
    line_volume_rod_m3: float = 1.11e-3
    """V_rline, table A.1."""
    pump_volume_piston_m3: float = 0.1e-3
    """V_pP between the piston-side pump and its check valves (eq. 2.7). Not given in the
    thesis; 0.1 l is a short hose and manifold, and 0.05-0.2 l barely moves the results
    (docs/model.md, tests/test_plant.py::test_pump_volume_choice_barely_matters)."""
    pump_volume_rod_m3: float = 0.1e-3
    """V_rP (eq. 2.8), same choice as V_pP."""

    # --- pumps and servo drive --------------------------------------------------------
    displacement_piston_m3_rev: float = 28e-6
    """D_p, table 2.4 / A.1."""
    displacement_rod_m3_rev: float = 14.7e-6
    """D_r, table A.1, which prints it as a second "D_p"; it is D_r, since D_r / (alpha D_p)
    = 1.05 (eq. 3.24)."""
    efficiency_offset_piston: float = 0.0
    """Added to the 28 cc volumetric efficiency map, result capped at 1 (figure 2.14's +-2 %)."""
    efficiency_offset_rod: float = 0.0
    """Added to the 14.7 cc volumetric efficiency map, result capped at 1."""
    servo_natural_frequency_rad_s: float = 2.0 * math.pi * 100.0
    """omega_n,m of eq. (2.15), table 2.5: 100 Hz (loaded down to 80 Hz)."""
    servo_damping: float = 0.35
    """zeta_m of eq. (2.15), table 2.5 (loaded up to 0.65)."""
    servo_speed_limit_rad_s: float = 3000.0 * RPM_TO_RAD_S
    """Servo speed reference limit, +-3000 rpm: the pumps' maximum speed (table 2.4), to which
    section 7.1.2 limits the reference. Table 2.4's 500 rpm minimum is a data-sheet figure that
    the thesis itself runs below (+-250 rpm, table 5.1), so it is no model limit."""

    # --- valves -----------------------------------------------------------------------
    prv_flow_gain_m3_s_pa: float = 166.7e-6 / BAR_TO_PA
    """k_PRV of eq. (2.10): 166.7e-6 m^3/s per bar (table A.1 prints the unit per Pa)."""
    prv_time_constant_s: float = 2e-3
    """tau_PRV, eq. (2.10)."""
    prv_crack_piston_pa: float = 170e5
    """Piston-side relief setting, 170 bar (chapter 2 introduction, section 2.1.1)."""
    prv_crack_rod_pa: float = 200e5
    """Rod-side relief setting, 200 bar (section 2.1.1; table A.1's single p_crack of 200e5)."""
    pdv_time_constant_s: float = 16e-3
    """tau_PDV, section 2.1.2 (first-order spool dynamics)."""
    check_valve_gain: float = 13.2e-6
    """k_CV of eq. (2.11)-(2.12), table A.1, m^2 sqrt(m^3/kg): Q = k_CV sqrt(dp)."""
    check_valve_transition_pa: float = 500.0
    """Transition of the square-root check valve law (regularisation, not in the thesis): below
    5 mbar the valve opens along a cubic with zero slope at 0 (components.check_valve_flow)."""
    spring_check_valve_crack_pa: float = 2.5e5
    """p_spring of eq. (2.13), table A.1 and chapter 2's introduction: 2.5 bar, the floor of
    table 5.1 (section 2.1.3's "1.5 bar" is an erratum)."""
    spring_check_valve_time_constant_s: float = 1e-3
    """tau_CV of eq. (2.14)."""

    # --- fluid ------------------------------------------------------------------------
    oil_bulk_modulus_pa: float = 5000e5
    """beta_F of eq. (2.17), table A.1, as fitted in section 2.2.3 (section 2.1.6's 10 000 bar is
    the value before the fit)."""
    air_content_atm: float = 0.005
    """epsilon_A0 of eq. (2.19): 0.5 % air at atmospheric pressure (table A.1, where it is
    printed as eta_A)."""
    adiabatic_constant: float = 1.4
    """c_ad of eq. (2.18)."""
    atmospheric_pressure_pa: float = 1e5
    """p_atm of eq. (2.19)."""
    bulk_modulus_pressure_floor_pa: float = 1e4
    """Eq. (2.19) is evaluated at the gauge pressure as listed, the reading under which both
    linear models of section 5.5 give the same M_eq(650 mm) (docs/model.md); it is singular at
    0, so pressures below 0.1 bar use the 0.1 bar value."""
    tank_pressure_pa: float = 0.0
    """p_T, gauge."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise TypeError(f"{field.name} must be a real number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ValueError(f"{field.name} must be finite, got {value}")
        offsets = ("efficiency_offset_piston", "efficiency_offset_rod", "tank_pressure_pa")
        for field in dataclasses.fields(self):
            if field.name not in offsets and getattr(self, field.name) <= 0.0:
                raise ValueError(f"{field.name} must be > 0, got {getattr(self, field.name)}")
        for name in offsets[:2]:
            if not -0.2 <= getattr(self, name) <= 0.2:
                raise ValueError(f"{name} must be within [-0.2, 0.2], got {getattr(self, name)}")

    @property
    def area_ratio(self) -> float:
        """alpha = A_r / A_p."""
        return self.rod_area_m2 / self.piston_area_m2


@dataclass(frozen=True)
class RandomizationRanges:
    """Ranges of :func:`randomize`, all uniform. Sources: figure 2.14 (+-2 % efficiency),
    section 2.2.1 (loaded servo 80-100 Hz, zeta 0.35-0.65), section 2.1.6 (air content below
    1 %); mass and friction ranges are engineering margins on the fitted values."""

    efficiency_offset: tuple[float, float] = (-0.02, 0.02)
    equivalent_mass_scale: tuple[float, float] = (0.9, 1.1)
    air_content_atm: tuple[float, float] = (0.0025, 0.01)
    friction_scale: tuple[float, float] = (0.8, 1.2)
    servo_natural_frequency_hz: tuple[float, float] = (80.0, 100.0)
    servo_damping: tuple[float, float] = (0.35, 0.65)


def randomize(
    params: SvdpParameters, rng: np.random.Generator, ranges: RandomizationRanges = RandomizationRanges()
) -> SvdpParameters:
    """A variant of ``params`` drawn uniformly over ``ranges`` (independent pump offsets)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    friction = rng.uniform(*ranges.friction_scale)
    return dataclasses.replace(
        params,
        efficiency_offset_piston=float(rng.uniform(*ranges.efficiency_offset)),
        efficiency_offset_rod=float(rng.uniform(*ranges.efficiency_offset)),
        equivalent_mass_scale=float(rng.uniform(*ranges.equivalent_mass_scale)),
        air_content_atm=float(rng.uniform(*ranges.air_content_atm)),
        viscous_friction_positive_n_s_m=params.viscous_friction_positive_n_s_m * friction,
        viscous_friction_negative_n_s_m=params.viscous_friction_negative_n_s_m * friction,
        coulomb_friction_n=params.coulomb_friction_n * friction,
        servo_natural_frequency_rad_s=2.0 * math.pi * float(rng.uniform(*ranges.servo_natural_frequency_hz)),
        servo_damping=float(rng.uniform(*ranges.servo_damping)),
    )
