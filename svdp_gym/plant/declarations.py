"""What the SvDP model's vectors hold: one declaration per state, algebraic variable and parameter.

:data:`STATES`, :data:`ALGEBRAICS` and :data:`PARAMETERS` list each entry once (index symbol,
name, unit, description). The names, the index constants the numba kernels use (``X_*``,
``A_*``, ``P_*``: plain module-level ints, which numba freezes as compile-time constants) and
the order of the packed parameter vector (:mod:`svdp_gym.plant.model`) are all derived from
them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

@dataclass(frozen=True)
class Quantity:
    """One entry of a model vector: its index constant's name, its name, unit and meaning."""

    symbol: str
    name: str
    unit: str
    description: str


@dataclass(frozen=True)
class State(Quantity):
    scale: float
    """Typical magnitude: sets finite-difference steps and absolute solver tolerances."""


PACKING_KINDS = ("field", "per_radian", "grid_start", "grid_step")


@dataclass(frozen=True)
class Parameter(Quantity):
    source: str
    """The field of :class:`SvdpParameters` or the grid of :class:`LookupTables` it comes from."""
    kind: str = "field"
    """How it is packed: "field" as it is, "per_radian" divided by 2 pi, "grid_start" /
    "grid_step" the first value / the spacing of a uniform table grid."""

    def __post_init__(self) -> None:
        if self.kind not in PACKING_KINDS:
            raise ValueError(f"kind must be one of {PACKING_KINDS}, got {self.kind!r}")


STATES: tuple[State, ...] = (
    State("X_POS", "piston_position_m", "m", "piston position x_p, 0 at the retracted stop", 1e-2),
    State("X_VEL", "piston_velocity_m_s", "m/s", "piston velocity", 1e-2),
    State("X_PP", "p_piston_pa", "Pa", "piston-chamber pressure p_p (gauge)", 1e5),
    State("X_PR", "p_rod_pa", "Pa", "rod-chamber pressure p_r", 1e5),
    State("X_PPP", "p_piston_pump_pa", "Pa", "pressure in V_pP, between the 28 cc pump and its check valves", 1e4),
    State("X_PRP", "p_rod_pump_pa", "Pa", "pressure in V_rP, between the 14.7 cc pump and its check valves", 1e4),
    State("X_W", "servo_speed_rad_s", "rad/s", "servo (pump shaft) speed omega_m", 10.0),
    State("X_WD", "servo_acceleration_rad_s2", "rad/s^2", "servo acceleration", 1e3),
    State("X_SPP", "spool_piston", "1", "piston-side proportional valve spool x_pV, 0 closed .. 1 open", 1e-2),
    State("X_SPR", "spool_rod", "1", "rod-side proportional valve spool x_rV", 1e-2),
    State("X_QP1", "relief_flow_piston_m3_s", "m^3/s", "lagged piston-side relief flow Q_p1", 1e-5),
    State("X_QR1", "relief_flow_rod_m3_s", "m^3/s", "lagged rod-side relief flow Q_r1", 1e-5),
    State("X_QP4", "spring_check_flow_piston_m3_s", "m^3/s", "lagged flow Q_p4 from V_pP to tank", 1e-5),
    State("X_QR4", "spring_check_flow_rod_m3_s", "m^3/s", "lagged flow Q_r4 from V_rP to tank", 1e-5),
    # the air-release option's free air (epsilon_A0 of eq. 2.19 as a state; 0 and constant when off)
    State("X_EP", "free_air_piston", "1", "free air in V_p, referred to p_atm (air-release option)", 1e-3),
    State("X_ER", "free_air_rod", "1", "free air in V_r, referred to p_atm", 1e-3),
    State("X_EPP", "free_air_piston_pump", "1", "free air in V_pP, referred to p_atm", 1e-3),
    State("X_ERP", "free_air_rod_pump", "1", "free air in V_rP, referred to p_atm", 1e-3),
)

