"""The SvDP model of thesis chapter 2: the packed parameters and the right-hand side kernels.

The vectors' declarations (:data:`STATES`, :data:`ALGEBRAICS`, :data:`PARAMETERS` and the index
constants ``X_*``, ``A_*``, ``P_*``) are in :mod:`svdp_gym.plant.declarations` and re-exported
here. :func:`compile_model` packs :class:`SvdpParameters` and the tables for the kernels.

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
from svdp_gym.plant.declarations import *  # noqa: F401,F403 (re-exported: the index constants the kernels use)
from svdp_gym.plant.declarations import PARAMETERS
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.tables import LookupTables, load_tables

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
    for k in range(4):
        alg[A_VP + k] = 0.0
        alg[A_RP + k] = 0.0
    if pv[P_ARM] != 0.0:  # beyond section 2.1.6: free air released and absorbed (docs/lab.md)
        _air_release_into(x, pv, alg)


@njit(cache=True)
def _net_inflows(velocity, pv, alg):
    """The flows into V_p, V_r, V_pP and V_rP (the pressure builds of eq. 2.5-2.8 without the
    released air's volume): the balance both the derivative and the air-release option read."""
    return (alg[A_QPP] + alg[A_QP2] - alg[A_QPV] - alg[A_QP1] - alg[A_QPL] - pv[P_AP] * velocity,  # eq. (2.5)
            -alg[A_QRP] + alg[A_QR2] - alg[A_QRV] - alg[A_QR1] - alg[A_QRL] + pv[P_AR] * velocity,  # eq. (2.6)
            alg[A_QP3] - alg[A_QPP] - alg[A_QP4] - alg[A_QP2],  # eq. (2.7)
            alg[A_QR3] + alg[A_QRP] - alg[A_QR4] - alg[A_QR2])  # eq. (2.8)


@njit(cache=True)
def _air_release_into(x, pv, alg):
    """The air-release option: beta of eq. (2.17)-(2.19) on each volume's free-air state, the
    exchange rate toward the equilibrium free air, the volume the released air takes, and the
    cavitation floor on beta while a volume is emptied near the vapour pressure."""
    volume_p, volume_r = chamber_volumes(x[X_POS], pv)
    volumes = (volume_p, volume_r, pv[P_VPP], pv[P_VPR])
    inflows = _net_inflows(x[X_VEL], pv, alg)
    for k in range(4):
        p = x[X_PP + k]
        air = max(x[X_EP + k], 1e-6)
        equilibrium = c.equilibrium_free_air(p, pv[P_EA0], pv[P_EAL], pv[P_PREL], pv[P_PDIS])
        rate = c.air_exchange_rate(x[X_EP + k], equilibrium, pv[P_TREL], pv[P_TABS])
        _, slope = c.free_air_ratio(p, air, pv[P_CAD], pv[P_PATM], pv[P_BFL])
        release = volumes[k] * slope * rate
        beta = c.bulk_modulus(p, pv[P_BF], air, pv[P_CAD], pv[P_PATM], pv[P_BFL])
        alg[A_BP + k] = beta * c.cavitation_factor(p, inflows[k] + release, pv[P_PATM], pv[P_PVAP])
        alg[A_RP + k] = rate
        alg[A_VP + k] = release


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
    inflow_p, inflow_r, inflow_pp, inflow_rp = _net_inflows(velocity, pv, alg)  # eq. (2.5)-(2.8): dp/dt = beta / V Q
    dx[X_PP] = alg[A_BP] / volume_p * (inflow_p + alg[A_VP])
    dx[X_PR] = alg[A_BR] / volume_r * (inflow_r + alg[A_VR])
    dx[X_PPP] = alg[A_BPP] / pv[P_VPP] * (inflow_pp + alg[A_VPP])
    dx[X_PRP] = alg[A_BRP] / pv[P_VPR] * (inflow_rp + alg[A_VRP])
    for k in range(4):  # the air-release option's free air (0 when it is off)
        dx[X_EP + k] = alg[A_RP + k]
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


N_QUADRATURE = N_POWER + 1
"""What the integrator integrates along its stages: the :data:`POWER_NAMES` and, last, the
compression power of :func:`quadrature_into`."""


@njit(cache=True)
def quadrature_into(x, alg, dx, pv, out):
    """The power flows of :data:`POWER_NAMES` at ``x`` and, in entry N_POWER, the rate of the
    fluid's compression energy, sum over the four volumes of p V / beta(p) dp/dt (``dx`` =
    f(x)). The balances of eq. (2.5)-(2.8) make power[0] = sum(power[1:9]) + that rate at
    every state, so integrated by one quadrature the hydraulic ledger closes to rounding."""
    power_into(x, alg, pv, out)
    volume_p, volume_r = chamber_volumes(x[X_POS], pv)
    out[N_POWER] = (x[X_PP] * volume_p / alg[A_BP] * dx[X_PP] + x[X_PR] * volume_r / alg[A_BR] * dx[X_PR]
                    + x[X_PPP] * pv[P_VPP] / alg[A_BPP] * dx[X_PPP] + x[X_PRP] * pv[P_VPR] / alg[A_BRP] * dx[X_PRP])
    if pv[P_ARM] != 0.0:  # less the work the released air's volume does against the pressure
        for k in range(4):
            out[N_POWER] -= x[X_PP + k] * alg[A_VP + k]
