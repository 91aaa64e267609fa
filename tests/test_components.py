"""Component laws of thesis section 2.1 (svdp_gym.plant.components), each checked on its own.

Expected values are computed here from the printed formulas, independently of the kernels.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from svdp_gym.plant import components as c
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.tables import interp2, load_tables

P = SvdpParameters()
BAR = 1e5


# --- bulk modulus, eq. (2.17)-(2.19) -------------------------------------------------------

def beta_expected(p: float) -> float:
    """Eq. (2.17)-(2.19) written out at the gauge pressure p (no +1 bar; docs/model.md, "Bulk modulus")."""
    eps0, cad, p_atm, beta_f = P.air_content_atm, P.adiabatic_constant, P.atmospheric_pressure_pa, P.oil_bulk_modulus_pa
    eps = 1.0 / ((1.0 - eps0) / eps0 * (p_atm / p) ** (-1.0 / cad) + 1.0)  # eq. (2.19)
    beta_air = cad * p                                                     # eq. (2.18)
    return 1.0 / (1.0 / beta_f + eps * (1.0 / beta_air - 1.0 / beta_f))    # eq. (2.17)


def beta(p: float) -> float:
    return c.bulk_modulus(p, P.oil_bulk_modulus_pa, P.air_content_atm, P.adiabatic_constant,
                          P.atmospheric_pressure_pa, P.bulk_modulus_pressure_floor_pa)


@pytest.mark.parametrize("p_bar", [0.5, 2.5, 25.0, 100.0, 200.0])
def test_bulk_modulus_matches_eq_2_17_to_2_19(p_bar):
    assert beta(p_bar * BAR) == pytest.approx(beta_expected(p_bar * BAR), rel=1e-12)


def test_bulk_modulus_values_and_shape():
    # Hand figures (bound 2e-4, their rounding): at 25 bar the air fraction is
    # 1/(199 * 25^(1/1.4) + 1) = 5.041e-4 and beta = 1 / (2e-9 + 5.041e-4 * (1/(1.4 * 25e5) - 2e-9))
    # = 4666 bar (93.3 % of beta_F); at 100 bar 4968 bar (99.4 %); at 2.5 bar, the spring check
    # valves' floor, eps = 2.605e-3 and beta = 1059.7 bar (21 %, figure 2.7's soft end); monotone
    # toward beta_F.
    assert beta(25 * BAR) == pytest.approx(4666e5, rel=2e-4)
    assert beta(100 * BAR) == pytest.approx(4968e5, rel=2e-4)
    assert beta(2.5 * BAR) == pytest.approx(1059.7e5, rel=2e-4)
    grid = np.linspace(0.2, 250, 200) * BAR
    values = np.array([beta(p) for p in grid])
    assert np.all(np.diff(values) > 0) and values[-1] < P.oil_bulk_modulus_pa


@pytest.mark.parametrize("p", [0.0, -3e5, 0.5 * P.bulk_modulus_pressure_floor_pa])
def test_bulk_modulus_floor_below_0_1_bar(p):
    floor = P.bulk_modulus_pressure_floor_pa
    assert beta(p) == beta(floor) == pytest.approx(beta_expected(floor), rel=1e-12)
    assert math.isfinite(beta(p)) and beta(p) > 0


# --- plain check valve, eq. (2.11)-(2.12), regularised ---------------------------------------

K_CV = P.check_valve_gain
DP_T = P.check_valve_transition_pa


def cv(dp: float) -> float:
    return c.check_valve_flow(dp, K_CV, DP_T)


@pytest.mark.parametrize("dp", [0.0, -1.0, -1e5, -1e7])
def test_check_valve_closed_for_non_positive_drop(dp):
    assert cv(dp) == 0.0


@pytest.mark.parametrize("dp", [DP_T, 1.0001 * DP_T, 1e4, 1e5, 50e5])
def test_check_valve_square_root_law_above_transition(dp):
    assert cv(dp) == pytest.approx(K_CV * math.sqrt(dp), rel=1e-12)


def test_check_valve_regularisation_is_c1():
    eps = 1e-6 * DP_T
    root_slope = K_CV / (2 * math.sqrt(DP_T))
    # No jump: the change across [dp_t - eps, dp_t + eps] is the slope times 2 eps.
    assert abs(cv(DP_T + eps) - cv(DP_T - eps)) <= 1.001 * root_slope * 2 * eps
    slope_below = (cv(DP_T - eps) - cv(DP_T - 2 * eps)) / eps
    slope_above = (cv(DP_T + 2 * eps) - cv(DP_T + eps)) / eps
    assert slope_below == pytest.approx(root_slope, rel=1e-4)
    assert slope_above == pytest.approx(root_slope, rel=1e-4)
    # At dp -> 0+ flow and conductance both go to zero (the valve cracks smoothly):
    # Q = k sqrt(dp_t) (2.5 xi^2 - 1.5 xi^3), xi = dp / dp_t.
    xi = 1e-3 / DP_T
    assert cv(1e-3) == pytest.approx(K_CV * math.sqrt(DP_T) * xi * xi * (2.5 - 1.5 * xi), rel=1e-12)
    assert (cv(2e-3) - cv(1e-3)) / 1e-3 < 1e-4 * K_CV / math.sqrt(DP_T)
    # Monotone across the whole range.
    grid = np.linspace(-DP_T, 4 * DP_T, 2001)
    assert np.all(np.diff([cv(d) for d in grid]) >= 0)


# --- relief valve, eq. (2.9)-(2.10) static part ----------------------------------------------

@pytest.mark.parametrize("p_bar, expected", [(0.0, 0.0), (169.99, 0.0), (170.0, 0.0), (171.0, 1.0), (180.0, 10.0)])
def test_relief_valve_static_law(p_bar, expected):
    q = c.relief_valve_static_flow(p_bar * BAR, P.prv_crack_piston_pa, P.tank_pressure_pa, P.prv_flow_gain_m3_s_pa)
    # 166.7e-6 m^3/s per bar of excess pressure (table A.1, per bar: docs/model.md).
    assert q == pytest.approx(expected * 166.7e-6, rel=1e-9, abs=1e-15)


def test_relief_valve_tank_pressure_shifts_cracking():
    q = c.relief_valve_static_flow(202e5, 200e5, 1e5, 1.667e-9)
    assert q == pytest.approx(1.667e-9 * 1e5)


# --- spring-loaded check valve, eq. (2.13) ---------------------------------------------------

@pytest.fixture(scope="module")
def tables():
    return load_tables()


def spring_cv(t, dp, crack=P.spring_check_valve_crack_pa):
    grid = t.cv_spring_dp_grid_pa
    return c.spring_check_valve_static_flow(dp, crack, t.cv_spring_crack_pa, t.cv_spring_flow_m3_s,
                                            grid[0], grid[1] - grid[0])


@pytest.mark.parametrize("dp_bar", [-5.0, 0.0, 1.0, 2.0, 2.49, 2.4999])
def test_spring_check_valve_closed_below_crack(tables, dp_bar):
    assert spring_cv(tables, dp_bar * BAR) == 0.0


def test_spring_check_valve_opens_above_crack(tables):
    lpm = 1e-3 / 60
    flows = np.array([spring_cv(tables, dp) for dp in np.linspace(2.5e5, 6e5, 200)])
    assert np.all(np.diff(flows) >= 0)
    assert spring_cv(tables, 2.6e5) > 0
    assert spring_cv(tables, 4.5e5) == pytest.approx(450 * lpm, rel=1e-9)  # figure 2.4's top point, a grid node
    # A 3.5 bar spring shifts the curve by 1 bar.
    assert spring_cv(tables, 3.49e5, crack=3.5e5) == 0.0
    assert spring_cv(tables, 4.0e5, crack=3.5e5) == pytest.approx(spring_cv(tables, 3.0e5), rel=1e-12)


# --- interpolation kernels -------------------------------------------------------------------

def test_interp_uniform_1d_matches_numpy(tables):
    rng = np.random.default_rng(1)
    grid, values = tables.position_grid_m, tables.gravity_force_n
    step = grid[1] - grid[0]
    for x in np.concatenate([rng.uniform(-0.1, 1.0, 300), grid[:5], grid[-5:]]):
        got = c.interp_uniform_1d(values, grid[0], step, x)
        assert got == pytest.approx(np.interp(x, grid, values), rel=1e-10, abs=1e-9)


def _bilinear(ga, gb, v, a, b):
    a = min(max(a, ga[0]), ga[-1])
    b = min(max(b, gb[0]), gb[-1])
    i = min(np.searchsorted(ga, a, side="right") - 1, ga.size - 2)
    j = min(np.searchsorted(gb, b, side="right") - 1, gb.size - 2)
    ta = (a - ga[i]) / (ga[i + 1] - ga[i])
    tb = (b - gb[j]) / (gb[j + 1] - gb[j])
    return ((1 - ta) * (1 - tb) * v[i, j] + (1 - ta) * tb * v[i, j + 1]
            + ta * (1 - tb) * v[i + 1, j] + ta * tb * v[i + 1, j + 1])


@pytest.mark.parametrize("name", ["pump", "pdv"])
def test_interp_uniform_2d_matches_manual_bilinear(tables, name):
    if name == "pump":
        ga, gb, v = tables.pump_speed_grid_rad_s, tables.pump_dp_grid_pa, tables.eta_piston_pump
    else:
        ga, gb, v = tables.pdv_spool_grid, tables.pdv_dp_grid_pa, tables.pdv_flow_m3_s
    rng = np.random.default_rng(2)
    a_pts = np.concatenate([rng.uniform(-0.1 * ga[-1], 1.1 * ga[-1], 200), [ga[0], ga[-1], ga[3]]])
    b_pts = np.concatenate([rng.uniform(-0.1 * gb[-1], 1.1 * gb[-1], 200), [gb[0], gb[-1], gb[7]]])
    scale = np.abs(v).max()
    for a, b in zip(a_pts, b_pts):
        got = c.interp_uniform_2d(v, ga[0], ga[1] - ga[0], gb[0], gb[1] - gb[0], a, b)
        assert got == pytest.approx(_bilinear(ga, gb, v, a, b), abs=1e-12 * scale)
    # Grid nodes are reproduced exactly.
    assert c.interp_uniform_2d(v, ga[0], ga[1] - ga[0], gb[0], gb[1] - gb[0], ga[4], gb[9]) == pytest.approx(v[4, 9])


def test_interp_2d_is_linear_on_a_plane():
    ga, gb = np.linspace(0, 3, 4), np.linspace(0, 10, 6)
    v = 2.0 + 3.0 * ga[:, None] - 0.5 * gb[None, :]
    assert c.interp_uniform_2d(v, 0.0, 1.0, 0.0, 2.0, 1.3, 7.1) == pytest.approx(2 + 3 * 1.3 - 0.5 * 7.1)


# --- pump, valve, friction, end stops --------------------------------------------------------

def test_pump_flow_sign_efficiency_and_cap(tables):
    t = tables
    args = (t.eta_piston_pump, 0.0, t.pump_speed_grid_rad_s[1], 0.0, t.pump_dp_grid_pa[1])
    d = P.displacement_piston_m3_rev / (2 * np.pi)
    q_pos, eta_pos = c.pump_flow(d, 200.0, 50e5, *args, 0.0)
    q_neg, eta_neg = c.pump_flow(d, -200.0, -50e5, *args, 0.0)
    # the map is looked up at |omega|, |dp| (python bilinear of svdp_gym.plant.tables as the reference)
    assert eta_pos == pytest.approx(interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, t.eta_piston_pump,
                                            200.0, 50e5), rel=1e-12)
    assert q_pos == pytest.approx(d * eta_pos * 200.0, rel=1e-12) and q_neg == -q_pos and eta_neg == eta_pos
    _, eta_up = c.pump_flow(d, 200.0, 50e5, *args, 0.02)
    assert eta_up == pytest.approx(eta_pos + 0.02, rel=1e-12)
    _, eta_cap = c.pump_flow(d, 200.0, 0.0, *args, 0.2)   # eta(dp = 0) = 0.98 + 0.2: capped at 1
    assert eta_cap == 1.0


def test_proportional_valve_odd_in_pressure_drop(tables):
    t = tables
    args = (t.pdv_flow_m3_s, 0.0, t.pdv_spool_grid[1], 0.0, t.pdv_dp_grid_pa[1])
    q = c.proportional_valve_flow(0.5, 30e5, *args)
    assert q > 0 and c.proportional_valve_flow(0.5, -30e5, *args) == -q
    assert c.proportional_valve_flow(0.0, 30e5, *args) == 0.0
    # full opening, compensated: measured 34.0002 l/min (table 2.2: 34 l/min)
    assert c.proportional_valve_flow(1.0, 100e5, *args) == pytest.approx(34e-3 / 60, rel=1e-4)


def test_friction_direction_dependence():
    bp, bn = P.viscous_friction_positive_n_s_m, P.viscous_friction_negative_n_s_m
    fc, s = P.coulomb_friction_n, P.coulomb_velocity_scale_m_s
    f = lambda v: c.friction_force(v, bp, bn, fc, s)  # noqa: E731
    assert f(0.0) == 0.0
    assert f(0.1) == pytest.approx(bp * 0.1 + fc * math.tanh(50.0), rel=1e-12)
    assert f(-0.1) == pytest.approx(-bn * 0.1 - fc * math.tanh(50.0), rel=1e-12)
    # tanh smoothing over the velocity scale s: half a scale gives tanh(0.5) = 46 % of F_c
    assert f(1e-3) == pytest.approx(bp * 1e-3 + fc * math.tanh(0.5), rel=1e-12)
    assert f(-1e-3) == pytest.approx(-bn * 1e-3 - fc * math.tanh(0.5), rel=1e-12)


def test_end_stop_force_sign_and_one_sidedness():
    k, d, L = P.end_stop_stiffness_n_m, P.end_stop_damping_n_s_m, P.stroke_m
    assert c.end_stop_force(0.4, 0.3, L, k, d) == 0.0
    assert c.end_stop_force(0.0, -0.2, L, k, d) == 0.0
    assert c.end_stop_force(L, 0.2, L, k, d) == 0.0
    assert c.end_stop_force(-1e-4, 0.0, L, k, d) == pytest.approx(k * 1e-4)       # pushes toward +x
    assert c.end_stop_force(L + 1e-4, 0.0, L, k, d) == pytest.approx(-k * 1e-4)   # pushes toward -x
    assert c.end_stop_force(-1e-4, -0.01, L, k, d) == pytest.approx(k * 1e-4 + d * 0.01)
    # Leaving the stop quickly: the damper would pull, the stop does not.
    assert c.end_stop_force(-1e-5, 1.0, L, k, d) == 0.0
    assert c.end_stop_force(L + 1e-5, -1.0, L, k, d) == 0.0


def test_first_order_lag():
    assert c.first_order_lag(1.0, 0.25, 0.016) == pytest.approx(0.75 / 0.016)
    assert c.first_order_lag(0.3, 0.3, 0.002) == 0.0