ALGEBRAICS: tuple[Quantity, ...] = (
    Quantity("A_QPP", "pump_flow_piston_m3_s", "m^3/s", "Q_pP, into the piston chamber for omega > 0"),
    Quantity("A_QRP", "pump_flow_rod_m3_s", "m^3/s", "Q_rP, out of the rod chamber for omega > 0"),
    Quantity("A_QPV", "valve_flow_piston_m3_s", "m^3/s", "Q_pV, piston chamber to tank"),
    Quantity("A_QRV", "valve_flow_rod_m3_s", "m^3/s", "Q_rV, rod chamber to tank"),
    Quantity("A_QP1", "relief_flow_piston_m3_s", "m^3/s", "Q_p1 (the state)"),
    Quantity("A_QR1", "relief_flow_rod_m3_s", "m^3/s", "Q_r1 (the state)"),
    Quantity("A_QP2", "check_flow_piston_m3_s", "m^3/s", "Q_p2, V_pP to the piston chamber"),
    Quantity("A_QR2", "check_flow_rod_m3_s", "m^3/s", "Q_r2, V_rP to the rod chamber"),
    Quantity("A_QP3", "suction_flow_piston_m3_s", "m^3/s", "Q_p3, tank to V_pP"),
    Quantity("A_QR3", "suction_flow_rod_m3_s", "m^3/s", "Q_r3, tank to V_rP"),
    Quantity("A_QP4", "spring_check_flow_piston_m3_s", "m^3/s", "Q_p4 (the state), V_pP to tank"),
    Quantity("A_QR4", "spring_check_flow_rod_m3_s", "m^3/s", "Q_r4 (the state), V_rP to tank"),
    Quantity("A_QPL", "leakage_flow_piston_m3_s", "m^3/s", "Q_pL, piston-chamber line leakage"),
    Quantity("A_QRL", "leakage_flow_rod_m3_s", "m^3/s", "Q_rL, rod-chamber line leakage"),
    Quantity("A_QP4S", "spring_check_static_piston_m3_s", "m^3/s", "static flow Q_p4 lags behind"),
    Quantity("A_QR4S", "spring_check_static_rod_m3_s", "m^3/s", "static flow Q_r4 lags behind"),
    Quantity("A_QP1S", "relief_static_piston_m3_s", "m^3/s", "static flow Q_p1 lags behind"),
    Quantity("A_QR1S", "relief_static_rod_m3_s", "m^3/s", "static flow Q_r1 lags behind"),
    Quantity("A_BP", "bulk_modulus_piston_pa", "Pa", "beta at p_p"),
    Quantity("A_BR", "bulk_modulus_rod_pa", "Pa", "beta at p_r"),
    Quantity("A_BPP", "bulk_modulus_piston_pump_pa", "Pa", "beta in V_pP"),
    Quantity("A_BRP", "bulk_modulus_rod_pump_pa", "Pa", "beta in V_rP"),
    Quantity("A_MEQ", "equivalent_mass_kg", "kg", "M_eq(x_p), figure 2.9"),
    Quantity("A_FG", "gravity_force_n", "N", "F_g(x_p), > 0 against extension"),
    Quantity("A_FF", "friction_force_n", "N", "viscous and Coulomb friction"),
    Quantity("A_FS", "end_stop_force_n", "N", "end-stop spring-damper force"),
    Quantity("A_EP", "efficiency_piston_pump", "1", "volumetric efficiency of the 28 cc pump"),
    Quantity("A_ER", "efficiency_rod_pump", "1", "volumetric efficiency of the 14.7 cc pump"),
    Quantity("A_DMEQ", "equivalent_mass_slope_kg_m", "kg/m", "dM_eq/dx_p, the slope of the M_eq table"),
    Quantity("A_VP", "air_release_flow_piston_m3_s", "m^3/s", "volume the air coming out of solution takes in V_p"),
    Quantity("A_VR", "air_release_flow_rod_m3_s", "m^3/s", "the same in V_r"),
    Quantity("A_VPP", "air_release_flow_piston_pump_m3_s", "m^3/s", "the same in V_pP"),
    Quantity("A_VRP", "air_release_flow_rod_pump_m3_s", "m^3/s", "the same in V_rP"),
    Quantity("A_RP", "air_exchange_rate_piston_1_s", "1/s", "d(free air in V_p)/dt, release > 0"),
    Quantity("A_RR", "air_exchange_rate_rod_1_s", "1/s", "the same in V_r"),
    Quantity("A_RPP", "air_exchange_rate_piston_pump_1_s", "1/s", "the same in V_pP"),
    Quantity("A_RRP", "air_exchange_rate_rod_pump_1_s", "1/s", "the same in V_rP"),
)


def _field(symbol: str, field: str, unit: str, description: str) -> Parameter:
    return Parameter(symbol, field, unit, description, field)


