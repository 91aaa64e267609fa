"""The nonlinear SvDP plant: one pure right-hand side and its 1 kHz integrator.

The dynamics are ``f(t, x, u, model) -> dx/dt`` (:func:`rhs`), the form scipy's ``solve_ivp``
and python-control's ``nlsys`` take. The same numba kernel drives the fast fixed-step
integrator (:class:`SvdpPlant`), the reference solver, the steady-state solver and the
linearisation (:mod:`svdp_gym.analysis`).

State vector (SI units), see :data:`STATE_NAMES`; inputs ``u = [servo speed reference (rad/s),
piston-side spool reference (0..1), rod-side spool reference (0..1)]``.

Integrator: the small pump-side volumes V_pP, V_rP behind check valves make the system stiff
(eigenvalues near -1e6 1/s while the check valves conduct), so explicit schemes would need
microsecond steps. Each 1 ms control period is split into ``substeps`` (default 2) steps of the
two-stage Rosenbrock method ROS2 (Verwer et al. 1999, gamma = 1 + 1/sqrt(2)): L-stable,
second order for any matrix W = I - gamma h J (a W-method), one LU factorisation per Jacobian.
The Jacobian comes from forward differences of the same right-hand side, 7 coloured
evaluations for 14 states (:data:`JACOBIAN_SPARSITY`), and serves at most two consecutive
steps. A step whose embedded error estimate on the pressures exceeds
:data:`PRESSURE_ERROR_TOLERANCE_PA` (a check valve opening inside the step, which the
Jacobian at its start cannot see) is first retried with a fresh Jacobian, then halved.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from svdp_gym import components as c
from svdp_gym.parameters import SvdpParameters
from svdp_gym.tables import LookupTables, load_tables

STATE_NAMES: tuple[str, ...] = (
    "piston_position_m",
    "piston_velocity_m_s",
    "p_piston_pa",
    "p_rod_pa",
    "p_piston_pump_pa",
    "p_rod_pump_pa",
    "servo_speed_rad_s",
    "servo_acceleration_rad_s2",
    "spool_piston",
    "spool_rod",
    "relief_flow_piston_m3_s",
    "relief_flow_rod_m3_s",
    "spring_check_flow_piston_m3_s",
    "spring_check_flow_rod_m3_s",
)
(X_POS, X_VEL, X_PP, X_PR, X_PPP, X_PRP, X_W, X_WD, X_SPP, X_SPR, X_QP1, X_QR1, X_QP4, X_QR4) = range(14)
N_STATES = len(STATE_NAMES)

ALGEBRAIC_NAMES: tuple[str, ...] = (
    "pump_flow_piston_m3_s",        # Q_pP, into the piston chamber for omega > 0
    "pump_flow_rod_m3_s",           # Q_rP, out of the rod chamber for omega > 0
    "valve_flow_piston_m3_s",       # Q_pV, chamber to tank
    "valve_flow_rod_m3_s",          # Q_rV
    "relief_flow_piston_m3_s",      # Q_p1 (state)
    "relief_flow_rod_m3_s",         # Q_r1 (state)
    "check_flow_piston_m3_s",       # Q_p2, pump volume to chamber
    "check_flow_rod_m3_s",          # Q_r2
    "suction_flow_piston_m3_s",     # Q_p3, tank to pump volume
    "suction_flow_rod_m3_s",        # Q_r3
    "spring_check_flow_piston_m3_s",  # Q_p4 (state), pump volume to tank
    "spring_check_flow_rod_m3_s",     # Q_r4 (state)
    "leakage_flow_piston_m3_s",     # Q_pL
    "leakage_flow_rod_m3_s",        # Q_rL
    "spring_check_static_piston_m3_s",
    "spring_check_static_rod_m3_s",
    "relief_static_piston_m3_s",
    "relief_static_rod_m3_s",
    "bulk_modulus_piston_pa",
    "bulk_modulus_rod_pa",
    "bulk_modulus_piston_pump_pa",
    "bulk_modulus_rod_pump_pa",
    "equivalent_mass_kg",
    "gravity_force_n",
    "friction_force_n",
    "end_stop_force_n",
    "efficiency_piston_pump",
    "efficiency_rod_pump",
)
(A_QPP, A_QRP, A_QPV, A_QRV, A_QP1, A_QR1, A_QP2, A_QR2, A_QP3, A_QR3, A_QP4, A_QR4, A_QPL, A_QRL,
 A_QP4S, A_QR4S, A_QP1S, A_QR1S, A_BP, A_BR, A_BPP, A_BRP, A_MEQ, A_FG, A_FF, A_FS, A_EP, A_ER) = range(28)
N_ALGEBRAIC = len(ALGEBRAIC_NAMES)
N_INPUTS = 3

VECTOR_NAMES: tuple[str, ...] = (
    "piston_area", "rod_area", "stroke", "viscous_pos", "viscous_neg", "coulomb", "coulomb_scale",
    "mass_scale", "stop_stiffness", "stop_damping", "leak_p", "leak_r", "line_vol_p", "line_vol_r",
    "pump_vol_p", "pump_vol_r", "disp_p", "disp_r", "eff_off_p", "eff_off_r", "servo_wn", "servo_zeta",
    "prv_gain", "prv_tau", "prv_crack_p", "prv_crack_r", "pdv_tau", "cv_gain", "cv_transition",
    "spring_crack", "spring_tau", "beta_oil", "air_atm", "c_ad", "p_atm", "beta_floor", "p_tank",
    "speed_start", "speed_step", "pump_dp_start", "pump_dp_step", "spool_start", "spool_step",
    "pdv_dp_start", "pdv_dp_step", "cv_dp_start", "cv_dp_step", "pos_start", "pos_step",
)
(P_AP, P_AR, P_L, P_BVP, P_BVN, P_FC, P_FCS, P_MS, P_KS, P_DS, P_CLP, P_CLR, P_VLP, P_VLR, P_VPP, P_VPR,
 P_DP, P_DR, P_EOP, P_EOR, P_WN, P_ZETA, P_KPRV, P_TPRV, P_CRP, P_CRR, P_TPDV, P_KCV, P_CVT, P_SPC,
 P_TCV, P_BF, P_EA0, P_CAD, P_PATM, P_BFL, P_PT, P_SW0, P_SWD, P_PD0, P_PDD, P_SP0, P_SPD, P_VD0,
 P_VDD, P_CD0, P_CDD, P_X0, P_XD) = range(49)

SPRING_TABLE_CRACK_PA = 2.5e5
"""Cracking pressure the spring check-valve table was built for (svdp_gym/data/README.md)."""

CONTROL_PERIOD_S = 1e-3


def _uniform(grid: np.ndarray, name: str) -> tuple[float, float]:
    steps = np.diff(grid)
    if grid.ndim != 1 or grid.size < 2 or not np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        raise ValueError(f"table grid {name} must be uniform and increasing")
    return float(grid[0]), float(steps[0])


@dataclass(frozen=True, eq=False)
class PlantModel:
    """Parameters and tables packed for the numba kernels (build with :func:`compile_model`)."""

    params: SvdpParameters
    tables: LookupTables
    vector: np.ndarray
    arrays: tuple


@functools.lru_cache(maxsize=64)
def _compile_cached(params: SvdpParameters) -> PlantModel:
    return _compile(params, load_tables())


def compile_model(params: SvdpParameters = SvdpParameters(), tables: LookupTables | None = None) -> PlantModel:
    """Pack ``params`` and ``tables`` into the arrays the numba kernels read (cached)."""
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    if tables is None:
        return _compile_cached(params)
    return _compile(params, tables)


def _compile(p: SvdpParameters, t: LookupTables) -> PlantModel:
    two_pi = 2.0 * math.pi
    values = {
        "piston_area": p.piston_area_m2, "rod_area": p.rod_area_m2, "stroke": p.stroke_m,
        "viscous_pos": p.viscous_friction_positive_n_s_m, "viscous_neg": p.viscous_friction_negative_n_s_m,
        "coulomb": p.coulomb_friction_n, "coulomb_scale": p.coulomb_velocity_scale_m_s,
        "mass_scale": p.equivalent_mass_scale, "stop_stiffness": p.end_stop_stiffness_n_m,
        "stop_damping": p.end_stop_damping_n_s_m, "leak_p": p.leakage_piston_m3_s_pa,
        "leak_r": p.leakage_rod_m3_s_pa, "line_vol_p": p.line_volume_piston_m3,
        "line_vol_r": p.line_volume_rod_m3, "pump_vol_p": p.pump_volume_piston_m3,
        "pump_vol_r": p.pump_volume_rod_m3, "disp_p": p.displacement_piston_m3_rev / two_pi,
        "disp_r": p.displacement_rod_m3_rev / two_pi, "eff_off_p": p.efficiency_offset_piston,
        "eff_off_r": p.efficiency_offset_rod, "servo_wn": p.servo_natural_frequency_rad_s,
        "servo_zeta": p.servo_damping, "prv_gain": p.prv_flow_gain_m3_s_pa, "prv_tau": p.prv_time_constant_s,
        "prv_crack_p": p.prv_crack_piston_pa, "prv_crack_r": p.prv_crack_rod_pa,
        "pdv_tau": p.pdv_time_constant_s, "cv_gain": p.check_valve_gain,
        "cv_transition": p.check_valve_transition_pa, "spring_crack": p.spring_check_valve_crack_pa,
        "spring_tau": p.spring_check_valve_time_constant_s, "beta_oil": p.oil_bulk_modulus_pa,
        "air_atm": p.air_content_atm, "c_ad": p.adiabatic_constant, "p_atm": p.atmospheric_pressure_pa,
        "beta_floor": p.bulk_modulus_pressure_floor_pa, "p_tank": p.tank_pressure_pa,
    }
    for key, grid in (("speed", t.pump_speed_grid_rad_s), ("pump_dp", t.pump_dp_grid_pa),
                      ("spool", t.pdv_spool_grid), ("pdv_dp", t.pdv_dp_grid_pa),
                      ("cv_dp", t.cv_spring_dp_grid_pa), ("pos", t.position_grid_m)):
        values[f"{key}_start"], values[f"{key}_step"] = _uniform(np.asarray(grid, dtype=float), key)
    vector = np.array([values[name] for name in VECTOR_NAMES], dtype=np.float64)
    arrays = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (
        t.eta_piston_pump, t.eta_rod_pump, t.pdv_flow_m3_s, t.cv_spring_flow_m3_s,
        t.equivalent_mass_kg, t.gravity_force_n))
    return PlantModel(params=p, tables=t, vector=vector, arrays=arrays)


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
    alg[A_FG] = c.interp_uniform_1d(fg_tab, pv[P_X0], pv[P_XD], position)
    alg[A_FF] = c.friction_force(velocity, pv[P_BVP], pv[P_BVN], pv[P_FC], pv[P_FCS])
    alg[A_FS] = c.end_stop_force(position, velocity, pv[P_L], pv[P_KS], pv[P_DS])


@njit(cache=True)
def derivative_into(x, u, pv, alg, dx):
    """State derivative from the state and the algebraic variables (the balance equations)."""
    position = min(max(x[X_POS], 0.0), pv[P_L])
    velocity = x[X_VEL]
    dx[X_POS] = velocity
    dx[X_VEL] = (pv[P_AP] * x[X_PP] - pv[P_AR] * x[X_PR] - alg[A_FF] - alg[A_FG]  # eq. (2.1)
                 + alg[A_FS]) / alg[A_MEQ]
    volume_p = pv[P_AP] * position + pv[P_VLP]
    volume_r = pv[P_AR] * (pv[P_L] - position) + pv[P_VLR]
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
    algebraic_into(x, u, pv, tabs, alg)
    derivative_into(x, u, pv, alg, dx)


_JACOBIAN_SCALE = np.array([1e-2, 1e-2, 1e5, 1e5, 1e4, 1e4, 10.0, 1e3, 1e-2, 1e-2, 1e-5, 1e-5, 1e-5, 1e-5])
_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def _sparsity() -> np.ndarray:
    """Which state derivatives (rows) each state (column) can change: the couplings of the
    balance equations (2.1), (2.5)-(2.8), (2.10), (2.14), (2.15) and the component laws."""
    depends = {
        X_POS: (X_VEL,),
        X_VEL: (X_POS, X_VEL, X_PP, X_PR),
        X_PP: (X_POS, X_VEL, X_PP, X_PPP, X_W, X_SPP, X_QP1),
        X_PR: (X_POS, X_VEL, X_PR, X_PRP, X_W, X_SPR, X_QR1),
        X_PPP: (X_PP, X_PPP, X_W, X_QP4),
        X_PRP: (X_PR, X_PRP, X_W, X_QR4),
        X_W: (X_WD,),
        X_WD: (X_W, X_WD),
        X_SPP: (X_SPP,),
        X_SPR: (X_SPR,),
        X_QP1: (X_PP, X_QP1),
        X_QR1: (X_PR, X_QR1),
        X_QP4: (X_PPP, X_QP4),
        X_QR4: (X_PRP, X_QR4),
    }
    pattern = np.zeros((N_STATES, N_STATES), dtype=np.bool_)
    for row, columns in depends.items():
        pattern[row, list(columns)] = True
    return pattern


def _colour(pattern: np.ndarray) -> np.ndarray:
    """Greedy column colouring (Curtis-Powell-Reid): columns of one colour share no row, so one
    perturbed right-hand side gives all their Jacobian columns at once."""
    colours = -np.ones(pattern.shape[1], dtype=np.int64)
    for j in range(pattern.shape[1]):
        used = {colours[k] for k in range(j) if np.any(pattern[:, j] & pattern[:, k])}
        colours[j] = next(c for c in range(pattern.shape[1]) if c not in used)
    return colours


JACOBIAN_SPARSITY = _sparsity()
JACOBIAN_COLOURS = _colour(JACOBIAN_SPARSITY)
"""7 colours for 14 states: 8 right-hand-side evaluations per Jacobian instead of 15."""


@njit(cache=True)
def jacobian_into(x, u, pv, tabs, f0, jac_scale, sparsity, colours, n_colours, alg, xt, fj, jac):
    """Forward-difference Jacobian of the rhs at ``x`` (``f0 = f(x)``) by coloured columns."""
    n = x.shape[0]
    steps = np.empty(n)
    for j in range(n):
        steps[j] = 1e-7 * max(abs(x[j]), jac_scale[j])
    for colour in range(n_colours):
        for i in range(n):
            xt[i] = x[i]
        for j in range(n):
            if colours[j] == colour:
                xt[j] += steps[j]
        rhs_into(xt, u, pv, tabs, alg, fj)
        for j in range(n):
            if colours[j] == colour:
                for i in range(n):
                    jac[i, j] = (fj[i] - f0[i]) / steps[j] if sparsity[i, j] else 0.0


@njit(cache=True)
def _lu_solve_inplace(lu, piv, b):
    n = b.shape[0]
    for i in range(n):
        k = piv[i]
        tmp = b[i]
        b[i] = b[k]
        b[k] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= lu[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * b[j]
        b[i] = s / lu[i, i]


@njit(cache=True)
def _lu_factor_inplace(a, piv):
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
        pivot = a[k, k]
        if pivot == 0.0:
            return False
        for i in range(k + 1, n):
            a[i, k] /= pivot
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
    return True


ENERGY_NAMES = ("pump_hydraulic_energy_j", "valve_throttled_energy_j", "relief_throttled_energy_j")


POWER_NAMES = ("pump_power_piston_w", "pump_power_rod_w", "valve_power_piston_w", "valve_power_rod_w",
               "relief_power_w")


@njit(cache=True)
def power_into(x, alg, pv, power):
    """Hydraulic power of each pump (into the fluid > 0) and power throttled in the valves."""
    p_tank = pv[P_PT]
    power[0] = alg[A_QPP] * (x[X_PP] - x[X_PPP])
    power[1] = alg[A_QRP] * (x[X_PRP] - x[X_PR])
    power[2] = alg[A_QPV] * (x[X_PP] - p_tank)
    power[3] = alg[A_QRV] * (x[X_PR] - p_tank)
    power[4] = alg[A_QP1] * (x[X_PP] - p_tank) + alg[A_QR1] * (x[X_PR] - p_tank)


@njit(cache=True)
def _accumulate_energy(x, alg, pv, h, energy, power):
    power_into(x, alg, pv, power)
    energy[0] += h * (power[0] + power[1])
    energy[1] += h * (power[2] + power[3])
    energy[2] += h * power[4]


PRESSURE_ERROR_TOLERANCE_PA = 3e4
"""Local error bound of one ROS2 step on the four pressures (embedded first-order estimate).

