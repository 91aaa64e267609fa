"""The SvDP model of thesis chapter 2: what the state holds and how it moves.

One declaration per vector: :data:`STATES`, :data:`ALGEBRAICS` and :data:`PARAMETERS` list
each entry once (index symbol, name, unit, description). The names, the index constants the
numba kernels use (``X_*``, ``A_*``, ``P_*``: plain module-level ints, which numba freezes
as compile-time constants) and the packed parameter vector are all derived from them.

The right-hand side is split in two kernels: :func:`algebraic_into` evaluates every flow,
bulk modulus and force at a state, :func:`derivative_into` the balance equations from
them, so that the linearisation can hold chosen algebraic variables fixed
(:mod:`svdp_gym.plant.analysis`). :func:`rhs_into` composes both. :func:`power_into` and
:func:`storage_into` give the power flows and stored-energy densities of the energy ledger.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from svdp_gym.plant import components as c
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.tables import LookupTables, load_tables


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

SPRING_TABLE_CRACK_PA = 2.5e5
"""Cracking pressure the spring check-valve table was built for (svdp_gym/plant/data/README.md)."""

MOTORING_TRANSITION_PA = 1e4
"""Pressure difference over which the motoring-leakage option switches between the pumping and
the motoring law (tanh), so that the pump flow stays continuous at dp = 0 (docs/model.md)."""


# --- packed parameters -------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PlantModel:
    """Parameters and tables packed for the numba kernels (build with :func:`compile_model`).

    ``vector`` holds :data:`PARAMETERS` in order; ``arrays`` the six tables the kernels read."""

    params: SvdpParameters
    tables: LookupTables
    vector: np.ndarray
    arrays: tuple


def _uniform(grid: np.ndarray, name: str) -> tuple[float, float]:
    steps = np.diff(grid)
    if grid.ndim != 1 or grid.size < 2 or not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise ValueError(f"table grid {name} must be uniform and increasing")
    return float(grid[0]), float(steps[0])


def _pack(p: SvdpParameters, t: LookupTables) -> PlantModel:
    grids = {}
    values = np.empty(len(PARAMETERS))
    for i, entry in enumerate(PARAMETERS):
        if entry.kind == "field":
            values[i] = getattr(p, entry.source)
        elif entry.kind == "per_radian":
            values[i] = getattr(p, entry.source) / (2.0 * math.pi)
        else:
            if entry.source not in grids:
                grids[entry.source] = _uniform(np.asarray(getattr(t, entry.source), dtype=float), entry.source)
            values[i] = grids[entry.source][0 if entry.kind == "grid_start" else 1]
    arrays = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (
        t.eta_piston_pump, t.eta_rod_pump, t.pdv_flow_m3_s, t.cv_spring_flow_m3_s,
        t.equivalent_mass_kg, t.gravity_force_n))
    return PlantModel(params=p, tables=t, vector=values, arrays=arrays)


@functools.lru_cache(maxsize=64)
def _pack_cached(params: SvdpParameters) -> PlantModel:
    return _pack(params, load_tables())


def compile_model(params: SvdpParameters = SvdpParameters(), tables: LookupTables | None = None) -> PlantModel:
    """Pack ``params`` and ``tables`` into the arrays the numba kernels read (cached)."""
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    if tables is None:
        return _pack_cached(params)
    return _pack(params, tables)


def as_model(model: PlantModel | SvdpParameters | None) -> PlantModel:
    """``model`` as a :class:`PlantModel`: packed from parameters, or the nominal one for None."""
    if model is None:
        return compile_model()
    if isinstance(model, SvdpParameters):
        return compile_model(model)
    if isinstance(model, PlantModel):
        return model
    raise TypeError(f"model must be PlantModel or SvdpParameters, got {type(model).__name__}")


# --- the right-hand side -----------------------------------------------------------------------

@njit(cache=True)
def chamber_volumes(position, pv):
    """(V_p, V_r): chamber plus line volume, with the position held within the stroke."""
    inside = min(max(position, 0.0), pv[P_L])
    return pv[P_AP] * inside + pv[P_VLP], pv[P_AR] * (pv[P_L] - inside) + pv[P_VLR]


@njit(cache=True)
def _motoring_leakage(ideal_flow, efficiency, outlet_minus_inlet, weight):
    """Flow to add to eq. (2.16)'s D eta omega so that a pump driven by its pressure difference
    (motoring: the flow runs from the high to the low port) leaks with the gradient: the map's
    leakage D |omega| (1 - eta) then adds to the displaced flow, Q = D omega (2 - eta), instead
    of being taken from it. ``outlet_minus_inlet`` is the port pressure difference for
    omega > 0; a tanh over MOTORING_TRANSITION_PA switches between the two laws."""
    rise = outlet_minus_inlet if ideal_flow >= 0.0 else -outlet_minus_inlet
    motoring = 0.5 * (1.0 - math.tanh(rise / MOTORING_TRANSITION_PA))
    return weight * motoring * 2.0 * (1.0 - efficiency) * ideal_flow


@njit(cache=True)
def _table_slope(values, start, step, x):
    """d/dx of ``components.interp_uniform_1d``: the slope of the cell it interpolates in (the
    upper one at a node), 0 where it clamps."""
    position = (x - start) / step
    if position <= 0.0 or position >= values.shape[0] - 1:
        return 0.0
    i = int(position)
    return (values[i + 1] - values[i]) / step


@njit(cache=True)
def algebraic_into(x, u, pv, tabs, alg):
    """Every flow, bulk modulus and force of the circuit at state ``x`` (written into ``alg``)."""
    eta_p_tab, eta_r_tab, pdv_tab, cv_tab, meq_tab, fg_tab = tabs
    position = x[X_POS]
    velocity = x[X_VEL]
    p_p = x[X_PP]
    p_r = x[X_PR]
    p_pp = x[X_PPP]
    p_rp = x[X_PRP]
    speed = x[X_W]
    p_tank = pv[P_PT]

    q_pp, eta_p = c.pump_flow(pv[P_DP], speed, p_p - p_pp, eta_p_tab, pv[P_SW0], pv[P_SWD],
                              pv[P_PD0], pv[P_PDD], pv[P_EOP])
    q_rp, eta_r = c.pump_flow(pv[P_DR], speed, p_r - p_rp, eta_r_tab, pv[P_SW0], pv[P_SWD],
                              pv[P_PD0], pv[P_PDD], pv[P_EOR])
    if pv[P_MLK] != 0.0:  # beyond eq. (2.16): leakage with the pressure gradient when motoring
        q_pp += _motoring_leakage(pv[P_DP] * speed, eta_p, p_p - p_pp, pv[P_MLK])
        q_rp += _motoring_leakage(pv[P_DR] * speed, eta_r, p_rp - p_r, pv[P_MLK])
    alg[A_QPP] = q_pp
    alg[A_QRP] = q_rp
    alg[A_EP] = eta_p
    alg[A_ER] = eta_r
    alg[A_QPV] = c.proportional_valve_flow(x[X_SPP], p_p - p_tank, pdv_tab, pv[P_SP0], pv[P_SPD],
                                           pv[P_VD0], pv[P_VDD])
    alg[A_QRV] = c.proportional_valve_flow(x[X_SPR], p_r - p_tank, pdv_tab, pv[P_SP0], pv[P_SPD],
                                           pv[P_VD0], pv[P_VDD])
    alg[A_QP1] = x[X_QP1]
    alg[A_QR1] = x[X_QR1]
    alg[A_QP2] = c.check_valve_flow(p_pp - p_p, pv[P_KCV], pv[P_CVT])
    alg[A_QR2] = c.check_valve_flow(p_rp - p_r, pv[P_KCV], pv[P_CVT])
    alg[A_QP3] = c.check_valve_flow(p_tank - p_pp, pv[P_KCV], pv[P_CVT])
    alg[A_QR3] = c.check_valve_flow(p_tank - p_rp, pv[P_KCV], pv[P_CVT])
    alg[A_QP4] = x[X_QP4]
    alg[A_QR4] = x[X_QR4]
    alg[A_QPL] = pv[P_CLP] * p_p  # eq. (2.4)
    alg[A_QRL] = pv[P_CLR] * p_r
    alg[A_QP4S] = c.spring_check_valve_static_flow(p_pp - p_tank, pv[P_SPC], SPRING_TABLE_CRACK_PA,
                                                   cv_tab, pv[P_CD0], pv[P_CDD])
    alg[A_QR4S] = c.spring_check_valve_static_flow(p_rp - p_tank, pv[P_SPC], SPRING_TABLE_CRACK_PA,
                                                   cv_tab, pv[P_CD0], pv[P_CDD])
    alg[A_QP1S] = c.relief_valve_static_flow(p_p, pv[P_CRP], p_tank, pv[P_KPRV])
    alg[A_QR1S] = c.relief_valve_static_flow(p_r, pv[P_CRR], p_tank, pv[P_KPRV])
    alg[A_BP] = c.bulk_modulus(p_p, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    alg[A_BR] = c.bulk_modulus(p_r, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    alg[A_BPP] = c.bulk_modulus(p_pp, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    alg[A_BRP] = c.bulk_modulus(p_rp, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    alg[A_MEQ] = pv[P_MS] * c.interp_uniform_1d(meq_tab, pv[P_X0], pv[P_XD], position)
    alg[A_DMEQ] = pv[P_MS] * _table_slope(meq_tab, pv[P_X0], pv[P_XD], position)
    alg[A_FG] = c.interp_uniform_1d(fg_tab, pv[P_X0], pv[P_XD], position)
    alg[A_FF] = c.friction_force(velocity, pv[P_BVP], pv[P_BVN], pv[P_FC], pv[P_FCS])
    alg[A_FS] = c.end_stop_force(position, velocity, pv[P_L], pv[P_KS], pv[P_DS])


@njit(cache=True)
def derivative_into(x, u, pv, alg, dx):
    """State derivative from the state and the algebraic variables (the balance equations)."""
    velocity = x[X_VEL]
    dx[X_POS] = velocity
    # eq. (2.1); the last term is beyond it: with mass_derivative_term = 1 the piston obeys
    # Lagrange's equation d/dt(M_eq v) - 1/2 M_eq' v^2 = F, so its kinetic energy 1/2 M_eq v^2
    # changes only by the work of the forces (eq. 2.1 alone adds 1/2 M_eq' v^3 of power)
    dx[X_VEL] = (pv[P_AP] * x[X_PP] - pv[P_AR] * x[X_PR] - alg[A_FF] - alg[A_FG] + alg[A_FS]
                 - pv[P_MDT] * 0.5 * alg[A_DMEQ] * velocity * velocity) / alg[A_MEQ]
    volume_p, volume_r = chamber_volumes(x[X_POS], pv)
    dx[X_PP] = alg[A_BP] / volume_p * (  # eq. (2.5)
        alg[A_QPP] + alg[A_QP2] - alg[A_QPV] - alg[A_QP1] - alg[A_QPL] - pv[P_AP] * velocity)
    dx[X_PR] = alg[A_BR] / volume_r * (  # eq. (2.6)
        -alg[A_QRP] + alg[A_QR2] - alg[A_QRV] - alg[A_QR1] - alg[A_QRL] + pv[P_AR] * velocity)
    dx[X_PPP] = alg[A_BPP] / pv[P_VPP] * (alg[A_QP3] - alg[A_QPP] - alg[A_QP4] - alg[A_QP2])  # eq. (2.7)
    dx[X_PRP] = alg[A_BRP] / pv[P_VPR] * (alg[A_QR3] + alg[A_QRP] - alg[A_QR4] - alg[A_QR2])  # eq. (2.8)
    wn = pv[P_WN]
    dx[X_W] = x[X_WD]
    dx[X_WD] = wn * wn * (u[0] - x[X_W]) - 2.0 * pv[P_ZETA] * wn * x[X_WD]  # eq. (2.15)
    dx[X_SPP] = c.first_order_lag(u[1], x[X_SPP], pv[P_TPDV])
    dx[X_SPR] = c.first_order_lag(u[2], x[X_SPR], pv[P_TPDV])
    dx[X_QP1] = c.first_order_lag(alg[A_QP1S], x[X_QP1], pv[P_TPRV])  # eq. (2.10)
    dx[X_QR1] = c.first_order_lag(alg[A_QR1S], x[X_QR1], pv[P_TPRV])
    dx[X_QP4] = c.first_order_lag(alg[A_QP4S], x[X_QP4], pv[P_TCV])  # eq. (2.14)
    dx[X_QR4] = c.first_order_lag(alg[A_QR4S], x[X_QR4], pv[P_TCV])


@njit(cache=True)
def rhs_into(x, u, pv, tabs, alg, dx):
    """dx/dt at ``x`` into ``dx``; ``alg`` receives the algebraic variables on the way."""
    algebraic_into(x, u, pv, tabs, alg)
    derivative_into(x, u, pv, alg, dx)


# --- energy ------------------------------------------------------------------------------------

POWER_NAMES: tuple[str, ...] = (
    "pump_hydraulic_power_w", "valve_throttled_power_w", "relief_throttled_power_w",
    "spring_check_valve_power_w", "check_valve_power_w", "suction_valve_power_w", "leakage_power_w",
    "tank_return_power_w", "piston_power_w", "friction_power_w", "end_stop_power_w",
)
"""The power flows of the energy ledger (:data:`svdp_gym.plant.integrator.ENERGY_NAMES` integrates them).

