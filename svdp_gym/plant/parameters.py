"""Physical parameters of the SvDP plant (thesis appendix A, table A.1), SI units.

One frozen dataclass holds every constant of the nonlinear model. Variants and
randomisation use :func:`dataclasses.replace`; :func:`randomize` draws a variant over the
documented ranges from a caller-supplied :class:`numpy.random.Generator`.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import BAR_TO_PA, RPM_TO_RAD_S  # noqa: F401 (re-exported)


PARAMETER_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType({
    # cylinder and load: a bore of 1.1-36 cm; rod_area_m2 < piston_area_m2 is checked too
    "piston_area_m2": (1e-4, 0.1),
    "rod_area_m2": (1e-4, 0.1),
    # the plant also needs the stroke inside the M_eq / F_g position grid (check_table_coverage)
    "stroke_m": (0.05, 5.0),
    "viscous_friction_positive_n_s_m": (0.0, 1e6),
    "viscous_friction_negative_n_s_m": (0.0, 1e6),
    "coulomb_friction_n": (0.0, 1e5),
    "coulomb_velocity_scale_m_s": (1e-5, 0.1),  # > 0: the tanh smoothing divides by it
    "equivalent_mass_scale": (0.1, 10.0),
    "end_stop_stiffness_n_m": (1e6, 1e11),  # softer stops let the piston run far past 0 and L_c
    "end_stop_damping_n_s_m": (0.0, 1e8),
    # lines and leakage: 1e-10 m^3/(s Pa) is 0.6 l/min per bar, 44x the fitted C_pLeak
    "leakage_piston_m3_s_pa": (0.0, 1e-10),
    "leakage_rod_m3_s_pa": (0.0, 1e-10),
    "line_volume_piston_m3": (1e-5, 0.1),  # > 0: the continuity equations divide by the volumes
    "line_volume_rod_m3": (1e-5, 0.1),
    "pump_volume_piston_m3": (1e-6, 1e-2),
    "pump_volume_rod_m3": (1e-6, 1e-2),
    # pumps and servo: 1-1000 cm^3/rev; efficiencies +-20 points (figure 2.14 moves them by 2)
    "displacement_piston_m3_rev": (1e-6, 1e-3),
    "displacement_rod_m3_rev": (1e-6, 1e-3),
    "efficiency_offset_piston": (-0.2, 0.2),
    "efficiency_offset_rod": (-0.2, 0.2),
    "servo_natural_frequency_rad_s": (2.0 * math.pi * 1.0, 2.0 * math.pi * 1000.0),
    "servo_damping": (0.01, 5.0),
    # the plant also needs the limit inside the pump maps' speed grid, 3000 rpm (check_table_coverage)
    "servo_speed_limit_rad_s": (1.0 * RPM_TO_RAD_S, 10000.0 * RPM_TO_RAD_S),
    # valves: relief settings of 5-400 bar (the plant also needs them inside the pump maps' pressure grid)
    "prv_flow_gain_m3_s_pa": (1e-11, 1e-7),
    "prv_time_constant_s": (1e-4, 1.0),
    "prv_crack_piston_pa": (5e5, 400e5),
    "prv_crack_rod_pa": (5e5, 400e5),
    "pdv_time_constant_s": (1e-4, 1.0),
    "check_valve_gain": (1e-8, 1e-3),
    "check_valve_transition_pa": (1.0, 1e5),
    "spring_check_valve_crack_pa": (0.0, 20e5),
    "spring_check_valve_time_constant_s": (1e-4, 1.0),
    # fluid: 1000-30 000 bar oil; eq. (2.19) divides by epsilon_A0, and section 2.1.6 expects it
    # below 1 %, so 0.01 %-10 %; c_ad from isothermal (1) to the adiabatic exponent of a monatomic gas
    "oil_bulk_modulus_pa": (1e8, 3e9),
    "air_content_atm": (1e-4, 0.1),
    "adiabatic_constant": (1.0, 5.0 / 3.0),
    "atmospheric_pressure_pa": (5e4, 1.1e5),
    "bulk_modulus_pressure_floor_pa": (1e2, 1e6),
    "tank_pressure_pa": (0.0, 10e5),  # gauge; below the relief settings (checked)
    # model options beyond the thesis: weights from 0 (the thesis' equations) to 1
    "mass_derivative_term": (0.0, 1.0),
    "motoring_leakage": (0.0, 1.0),
    # air release (docs/lab.md): free air up to 20 %, pressures gauge, time constants 1 ms-10 min,
    # the vapour floor between 0 and 0.5 bar absolute
    "air_release": (0.0, 1.0),
    "air_content_low_atm": (1e-4, 0.2),
    "air_release_pressure_pa": (0.0, 50e5),
    "air_dissolution_pressure_pa": (1e4, 100e5),
    "air_release_time_constant_s": (1e-3, 600.0),
    "air_absorption_time_constant_s": (1e-3, 600.0),
    "vapour_pressure_pa": (0.0, 0.5e5),
})
"""Accepted closed range [low, high] of every :class:`SvdpParameters` field, SI units as the
field names say. Wide physical bounds around the thesis values, not a fit: they refuse
sign errors, unit slips (bar for Pa, % for fractions, rpm for rad/s) and values the model's
equations cannot take (a zero volume, zero air, zero smoothing)."""


def _checked_real(name: str, value: Any, accepted: tuple[float, float] | None = None) -> float:
    """``value`` as a float inside ``accepted`` (default: the field's PARAMETER_RANGES entry)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number (int, float or numpy scalar), got {type(value).__name__}")
    low, high = PARAMETER_RANGES[name] if accepted is None else accepted
    number = float(value)
    if not low <= number <= high:  # False for NaN
        raise ValueError(f"{name} must be a finite number in [{low:.6g}, {high:.6g}], got {value!r}")
    return number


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

    # --- model options beyond the thesis (docs/model.md, "Model options") -------------------
    mass_derivative_term: float = 0.0
    """Weight of 1/2 M_eq'(x_p) v^2 in the piston equation: 0 is eq. (2.1) as printed, 1 the
    energy-consistent d/dt(M_eq v) - 1/2 M_eq' v^2 = F."""
    motoring_leakage: float = 0.0
    """Weight of the motoring leakage law: 0 is eq. (2.16), Q = D eta omega in both directions;
    1 lets a pump driven by its pressure difference leak with the gradient, Q = D omega (2 - eta)."""
    air_release: float = 0.0
    """0: eq. (2.19)'s constant epsilon_A0; 1: the free air of each volume is a state that is
    released and absorbed (docs/lab.md, "Fluid model"). Only 0 and 1 are accepted."""
    air_content_low_atm: float = 0.02
    """Free air at equilibrium at and below ``air_release_pressure_pa`` (figure 2.7's upper end)."""
    air_release_pressure_pa: float = 2.5e5
    """Gauge pressure at and below which the equilibrium free air is ``air_content_low_atm``:
    the chambers' anti-cavitation floor p_T + p_spring (table A.1)."""
    air_dissolution_pressure_pa: float = 9e5
    """Gauge pressure above which the equilibrium free air is ``air_content_atm`` (smoothstep
    between): the low chamber's median pressure in the +-1000 rpm test of section 2.2.3."""
    air_release_time_constant_s: float = 0.5
    """Time constant of air coming out of solution."""
    air_absorption_time_constant_s: float = 5.0
    """Time constant of free air dissolving again (slower than release)."""
    vapour_pressure_pa: float = 2e3
    """Absolute pressure the option's cavitation floor holds every volume above."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, _checked_real(field.name, getattr(self, field.name)))
        if not self.rod_area_m2 < self.piston_area_m2:
            raise ValueError(
                f"rod_area_m2 (the annulus area A_r) must be smaller than piston_area_m2 = {self.piston_area_m2}, "
                f"got {self.rod_area_m2}"
            )
        floor = self.tank_pressure_pa + self.spring_check_valve_crack_pa
        for name in ("prv_crack_piston_pa", "prv_crack_rod_pa"):
            if not getattr(self, name) > floor:
                raise ValueError(
                    f"{name} must exceed the anti-cavitation floor tank_pressure_pa + spring_check_valve_crack_pa "
                    f"= {floor} Pa, got {getattr(self, name)}"
                )
        if self.air_release not in (0.0, 1.0):
            raise ValueError(f"air_release must be 0 (off) or 1 (on), got {self.air_release}")
        if not self.air_release_pressure_pa < self.air_dissolution_pressure_pa:
            raise ValueError(f"air_release_pressure_pa must be below air_dissolution_pressure_pa = "
                             f"{self.air_dissolution_pressure_pa} Pa, got {self.air_release_pressure_pa}")

    @property
    def area_ratio(self) -> float:
        """alpha = A_r / A_p."""
        return self.rod_area_m2 / self.piston_area_m2


NOMINAL = SvdpParameters()
"""The thesis parameters (appendix A); read ``NOMINAL.stroke_m``, ``NOMINAL.servo_speed_limit_rad_s``: for
the places that need the nominal value rather than an episode's (possibly randomised) one."""


def check_table_coverage(params: SvdpParameters, tables: Any) -> None:
    """Refuse parameters that reach outside the lookup tables (``svdp_gym.plant.tables.LookupTables``).

    Why: the tables are clamped at their grid ends, so a stroke longer than the M_eq / F_g
    position grid, a servo limit beyond the pump maps' speed grid or a relief setting above
    their pressure grid would run on held end values without a word. The tables are passed
    in (not imported) because ``tools/build_tables.py`` builds them from SvdpParameters.
    """
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    position_end = float(tables.position_grid_m[-1])
    speed_end = float(tables.pump_speed_grid_rad_s[-1])
    pressure_end = float(tables.pump_dp_grid_pa[-1])
    limits = (
        ("stroke_m", position_end, "the M_eq and F_g tables' position grid"),
        ("servo_speed_limit_rad_s", speed_end, "the pump efficiency maps' speed grid"),
        ("prv_crack_piston_pa", pressure_end, "the pump efficiency maps' pressure grid"),
        ("prv_crack_rod_pa", pressure_end, "the pump efficiency maps' pressure grid"),
    )
    for name, end, grid in limits:
        low = PARAMETER_RANGES[name][0]
        value = getattr(params, name)
        if value > end * (1.0 + 1e-6):  # float32 copies of the grid end pass
            raise ValueError(f"{name} must be in [{low:.6g}, {end:.6g}] ({grid} ends at {end:.6g}), got {value!r}")


@dataclass(frozen=True)
class RandomizationRanges:
    """Ranges of :func:`randomize`, all uniform. Sources: figure 2.14 (+-2 % efficiency),
    section 2.2.1 (loaded servo 80-100 Hz, zeta 0.35-0.65), section 2.1.6 (air content below
    1 %); mass and friction ranges are engineering margins on the fitted values.

    Each field is a (low, high) pair with low <= high inside the accepted range of the
    parameter it draws (:data:`PARAMETER_RANGES`; ``friction_scale`` in [0, 5], a factor on
    the three friction coefficients, ``servo_natural_frequency_hz`` in Hz)."""

    efficiency_offset: tuple[float, float] = (-0.02, 0.02)
    equivalent_mass_scale: tuple[float, float] = (0.9, 1.1)
    air_content_atm: tuple[float, float] = (0.0025, 0.01)
    friction_scale: tuple[float, float] = (0.8, 1.2)
    servo_natural_frequency_hz: tuple[float, float] = (80.0, 100.0)
    servo_damping: tuple[float, float] = (0.35, 0.65)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, _checked_pair(field.name, getattr(self, field.name)))