def _grid(start_symbol: str, step_symbol: str, grid: str, unit: str) -> tuple[Parameter, Parameter]:
    """First value and spacing of the uniform grid ``grid`` (the kernels index it in O(1))."""
    return (Parameter(start_symbol, grid.replace("_grid", "_grid_start"), unit, f"first value of {grid}", grid,
                      "grid_start"),
            Parameter(step_symbol, grid.replace("_grid", "_grid_step"), unit, f"spacing of {grid}", grid,
                      "grid_step"))


PARAMETERS: tuple[Parameter, ...] = (
    _field("P_AP", "piston_area_m2", "m^2", "A_p"),
    _field("P_AR", "rod_area_m2", "m^2", "A_r"),
    _field("P_L", "stroke_m", "m", "L_c"),
    _field("P_BVP", "viscous_friction_positive_n_s_m", "N s/m", "B_v for v > 0"),
    _field("P_BVN", "viscous_friction_negative_n_s_m", "N s/m", "B_v for v < 0"),
    _field("P_FC", "coulomb_friction_n", "N", "F_c"),
    _field("P_FCS", "coulomb_velocity_scale_m_s", "m/s", "tanh smoothing of F_c"),
    _field("P_MS", "equivalent_mass_scale", "1", "multiplier on M_eq(x_p)"),
    _field("P_KS", "end_stop_stiffness_n_m", "N/m", "end-stop stiffness"),
    _field("P_DS", "end_stop_damping_n_s_m", "N s/m", "end-stop damping"),
    _field("P_CLP", "leakage_piston_m3_s_pa", "m^3/(s Pa)", "C_pLeak"),
    _field("P_CLR", "leakage_rod_m3_s_pa", "m^3/(s Pa)", "C_rLeak"),
    _field("P_VLP", "line_volume_piston_m3", "m^3", "V_pline"),
    _field("P_VLR", "line_volume_rod_m3", "m^3", "V_rline"),
    _field("P_VPP", "pump_volume_piston_m3", "m^3", "V_pP"),
    _field("P_VPR", "pump_volume_rod_m3", "m^3", "V_rP"),
    Parameter("P_DP", "displacement_piston_m3_rad", "m^3/rad", "D_p per radian", "displacement_piston_m3_rev",
              "per_radian"),
    Parameter("P_DR", "displacement_rod_m3_rad", "m^3/rad", "D_r per radian", "displacement_rod_m3_rev",
              "per_radian"),
    _field("P_EOP", "efficiency_offset_piston", "1", "offset on the 28 cc efficiency map"),
    _field("P_EOR", "efficiency_offset_rod", "1", "offset on the 14.7 cc efficiency map"),
    _field("P_WN", "servo_natural_frequency_rad_s", "rad/s", "omega_n,m"),
    _field("P_ZETA", "servo_damping", "1", "zeta_m"),
    _field("P_KPRV", "prv_flow_gain_m3_s_pa", "m^3/(s Pa)", "k_PRV"),
    _field("P_TPRV", "prv_time_constant_s", "s", "tau_PRV"),
    _field("P_CRP", "prv_crack_piston_pa", "Pa", "piston-side relief setting"),
    _field("P_CRR", "prv_crack_rod_pa", "Pa", "rod-side relief setting"),
    _field("P_TPDV", "pdv_time_constant_s", "s", "tau_PDV"),
    _field("P_KCV", "check_valve_gain", "m^2 sqrt(m^3/kg)", "k_CV"),
    _field("P_CVT", "check_valve_transition_pa", "Pa", "opening transition of the plain check valves"),
    _field("P_SPC", "spring_check_valve_crack_pa", "Pa", "p_spring"),
    _field("P_TCV", "spring_check_valve_time_constant_s", "s", "tau_CV"),
    _field("P_BF", "oil_bulk_modulus_pa", "Pa", "beta_F"),
    _field("P_EA0", "air_content_atm", "1", "epsilon_A0"),
    _field("P_CAD", "adiabatic_constant", "1", "c_ad"),
    _field("P_PATM", "atmospheric_pressure_pa", "Pa", "p_atm"),
    _field("P_BFL", "bulk_modulus_pressure_floor_pa", "Pa", "pressure floor of beta(p)"),
    _field("P_PT", "tank_pressure_pa", "Pa", "p_T"),
    *_grid("P_SW0", "P_SWD", "pump_speed_grid_rad_s", "rad/s"),
    *_grid("P_PD0", "P_PDD", "pump_dp_grid_pa", "Pa"),
    *_grid("P_SP0", "P_SPD", "pdv_spool_grid", "1"),
    *_grid("P_VD0", "P_VDD", "pdv_dp_grid_pa", "Pa"),
    *_grid("P_CD0", "P_CDD", "cv_spring_dp_grid_pa", "Pa"),
    *_grid("P_X0", "P_XD", "position_grid_m", "m"),
    # options beyond the thesis, 0 being the thesis' model (docs/model.md, "Model options")
    _field("P_MDT", "mass_derivative_term", "1", "weight of 1/2 M_eq'(x_p) v^2 in the piston equation"),
    _field("P_MLK", "motoring_leakage", "1", "weight of the pumps' leakage law for motoring"),
    _field("P_ARM", "air_release", "1", "1: free air released and absorbed (docs/lab.md), 0: constant epsilon_A0"),
    _field("P_EAL", "air_content_low_atm", "1", "free air at equilibrium at and below the release pressure"),
    _field("P_PREL", "air_release_pressure_pa", "Pa", "gauge pressure at and below which all releasable air is free"),
    _field("P_PDIS", "air_dissolution_pressure_pa", "Pa", "gauge pressure above which only epsilon_A0 is free"),
    _field("P_TREL", "air_release_time_constant_s", "s", "time constant of air coming out of solution"),
    _field("P_TABS", "air_absorption_time_constant_s", "s", "time constant of air dissolving"),
    _field("P_PVAP", "vapour_pressure_pa", "Pa", "absolute pressure of the cavitation floor"),
)

