"""The valve-cylinder model: the SvDP's cylinder and load behind a 4/3 valve and a compensated pump.

The cylinder half is the SvDP's chapter 2 model, evaluated with its own component laws
(:mod:`svdp_gym.plant.components`) on its own packed parameters (``PlantModel.vector`` and the
M_eq / F_g tables): eq. (2.1) for the piston, eq. (2.5)-(2.6) for the chambers with the line
volumes and leakage of eq. (2.4), eq. (2.17)-(2.19) for the fluid, the end stops, and the
relief valves of eq. (2.9) (static: without eq. (2.10)'s lag) at 170 / 200 bar on the ports.
The plain check valves of eq. (2.11)-(2.12) from tank to each chamber are the port reliefs'
anti-cavitation checks. What the valve-cylinder adds (vector :data:`SUPPLY_FIELDS`):

- the 4/3 proportional valve, spool y in [-1, 1] of second order, four critically centred lands
  P-A, A-T, P-B, B-T with the orifice law Q = K y sqrt(dp) (Merritt 1967, the spool-valve
  chapter) and laminar leakage C_l dp on each land;
- the supply line (volume V_s) and a variable-displacement pump at constant speed whose
  displacement fraction eps lags (tau_p) behind a proportional compensator: full stroke at
  the set point minus the band, none at the set point; the set point is the cut-off pressure
  (constant pressure) or the fed work port's pressure plus the LS margin (load sensing),
  with a main relief on the pump line.

:func:`rates_into` gives the state derivative and, aligned with
:data:`svdp_gym.plant.integrator.ENERGY_NAMES`, the rate of every energy-ledger entry.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from svdp_gym.plant import components as c
from svdp_gym.plant.model import (
    P_AP, P_AR, P_BF, P_BFL, P_BVN, P_BVP, P_CAD, P_CLP, P_CLR, P_CRP, P_CRR, P_CVT, P_DS, P_EA0, P_FC, P_FCS,
    P_KCV, P_KPRV, P_KS, P_L, P_MS, P_PATM, P_PT, P_VLP, P_VLR, P_X0, P_XD,
)
from svdp_gym.plant.valve_cylinder.parameters import ValveCylinderParameters

STATE_NAMES = ("piston_position_m", "piston_velocity_m_s", "p_piston_pa", "p_rod_pa", "p_supply_pa",
               "pump_displacement_fraction", "valve_spool", "valve_spool_rate_1_s")
"""The state vector (SI); the first four are the SvDP's (the env and the score read them)."""
N_STATES = len(STATE_NAMES)
Y_POS, Y_VEL, Y_PA, Y_PB, Y_PS, Y_EPS, Y_SPOOL, Y_SPOOL_RATE = range(N_STATES)
STATE_SCALE = np.array([1e-2, 1e-2, 1e5, 1e5, 1e5, 1e-2, 1e-2, 1.0])
"""Typical magnitudes: the integrator's absolute tolerances are a fraction of them."""

SUPPLY_FIELDS = ("load_sensing", "land_gain_a", "land_gain_b", "valve_natural_frequency_rad_s", "valve_damping",
                 "valve_land_leakage_m3_s_pa", "valve_laminar_transition_pa", "pump_max_flow_m3_s",
                 "pump_time_constant_s", "pump_regulator_band_pa", "pump_cutoff_pressure_pa",
                 "load_sensing_margin_pa", "load_sensing_spool_band", "supply_relief_pa", "supply_volume_m3")
"""The packed valve and pump vector :func:`pack_supply` builds, in this order."""
(S_LS, S_KA, S_KB, S_WV, S_ZV, S_CL, S_DPT, S_QMAX, S_TAUP, S_BAND, S_PCUT, S_MARGIN, S_LSB, S_PRS,
 S_VS) = range(len(SUPPLY_FIELDS))

# energy-ledger entries (svdp_gym.plant.integrator.ENERGY_NAMES' order)
E_PUMP, E_VALVE, E_RELIEF, E_SPRING_CHECK, E_CHECK, E_SUCTION, E_LEAKAGE, E_TANK, E_PISTON, E_FRICTION, \
    E_END_STOP, E_COMPRESSION, E_POTENTIAL, E_KINETIC = range(14)