FRICTION_SCALE_RANGE = (0.0, 5.0)
"""Accepted range of ``RandomizationRanges.friction_scale``."""

_RANGE_TARGETS: Mapping[str, tuple[float, float]] = MappingProxyType({
    "efficiency_offset": PARAMETER_RANGES["efficiency_offset_piston"],
    "equivalent_mass_scale": PARAMETER_RANGES["equivalent_mass_scale"],
    "air_content_atm": PARAMETER_RANGES["air_content_atm"],
    "friction_scale": FRICTION_SCALE_RANGE,
    "servo_natural_frequency_hz": tuple(w / (2.0 * math.pi) for w in PARAMETER_RANGES["servo_natural_frequency_rad_s"]),
    "servo_damping": PARAMETER_RANGES["servo_damping"],
})


def _checked_pair(name: str, value: Any) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
        raise TypeError(f"{name} must be a (low, high) pair of real numbers, got {value!r}")
    accepted = _RANGE_TARGETS[name]
    low, high = (_checked_real(name, v, accepted) for v in value)
    if low > high:
        raise ValueError(f"{name} must have low <= high (each in [{accepted[0]:.6g}, {accepted[1]:.6g}]), got {value!r}")
    return (low, high)


def _variant(params: SvdpParameters, ranges: RandomizationRanges, end: int) -> dict[str, float]:
    """The replacements :func:`randomize` makes when every draw lands on ``end`` (0: low, 1: high)."""
    friction = ranges.friction_scale[end]
    return dict(
        efficiency_offset_piston=ranges.efficiency_offset[end],
        efficiency_offset_rod=ranges.efficiency_offset[end],
        equivalent_mass_scale=ranges.equivalent_mass_scale[end],
        air_content_atm=ranges.air_content_atm[end],
        viscous_friction_positive_n_s_m=params.viscous_friction_positive_n_s_m * friction,
        viscous_friction_negative_n_s_m=params.viscous_friction_negative_n_s_m * friction,
        coulomb_friction_n=params.coulomb_friction_n * friction,
        servo_natural_frequency_rad_s=2.0 * math.pi * ranges.servo_natural_frequency_hz[end],
        servo_damping=ranges.servo_damping[end],
    )