STATE_NAMES: tuple[str, ...] = tuple(q.name for q in STATES)
ALGEBRAIC_NAMES: tuple[str, ...] = tuple(q.name for q in ALGEBRAICS)
PARAMETER_NAMES: tuple[str, ...] = tuple(q.name for q in PARAMETERS)
N_STATES = len(STATES)
N_ALGEBRAIC = len(ALGEBRAICS)
N_INPUTS = 3
STATE_SCALE = np.array([q.scale for q in STATES])
"""Typical magnitude of each state (see :attr:`State.scale`)."""

_INDEX = {q.symbol: i for table in (STATES, ALGEBRAICS, PARAMETERS) for i, q in enumerate(table)}

# Index constants, looked up by symbol (not unpacked by position) so they cannot drift from
# the declarations; tests/test_plant.py checks that each declared symbol is unique and has
# its constant.
X_POS = _INDEX["X_POS"]
X_VEL = _INDEX["X_VEL"]
X_PP = _INDEX["X_PP"]
X_PR = _INDEX["X_PR"]
X_PPP = _INDEX["X_PPP"]
X_PRP = _INDEX["X_PRP"]
X_W = _INDEX["X_W"]
X_WD = _INDEX["X_WD"]
X_SPP = _INDEX["X_SPP"]
X_SPR = _INDEX["X_SPR"]
X_QP1 = _INDEX["X_QP1"]
X_QR1 = _INDEX["X_QR1"]
X_QP4 = _INDEX["X_QP4"]
X_QR4 = _INDEX["X_QR4"]
X_EP = _INDEX["X_EP"]
X_ER = _INDEX["X_ER"]
X_EPP = _INDEX["X_EPP"]
X_ERP = _INDEX["X_ERP"]