N_RATES = 14


def pack_supply(supply: ValveCylinderParameters) -> np.ndarray:
    """:data:`SUPPLY_FIELDS` of ``supply`` as the float vector the kernels read."""
    if not isinstance(supply, ValveCylinderParameters):
        raise TypeError(f"supply must be ValveCylinderParameters, got {type(supply).__name__}")
    derived = {"load_sensing": 1.0 if supply.supply_mode == "load_sensing" else 0.0,
               "land_gain_a": supply.land_gain, "land_gain_b": supply.land_gain * supply.valve_b_land_ratio,
               "pump_max_flow_m3_s": supply.pump_max_flow_m3_s}
    return np.array([derived[name] if name in derived else getattr(supply, name) for name in SUPPLY_FIELDS])


@njit(cache=True)
def land_flow(gain, opening, pressure_drop, transition):
    """Flow through one land, Q = K y sign(dp) sqrt(|dp|) (the turbulent orifice law, Merritt
    1967), laminar below ``transition``: K y sqrt(dp_t) (1.25 xi - 0.25 xi^3), xi = dp / dp_t,
    which meets the root with equal value and slope at dp_t and has a finite conductance at 0."""
    if opening <= 0.0:
        return 0.0
    if pressure_drop >= transition:
        return gain * opening * math.sqrt(pressure_drop)
    if pressure_drop <= -transition:
        return -gain * opening * math.sqrt(-pressure_drop)
    xi = pressure_drop / transition
    return gain * opening * math.sqrt(transition) * xi * (1.25 - 0.25 * xi * xi)


@njit(cache=True)
def compensator_set_point(p_a, p_b, spool, sv):
    """The pump's pressure set point: the cut-off, or in load sensing the LS pressure (the fed
    work port's, tank at neutral, blended over the LS spool band) plus the margin, capped there."""
    if sv[S_LS] == 0.0:
        return sv[S_PCUT]
    weight_a = min(max(spool / sv[S_LSB], 0.0), 1.0)
    weight_b = min(max(-spool / sv[S_LSB], 0.0), 1.0)
    return min(weight_a * p_a + weight_b * p_b + sv[S_MARGIN], sv[S_PCUT])