def check_randomization(params: SvdpParameters, ranges: RandomizationRanges) -> None:
    """Refuse ``ranges`` whose draws could give invalid parameters on top of ``params``.

    Every drawn field moves monotonically with its range ends and no cross-field check
    involves them, so both all-low and all-high variants being valid covers every draw.
    """
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    if not isinstance(ranges, RandomizationRanges):
        raise TypeError(f"ranges must be RandomizationRanges, got {type(ranges).__name__}")
    _check_ends(params, ranges)


@functools.lru_cache(maxsize=32)
def _check_ends(params: SvdpParameters, ranges: RandomizationRanges) -> None:
    """Cached: :func:`randomize` checks at every reset."""
    for end in (0, 1):
        try:
            dataclasses.replace(params, **_variant(params, ranges, end))
        except ValueError as exc:
            raise ValueError(f"ranges give invalid parameters at their {('low', 'high')[end]} ends: {exc}") from None


def randomize(
    params: SvdpParameters, rng: np.random.Generator, ranges: RandomizationRanges = RandomizationRanges()
) -> SvdpParameters:
    """A variant of ``params`` drawn uniformly over ``ranges`` (independent pump offsets).

    The arguments are checked before anything is drawn, so a refused call leaves ``rng`` as it was.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    check_randomization(params, ranges)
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