A check valve that opens inside a step is invisible to the Jacobian taken at its start (zero
conductance while closed): when the spring check valve of a pump volume closes with its lagged
flow still draining V_pP, the step overshoots far past the suction valve's opening, to -50 bar
and below at 2 sub-steps, and the floored bulk modulus (0.1 bar) then keeps it there for tens
of milliseconds. A step whose estimate exceeds this bound (0.3 bar) is retried with a fresh
Jacobian, then redone as two halves (down to 1/64 of the sub-step). Smooth runs are nearly
untouched (the step tests of appendix B.4); uniformly random actions split several per cent of
the sub-steps. 0.2 bar cost 20 % of the env's speed under random actions; 0.5 bar let the
results of the V_pP = 0.05 l and 0.2 l variants differ by numerical noise alone."""
_MAX_HALVINGS = 6


@njit(cache=True)
def _ros2_step(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, k1, k2, xt, w, piv,
               x_new, fresh):
    """One ROS2 step of length ``h`` from ``x`` into ``x_new``. Returns the largest pressure
    error estimate |x_new - (x + h k1)| (Pa), or -1.0 if the step failed (singular, not finite).

    ``fresh`` False reuses the factorised ``w`` of the previous step of the same ``h`` (a W-method
    stays second order with any W; the error estimate still guards the step)."""
    n = x.shape[0]
    if fresh:
        if not _factor_w(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, xt, w, piv):
            return -1.0
    for i in range(n):
        k1[i] = f0[i]
    _lu_solve_inplace(w, piv, k1)
    for i in range(n):
        xt[i] = x[i] + h * k1[i]
    rhs_into(xt, u, pv, tabs, alg, fj)
    for i in range(n):
        k2[i] = fj[i] - 2.0 * k1[i]
    _lu_solve_inplace(w, piv, k2)
    for i in range(n):
        x_new[i] = x[i] + h * (1.5 * k1[i] + 0.5 * k2[i])
        if not math.isfinite(x_new[i]):
            return -1.0
    error = 0.0
    for i in range(X_PP, X_PRP + 1):
        error = max(error, abs(0.5 * h * (k1[i] + k2[i])))
    return error


@njit(cache=True)
def _factor_w(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, xt, w, piv):
    """W = I - gamma h J at ``x`` (``f0 = f(x)``), LU-factorised in place. False if singular."""
    n = x.shape[0]
    jacobian_into(x, u, pv, tabs, f0, jac_scale, sparsity, colours, n_colours, alg, xt, fj, w)
    for i in range(n):
        # A positive diagonal entry is the d(beta)/dp term of a chamber being compressed at
        # low pressure (appendix C.1's K_beta, growth rates of ~1e3-1e4 1/s below 1 bar).
        # With gamma h J_ii > 1 it would flip the sign of the step and create spurious fixed
        # points; ROS2 is a W-method (order 2 for any W), so that entry is left explicit.
        if w[i, i] > 0.0:
            w[i, i] = 0.0
        for j in range(n):
            w[i, j] *= -_GAMMA * h
        w[i, i] += 1.0
    return _lu_factor_inplace(w, piv)


@njit(cache=True)
def advance(x, u, pv, tabs, duration, substeps, jac_scale, sparsity, colours, energy):
    """Advance ``x`` in place by ``duration`` seconds with ``substeps`` ROS2 steps.

    A sub-step whose pressure error estimate exceeds :data:`PRESSURE_ERROR_TOLERANCE_PA` is
    redone in halves (see there). Adds to ``energy`` (see :data:`ENERGY_NAMES`) the pump
    hydraulic energy and the energy throttled in the proportional and relief valves, sampled
    at each step's start. Returns False if a step stopped being finite (``x`` then holds the
    last finite step, partly advanced).
    """
    n = x.shape[0]
    big_h = duration / substeps
    alg = np.empty(N_ALGEBRAIC)
    f0 = np.empty(n)
    fj = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    xt = np.empty(n)
    x_new = np.empty(n)
    step_energy = np.empty(3)
    power = np.empty(len(POWER_NAMES))
    w = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    n_colours = int(colours.max()) + 1
    factored_h = -1.0
    reused = False
    for _ in range(substeps):
        # Steps of big_h / 2**level; done counts the finished ones at the current level.
        level = 0
        done = 0
        while done < (1 << level):
            h = big_h / (1 << level)
            rhs_into(x, u, pv, tabs, alg, f0)
            for i in range(3):
                step_energy[i] = 0.0
            _accumulate_energy(x, alg, pv, h, step_energy, power)  # before the Jacobian reuses alg
            # a Jacobian serves at most one following step of the same length (age <= h)
            fresh = h != factored_h or reused
            error = _ros2_step(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, k1,
                               k2, xt, w, piv, x_new, fresh)
            factored_h = h
            reused = not fresh
            rejected = error < 0.0 or error > PRESSURE_ERROR_TOLERANCE_PA
            if rejected and not fresh:  # retry with a Jacobian of this state before halving
                factored_h = -1.0
                continue
            if rejected and level < _MAX_HALVINGS:
                factored_h = -1.0
                level += 1
                done *= 2
                continue
            if error < 0.0:
                return False
            for i in range(3):
                energy[i] += step_energy[i]
            for i in range(n):
                x[i] = x_new[i]
            done += 1
    return True


@njit(cache=True)
def run_open_loop(x, inputs, pv, tabs, substeps, jac_scale, sparsity, colours, record):
    """Apply one row of ``inputs`` per 1 ms period; write the state after each into ``record``."""
    energy = np.zeros(3)
    for k in range(inputs.shape[0]):
        if not advance(x, inputs[k], pv, tabs, CONTROL_PERIOD_S, substeps, jac_scale, sparsity, colours, energy):
            return k
        record[k, :] = x
    return inputs.shape[0]


def simulate(x0: np.ndarray, inputs: np.ndarray, model: PlantModel | SvdpParameters | None = None,
             substeps: int = 2) -> np.ndarray:
    """Open-loop run with the fast integrator: one row of ``inputs`` (N, 3) per 1 ms period.

    Returns the states after each period, shape (N, 14); rows after a non-finite state are NaN.
    Inputs are used as given (no clipping).
    """
    m = _model(model)
    x = np.array(x0, dtype=np.float64)
    u = np.ascontiguousarray(inputs, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must have shape (N, {N_INPUTS}), got {u.shape}")
    record = np.full((u.shape[0], N_STATES), np.nan)
    run_open_loop(x, u, m.vector, m.arrays, substeps, _JACOBIAN_SCALE, JACOBIAN_SPARSITY, JACOBIAN_COLOURS, record)
    return record


def _model(model: PlantModel | SvdpParameters | None) -> PlantModel:
    if model is None:
        return compile_model()
    if isinstance(model, SvdpParameters):
        return compile_model(model)
    if isinstance(model, PlantModel):
        return model
    raise TypeError(f"model must be PlantModel or SvdpParameters, got {type(model).__name__}")


def rhs(t: float, x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """dx/dt of the full nonlinear model (t is unused: the plant is time invariant)."""
    m = _model(model)
    dx = np.empty(N_STATES)
    rhs_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), m.vector, m.arrays,
             np.empty(N_ALGEBRAIC), dx)
    return dx


def algebraic(x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> dict[str, float]:
    """Named flows, bulk moduli and forces at state ``x`` (SI units)."""
    m = _model(model)
    alg = np.empty(N_ALGEBRAIC)
    algebraic_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), m.vector, m.arrays, alg)
    return dict(zip(ALGEBRAIC_NAMES, alg.tolist()))


def rest_state(position_m: float, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """The piston at rest at ``position_m``: the low chamber at the 2.5 bar anti-cavitation
    floor, the other holding the gravity load (table 5.1's 0 mm/s rows), pump volumes at the
    spring check-valve cracking pressure."""
    m = _model(model)
    p = m.params
    if not 0.0 <= position_m <= p.stroke_m:
        raise ValueError(f"position_m must be within [0, {p.stroke_m}] m, got {position_m}")
    floor = p.spring_check_valve_crack_pa + p.tank_pressure_pa
    gravity = float(np.interp(position_m, m.tables.position_grid_m, m.tables.gravity_force_n))
    if gravity >= 0.0:
        p_rod = floor
        p_piston = (gravity + p.rod_area_m2 * p_rod) / p.piston_area_m2
    else:
        p_piston = floor
        p_rod = (p.piston_area_m2 * p_piston - gravity) / p.rod_area_m2
    x = np.zeros(N_STATES)
    x[X_POS] = position_m
    x[X_PP] = p_piston
    x[X_PR] = p_rod
    x[X_PPP] = floor
    x[X_PRP] = floor
    return x


@dataclass(frozen=True)
class StepClipping:
    """Which inputs of the last :meth:`SvdpPlant.step` were outside their physical range."""

    servo_speed: bool
    spool_piston: bool
    spool_rod: bool

    @property
    def any(self) -> bool:
        return self.servo_speed or self.spool_piston or self.spool_rod


class SvdpPlant:
    """Stateful 1 kHz wrapper: ``step`` advances exactly one control period (1 ms).

    Inputs beyond the physical range are clipped (servo +-3000 rpm, spools 0..1) and the
    clipping is returned; NaN or infinite inputs raise ValueError and leave the state as it was.
    """

    def __init__(self, params: SvdpParameters = SvdpParameters(), tables: LookupTables | None = None,
                 substeps: int = 2) -> None:
        if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or not 1 <= substeps <= 1000:
            raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
        self._tables = tables
        self.model = compile_model(params, tables)
        self.substeps = int(substeps)
        self._u = np.zeros(N_INPUTS)
        self.energy_j = np.zeros(3)
        """Running integrals since reset, see :data:`ENERGY_NAMES`."""
        self.state = rest_state(0.1, self.model)
        self.time_s = 0.0

    @property
    def params(self) -> SvdpParameters:
        return self.model.params

    def set_params(self, params: SvdpParameters) -> None:
        """Swap the parameters (randomisation); the state is kept."""
        self.model = compile_model(params, self._tables)

    def reset(self, state: np.ndarray | None = None, position_m: float = 0.1) -> np.ndarray:
        """Restart from ``state`` (copied) or from rest at ``position_m``."""
        if state is None:
            new_state = rest_state(position_m, self.model)
        else:
            new_state = np.array(state, dtype=np.float64)
            if new_state.shape != (N_STATES,) or not np.all(np.isfinite(new_state)):
                raise ValueError(f"state must be a finite array of shape ({N_STATES},)")
        self.state = new_state
        self.time_s = 0.0
        self._u[:] = 0.0
        self.energy_j[:] = 0.0
        return self.state.copy()

    def step(self, servo_speed_ref_rad_s: float, spool_piston: float, spool_rod: float = 0.0) -> tuple[bool, StepClipping]:
        """Advance 1 ms. Returns (state finite, clipping). The state is updated in place."""
        limit = self.model.params.servo_speed_limit_rad_s
        for name, value in (("servo_speed_ref_rad_s", servo_speed_ref_rad_s), ("spool_piston", spool_piston),
                            ("spool_rod", spool_rod)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        servo = min(max(servo_speed_ref_rad_s, -limit), limit)
        spool_p = min(max(spool_piston, 0.0), 1.0)
        spool_r = min(max(spool_rod, 0.0), 1.0)
        clipping = StepClipping(servo != servo_speed_ref_rad_s, spool_p != spool_piston, spool_r != spool_rod)
        return self.advance_period(servo, spool_p, spool_r), clipping

    def advance_period(self, servo_speed_ref_rad_s: float, spool_piston: float, spool_rod: float) -> bool:
        """The hot path of :meth:`step` for callers that already validated and limited the
        inputs (the env): no checks, no clipping report. Returns whether the state is finite."""
        u = self._u
        u[0] = servo_speed_ref_rad_s
        u[1] = spool_piston
        u[2] = spool_rod
        self.time_s += CONTROL_PERIOD_S
        return advance(self.state, u, self.model.vector, self.model.arrays, CONTROL_PERIOD_S,
                       self.substeps, _JACOBIAN_SCALE, JACOBIAN_SPARSITY, JACOBIAN_COLOURS, self.energy_j)

    def outputs(self) -> dict[str, float]:
        """Every state and derived quantity (flows, pump hydraulic power, throttled power)."""
        alg = np.empty(N_ALGEBRAIC)
        algebraic_into(self.state, self._u, self.model.vector, self.model.arrays, alg)
        power = np.empty(len(POWER_NAMES))
        power_into(self.state, alg, self.model.vector, power)
        out = dict(zip(STATE_NAMES, self.state.tolist()))
        out.update(zip(ALGEBRAIC_NAMES, alg.tolist()))
        out.update(zip(POWER_NAMES, power.tolist()))
        return out