A_QPP = _INDEX["A_QPP"]
A_QRP = _INDEX["A_QRP"]
A_QPV = _INDEX["A_QPV"]
A_QRV = _INDEX["A_QRV"]
A_QP1 = _INDEX["A_QP1"]
A_QR1 = _INDEX["A_QR1"]
A_QP2 = _INDEX["A_QP2"]
A_QR2 = _INDEX["A_QR2"]
A_QP3 = _INDEX["A_QP3"]
A_QR3 = _INDEX["A_QR3"]
A_QP4 = _INDEX["A_QP4"]
A_QR4 = _INDEX["A_QR4"]
A_QPL = _INDEX["A_QPL"]
A_QRL = _INDEX["A_QRL"]
A_QP4S = _INDEX["A_QP4S"]
A_QR4S = _INDEX["A_QR4S"]
A_QP1S = _INDEX["A_QP1S"]
A_QR1S = _INDEX["A_QR1S"]
A_BP = _INDEX["A_BP"]
A_BR = _INDEX["A_BR"]
A_BPP = _INDEX["A_BPP"]
A_BRP = _INDEX["A_BRP"]
A_MEQ = _INDEX["A_MEQ"]
A_FG = _INDEX["A_FG"]
A_FF = _INDEX["A_FF"]
A_FS = _INDEX["A_FS"]
A_EP = _INDEX["A_EP"]
A_ER = _INDEX["A_ER"]
A_DMEQ = _INDEX["A_DMEQ"]
A_VP = _INDEX["A_VP"]
A_VR = _INDEX["A_VR"]
A_VPP = _INDEX["A_VPP"]
A_VRP = _INDEX["A_VRP"]
A_RP = _INDEX["A_RP"]
A_RR = _INDEX["A_RR"]
A_RPP = _INDEX["A_RPP"]
A_RRP = _INDEX["A_RRP"]

P_AP = _INDEX["P_AP"]
P_AR = _INDEX["P_AR"]
P_L = _INDEX["P_L"]
P_BVP = _INDEX["P_BVP"]
P_BVN = _INDEX["P_BVN"]
P_FC = _INDEX["P_FC"]
P_FCS = _INDEX["P_FCS"]
P_MS = _INDEX["P_MS"]
P_KS = _INDEX["P_KS"]
P_DS = _INDEX["P_DS"]
P_CLP = _INDEX["P_CLP"]
P_CLR = _INDEX["P_CLR"]
P_VLP = _INDEX["P_VLP"]
P_VLR = _INDEX["P_VLR"]
P_VPP = _INDEX["P_VPP"]
P_VPR = _INDEX["P_VPR"]
P_DP = _INDEX["P_DP"]
P_DR = _INDEX["P_DR"]
P_EOP = _INDEX["P_EOP"]
P_EOR = _INDEX["P_EOR"]
P_WN = _INDEX["P_WN"]
P_ZETA = _INDEX["P_ZETA"]
P_KPRV = _INDEX["P_KPRV"]
P_TPRV = _INDEX["P_TPRV"]
P_CRP = _INDEX["P_CRP"]
P_CRR = _INDEX["P_CRR"]
P_TPDV = _INDEX["P_TPDV"]
P_KCV = _INDEX["P_KCV"]
P_CVT = _INDEX["P_CVT"]
P_SPC = _INDEX["P_SPC"]
P_TCV = _INDEX["P_TCV"]
P_BF = _INDEX["P_BF"]
P_EA0 = _INDEX["P_EA0"]
P_CAD = _INDEX["P_CAD"]
P_PATM = _INDEX["P_PATM"]
P_BFL = _INDEX["P_BFL"]
P_PT = _INDEX["P_PT"]
P_SW0 = _INDEX["P_SW0"]
P_SWD = _INDEX["P_SWD"]
P_PD0 = _INDEX["P_PD0"]
P_PDD = _INDEX["P_PDD"]
P_SP0 = _INDEX["P_SP0"]
P_SPD = _INDEX["P_SPD"]
P_VD0 = _INDEX["P_VD0"]
P_VDD = _INDEX["P_VDD"]
P_CD0 = _INDEX["P_CD0"]
P_CDD = _INDEX["P_CDD"]
P_X0 = _INDEX["P_X0"]
P_XD = _INDEX["P_XD"]
P_MDT = _INDEX["P_MDT"]
P_MLK = _INDEX["P_MLK"]
P_ARM = _INDEX["P_ARM"]
P_EAL = _INDEX["P_EAL"]
P_PREL = _INDEX["P_PREL"]
P_PDIS = _INDEX["P_PDIS"]
P_TREL = _INDEX["P_TREL"]
P_TABS = _INDEX["P_TABS"]
P_PVAP = _INDEX["P_PVAP"]

__all__ = [
    "Quantity", "State", "Parameter", "PACKING_KINDS", "STATES", "ALGEBRAICS", "PARAMETERS", "STATE_NAMES",
    "ALGEBRAIC_NAMES", "PARAMETER_NAMES", "N_STATES", "N_ALGEBRAIC", "N_INPUTS", "STATE_SCALE",
    *(q.symbol for table in (STATES, ALGEBRAICS, PARAMETERS) for q in table),
]