Entry 0 is what the pumps deliver to the fluid, sum Q (p_out - p_in) over both pumps (< 0 while
the fluid drives them). Entries 1-6 are dissipated: Q times the pressure drop along Q in the
proportional valves, the relief valves, the spring check valves (V_pP, V_rP to tank), the plain
check valves (V_pP, V_rP to the chambers), the suction check valves (tank to V_pP, V_rP) and
the line leakage (to 0 gauge). Losses to the tank are taken against p_T; entry 7 is p_T times
the net flow into the tank, the pressure energy the return flow carries there (0 for p_T = 0;
< 0 while the tank supplies more than it receives, e.g. the leakage volume).
Entry 8 is the fluid's power on the piston, (A_p p_p - A_r p_r) v; 9 the friction power F_f v
(>= 0); 10 the power into the end stops, -F_stop v. With the storage rates of
:func:`storage_into` they balance at every state (eq. 2.1, 2.5-2.8 multiplied by v and by the
pressures): power[0] = sum(power[1:9]) + d(compression)/dt and
power[8] = power[9] + power[10] + F_g v + M_eq v dv/dt (+ 1/2 M_eq' v^3 weighted by
``mass_derivative_term``). The lagged flow Q_p4 (eq. 2.14) may still run after its
valve closed, while V_pP is below tank, so the spring check-valve entry can dip below 0 (by
0.6 W at the lowest under bang-bang inputs)."""
N_POWER = len(POWER_NAMES)


@njit(cache=True)
def power_into(x, alg, pv, power):
    """The power flows of :data:`POWER_NAMES` at state ``x`` (W)."""
    p_tank = pv[P_PT]
    p_p = x[X_PP]
    p_r = x[X_PR]
    p_pp = x[X_PPP]
    p_rp = x[X_PRP]
    velocity = x[X_VEL]
    power[0] = alg[A_QPP] * (p_p - p_pp) + alg[A_QRP] * (p_rp - p_r)
    power[1] = alg[A_QPV] * (p_p - p_tank) + alg[A_QRV] * (p_r - p_tank)
    power[2] = alg[A_QP1] * (p_p - p_tank) + alg[A_QR1] * (p_r - p_tank)
    power[3] = alg[A_QP4] * (p_pp - p_tank) + alg[A_QR4] * (p_rp - p_tank)
    power[4] = alg[A_QP2] * (p_pp - p_p) + alg[A_QR2] * (p_rp - p_r)
    power[5] = alg[A_QP3] * (p_tank - p_pp) + alg[A_QR3] * (p_tank - p_rp)
    power[6] = alg[A_QPL] * p_p + alg[A_QRL] * p_r
    power[7] = p_tank * (alg[A_QPV] + alg[A_QRV] + alg[A_QP1] + alg[A_QR1] + alg[A_QP4] + alg[A_QR4]
                         - alg[A_QP3] - alg[A_QR3])
    power[8] = (pv[P_AP] * p_p - pv[P_AR] * p_r) * velocity
    power[9] = alg[A_FF] * velocity
    power[10] = -alg[A_FS] * velocity


STORAGE_NAMES: tuple[str, ...] = (
    "p_v_over_beta_piston_m3", "p_v_over_beta_rod_m3", "p_v_over_beta_piston_pump_m3",
    "p_v_over_beta_rod_pump_m3", "equivalent_mass_kg", "gravity_force_n",
)
"""What the stored energies integrate over the state: p V / beta(p) of the four control volumes
(their compression energy grows by p V / beta dp), M_eq (kinetic energy, M_eq v dv) and F_g
(potential energy, F_g dx)."""
N_STORAGE = len(STORAGE_NAMES)


@njit(cache=True)
def storage_into(x, alg, pv, storage):
    """The quantities of :data:`STORAGE_NAMES` at state ``x`` from its algebraic variables."""
    volume_p, volume_r = chamber_volumes(x[X_POS], pv)
    storage[0] = x[X_PP] * volume_p / alg[A_BP]
    storage[1] = x[X_PR] * volume_r / alg[A_BR]
    storage[2] = x[X_PPP] * pv[P_VPP] / alg[A_BPP]
    storage[3] = x[X_PRP] * pv[P_VPR] / alg[A_BRP]
    storage[4] = alg[A_MEQ]
    storage[5] = alg[A_FG]