@njit(cache=True)
def rates_into(x, u, pv, tabs, sv, dx, rate):
    """dx/dt at ``x`` for the spool command ``u[0]`` into ``dx``; the ledger's rates into ``rate`` (W)."""
    meq_tab = tabs[4]
    fg_tab = tabs[5]
    position = x[Y_POS]
    velocity = x[Y_VEL]
    p_a = x[Y_PA]
    p_b = x[Y_PB]
    p_s = x[Y_PS]
    spool = x[Y_SPOOL]
    p_t = pv[P_PT]
    opening = min(abs(spool), 1.0)
    open_pos = opening if spool > 0.0 else 0.0
    open_neg = opening if spool < 0.0 else 0.0
    k_a = sv[S_KA]
    k_b = sv[S_KB]
    dpt = sv[S_DPT]
    q_pa = land_flow(k_a, open_pos, p_s - p_a, dpt)
    q_at = land_flow(k_a, open_neg, p_a - p_t, dpt)
    q_pb = land_flow(k_b, open_neg, p_s - p_b, dpt)
    q_bt = land_flow(k_b, open_pos, p_b - p_t, dpt)
    cl = sv[S_CL]
    l_pa = cl * (p_s - p_a)
    l_at = cl * (p_a - p_t)
    l_pb = cl * (p_s - p_b)
    l_bt = cl * (p_b - p_t)
    leak_a = pv[P_CLP] * p_a  # eq. (2.4)
    leak_b = pv[P_CLR] * p_b
    relief_a = c.relief_valve_static_flow(p_a, pv[P_CRP], p_t, pv[P_KPRV])  # eq. (2.9)
    relief_b = c.relief_valve_static_flow(p_b, pv[P_CRR], p_t, pv[P_KPRV])
    relief_s = c.relief_valve_static_flow(p_s, sv[S_PRS], p_t, pv[P_KPRV])
    check_a = c.check_valve_flow(p_t - p_a, pv[P_KCV], pv[P_CVT])  # eq. (2.11)-(2.12)
    check_b = c.check_valve_flow(p_t - p_b, pv[P_KCV], pv[P_CVT])
    q_pump = sv[S_QMAX] * x[Y_EPS]
    beta_a = c.bulk_modulus(p_a, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    beta_b = c.bulk_modulus(p_b, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    beta_s = c.bulk_modulus(p_s, pv[P_BF], pv[P_EA0], pv[P_CAD], pv[P_PATM], pv[P_BFL])
    mass = pv[P_MS] * c.interp_uniform_1d(meq_tab, pv[P_X0], pv[P_XD], position)
    gravity = c.interp_uniform_1d(fg_tab, pv[P_X0], pv[P_XD], position)
    friction = c.friction_force(velocity, pv[P_BVP], pv[P_BVN], pv[P_FC], pv[P_FCS])
    stop = c.end_stop_force(position, velocity, pv[P_L], pv[P_KS], pv[P_DS])

    inside = min(max(position, 0.0), pv[P_L])
    volume_a = pv[P_AP] * inside + pv[P_VLP]
    volume_b = pv[P_AR] * (pv[P_L] - inside) + pv[P_VLR]
    dx[Y_POS] = velocity
    dx[Y_VEL] = (pv[P_AP] * p_a - pv[P_AR] * p_b - friction - gravity + stop) / mass  # eq. (2.1)
    dx[Y_PA] = beta_a / volume_a * (q_pa - q_at + l_pa - l_at + check_a - relief_a - leak_a  # eq. (2.5)
                                    - pv[P_AP] * velocity)
    dx[Y_PB] = beta_b / volume_b * (q_pb - q_bt + l_pb - l_bt + check_b - relief_b - leak_b  # eq. (2.6)
                                    + pv[P_AR] * velocity)
    dx[Y_PS] = beta_s / sv[S_VS] * (q_pump - q_pa - q_pb - l_pa - l_pb - relief_s)  # continuity, as eq. (2.5)
    target = min(max((compensator_set_point(p_a, p_b, spool, sv) - p_s) / sv[S_BAND], 0.0), 1.0)
    dx[Y_EPS] = c.first_order_lag(target, x[Y_EPS], sv[S_TAUP])
    wv = sv[S_WV]
    dx[Y_SPOOL] = x[Y_SPOOL_RATE]
    dx[Y_SPOOL_RATE] = wv * wv * (u[0] - spool) - 2.0 * sv[S_ZV] * wv * x[Y_SPOOL_RATE]

    # the ledger: multiplying each continuity equation by its pressure and adding them gives
    # pump = valve + relief + check + leakage + tank return + compression + piston at every state
    rate[E_PUMP] = q_pump * (p_s - p_t)
    rate[E_VALVE] = q_pa * (p_s - p_a) + q_at * (p_a - p_t) + q_pb * (p_s - p_b) + q_bt * (p_b - p_t)
    rate[E_RELIEF] = relief_a * (p_a - p_t) + relief_b * (p_b - p_t) + relief_s * (p_s - p_t)
    rate[E_SPRING_CHECK] = 0.0
    rate[E_CHECK] = check_a * (p_t - p_a) + check_b * (p_t - p_b)
    rate[E_SUCTION] = 0.0
    rate[E_LEAKAGE] = (l_pa * (p_s - p_a) + l_at * (p_a - p_t) + l_pb * (p_s - p_b) + l_bt * (p_b - p_t)
                       + leak_a * p_a + leak_b * p_b)
    rate[E_TANK] = p_t * (q_at + q_bt + l_at + l_bt + relief_a + relief_b + relief_s - check_a - check_b - q_pump)
    rate[E_PISTON] = (pv[P_AP] * p_a - pv[P_AR] * p_b) * velocity
    rate[E_FRICTION] = friction * velocity
    rate[E_END_STOP] = -stop * velocity
    rate[E_COMPRESSION] = (p_a * volume_a / beta_a * dx[Y_PA] + p_b * volume_b / beta_b * dx[Y_PB]
                           + p_s * sv[S_VS] / beta_s * dx[Y_PS])
    rate[E_POTENTIAL] = gravity * velocity
    rate[E_KINETIC] = mass * velocity * dx[Y_VEL]
