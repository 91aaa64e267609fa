"""Steady states (table 5.1, chapter 3) and linear models (eq. 5.26, 5.27) from the plant's
right-hand side; every steady state is checked to be an equilibrium.

Measured figures are the ones ``python -m studies.plant_fidelity`` prints; each bound states
its margin over them.
"""
import dataclasses
import math

import numpy as np
import pytest

from svdp_gym.plant import analysis as an
from svdp_gym.plant import model as md
from svdp_gym import plant as pl
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.tables import interp1

RPM = 2.0 * math.pi / 60.0
POSITIONS = (0.100, 0.375, 0.650)

# table 5.1 (bar): position -> (p_p, p_r)
TABLE_MINUS_2500 = {0.100: (25.0, 55.7), 0.375: (25.0, 59.6), 0.650: (25.0, 63.9)}
TABLE_ZERO = {0.100: (5.1, 2.5), 0.375: (3.2, 2.5), 0.650: (2.5, 5.5)}
TABLE_PLUS_2500 = {0.100: (8.9, 2.5), 0.375: (6.9, 2.5), 0.650: (4.7, 2.5)}


TABLE_TOLERANCE_BAR = 0.3
"""The model meets every pressure of table 5.1 within 0.095 bar (measured: p_r of the 650 mm holding
state); bound 0.3 bar."""


def close_enough(measured_bar: float, thesis_bar: float) -> bool:
    return abs(measured_bar - thesis_bar) <= TABLE_TOLERANCE_BAR


@pytest.fixture(scope="module")
def model():
    return pl.compile_model()


@pytest.fixture(scope="module")
def op_plus(model):
    return an.steady_state(0.650, 2500 * RPM, model=model)


@pytest.fixture(scope="module")
def op_minus(model):
    return an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=model)


def assert_equilibrium(op, model):
    """Every derivative but the position's, recomputed here from the plant's rhs, is below the
    solver's stated tolerance (scaled by STATE_SCALE: 1e-6 bar/s on the pressures)."""
    dx = pl.rhs(0.0, op.state, op.inputs, model)[1:] / md.STATE_SCALE[1:]
    assert np.max(np.abs(dx)) < an.STEADY_STATE_TOLERANCE, dict(zip(md.STATE_NAMES[1:], dx))
    assert op.residual == pytest.approx(np.max(np.abs(dx)), rel=1e-6, abs=1e-15)


@pytest.mark.parametrize("position", POSITIONS)
def test_table_5_1_plus_2500_rpm(model, position):
    # Measured p_p 8.82 / 6.88 / 4.70 bar, p_r 2.58 bar; velocity 1.7-2.0 % below the
    # table's 187.5 mm/s (bound 3 %); largest scaled derivative 1.2e-10 to 1.4e-9.
    op = an.steady_state(position, 2500 * RPM, model=model)
    assert_equilibrium(op, model)
    p_p, p_r = TABLE_PLUS_2500[position]
    assert close_enough(op.p_piston_bar, p_p), op.p_piston_bar
    assert close_enough(op.p_rod_bar, p_r), op.p_rod_bar
    assert op.piston_velocity_m_s == pytest.approx(0.1875, rel=0.03)


@pytest.mark.parametrize("position", POSITIONS)
def test_table_5_1_minus_2500_rpm_pressure_controlled(model, position):
    # Measured p_r 55.70 / 59.59 / 63.93 bar with the valve at 28.2 / 27.9 / 27.5 %.
    op = an.pressure_controlled_steady_state(position, -2500 * RPM, 25e5, model=model)
    assert_equilibrium(op, model)
    p_p, p_r = TABLE_MINUS_2500[position]
    assert op.p_piston_bar == pytest.approx(p_p, abs=1e-6)
    assert close_enough(op.p_rod_bar, p_r), op.p_rod_bar
    assert 0.2 < op.spool_piston < 0.4  # section 5.2: about 30 % opening


@pytest.mark.parametrize("position", POSITIONS)
def test_table_5_1_holding_state(model, position):
    """0 mm/s: the pumps only replace leakage, moving 0.1 mm/s the way the load pushes."""
    # Measured p_p / p_r 5.16 / 2.50, 3.21 / 2.50, 2.50 / 5.59 bar at servo speeds of 4.0, 3.0
    # and -1.9 rpm (bound 10 rpm).
    gravity = interp1(model.tables.position_grid_m, model.tables.gravity_force_n, position)
    velocity = math.copysign(1e-4, gravity)
    op = an.steady_state_at_velocity(position, velocity, model=model)
    assert_equilibrium(op, model)
    assert op.piston_velocity_m_s == pytest.approx(velocity, rel=1e-6)
    p_p, p_r = TABLE_ZERO[position]
    assert close_enough(op.p_piston_bar, p_p), op.p_piston_bar
    assert close_enough(op.p_rod_bar, p_r), op.p_rod_bar
    assert abs(op.state[pl.X_W]) < 10 * RPM


def poles(op, model):
    """Eigenvalues of the frozen-position Jacobian at ``op``, nearest zero first."""
    free = [int(i) for i in an.FREE_STATES]  # all but the position and the free air
    eigenvalues = np.linalg.eigvals(an.state_jacobian(op.state, op.inputs, model)[np.ix_(free, free)])
    return eigenvalues[np.argsort(np.abs(eigenvalues))]


def test_valve_shut_at_minus_250_rpm_the_pressures_climb_to_the_rod_relief(model):
    """750 mm, -250 rpm, valves shut (the figure 3.8 case): the pressures rise until the rod-side
    relief valve passes the flow imbalance, a stable equilibrium. Marching 60 s of the plant
    stopped on the way up, at p_p 38.7 bar with the pressures still rising at 3 bar/s."""
    # Measured: p_p 98.06 bar, p_r 200.03 bar, v -5.63 mm/s; the relief valve stiffens the
    # pressure level, the poles nearest zero are -8.2 +- 43.4j 1/s.
    p = model.params
    op = an.steady_state(0.750, -250 * RPM, model=model)
    assert_equilibrium(op, model)
    relief_flow = op.state[pl.X_QR1]
    assert relief_flow > 0.0
    assert op.state[pl.X_PR] == pytest.approx(p.prv_crack_rod_pa + relief_flow / p.prv_flow_gain_m3_s_pa, abs=1.0)
    assert 200.0 < op.p_rod_bar < 200.1
    alg = pl.algebraic(op.state, op.inputs, model)
    load = alg["gravity_force_n"] + alg["friction_force_n"]
    assert p.piston_area_m2 * op.state[pl.X_PP] - p.rod_area_m2 * op.state[pl.X_PR] == pytest.approx(load, abs=1e-3)
    assert op.piston_velocity_m_s == pytest.approx(-5.63e-3, rel=0.01)
    assert np.max(poles(op, model).real) < 0.0


def test_pressure_control_at_minus_250_rpm_holds_an_open_loop_unstable_equilibrium(model):
    """At 750 mm, -250 rpm the 25 bar equilibrium exists (valve at 16.3 %) but is unstable with
    the valve frozen: its slow pole is +0.035 1/s (measured), so sweeping the opening and letting
    the plant settle runs to the relief or to the floor. Holding p_p finds it; the earlier
    sweep returned 15.2 bar."""
    op = an.pressure_controlled_steady_state(0.750, -250 * RPM, 25e5, model=model)
    assert_equilibrium(op, model)
    assert op.p_piston_bar == pytest.approx(25.0, abs=1e-6)
    assert op.spool_piston == pytest.approx(0.163, abs=0.01)
    assert op.inputs[1] == op.spool_piston
    slowest = poles(op, model)[0]
    assert slowest.imag == 0.0
    assert slowest.real == pytest.approx(0.035, abs=0.01)


def test_positive_rotation_cannot_be_pressure_controlled(model):
    with pytest.raises(ValueError, match="out of reach: with the valve closed p_p still falls"):
        an.pressure_controlled_steady_state(0.650, 2500 * RPM, 25e5, model=model)


def test_valve_cannot_drain_a_pump_pair_of_equal_displacement():
    """With a 14.7 cc piston pump (D_p halved) the rod pump at -2500 rpm pushes A_p / A_r = 2
    times what the piston pump takes out, about 35 l/min: more than the fully open valve
    passes at 25 bar (34 l/min, table 2.2), so no opening holds 25 bar."""
    params = dataclasses.replace(NOMINAL, displacement_piston_m3_rev=0.5 * NOMINAL.displacement_piston_m3_rev)
    with pytest.raises(ValueError, match="out of reach: even the fully open valve cannot drain"):
        an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=params)


def test_velocity_beyond_the_pumps_reach_is_refused(model):
    # Measured: within +-3000 rpm the piston settles between -216.3 and 221.3 mm/s at 650 mm.
    with pytest.raises(ValueError, match="out of reach.*between -0.216.* and 0.221"):
        an.steady_state_at_velocity(0.650, 0.5, model=model)


def test_solver_that_runs_out_of_steps_says_how_far_it_got(model):
    with pytest.raises(an.SteadyStateError, match=r"after up to 5 implicit steps .* is still") as caught:
        an.steady_state(0.750, -250 * RPM, model=model, max_steps=5)
    assert caught.value.residual > an.STEADY_STATE_TOLERANCE
    assert caught.value.state[pl.X_POS] == 0.750


@pytest.mark.parametrize("kwargs,match", [
    ({"position_m": -0.01}, "position_m"),
    ({"servo_speed_rad_s": 4000 * RPM}, "servo_speed_rad_s"),
    ({"spool_piston": 1.5}, "spool_piston"),
    ({"spool_rod": -0.1}, "spool_rod"),
])
def test_steady_state_refuses_inputs_out_of_range(model, kwargs, match):
    arguments = {"position_m": 0.650, "servo_speed_rad_s": 1000 * RPM, **kwargs}
    with pytest.raises(ValueError, match=match):
        an.steady_state(model=model, **arguments)


def test_maximum_combined_load(model):
    """Section 3.2: at x = 0 and full positive speed (225 mm/s) the load is ~6.4 kN,
    p_p - alpha p_r ~ 10.5 bar. Measured 10.25 bar and 220.4 mm/s."""
    op = an.steady_state(0.0, 3000 * RPM, model=model)
    assert op.p_piston_bar - 0.5 * op.p_rod_bar == pytest.approx(10.5, abs=0.5)
    assert op.piston_velocity_m_s == pytest.approx(0.225, rel=0.05)


def test_g_plus_matches_eq_5_26(model, op_plus):
    # Measured against eq. (5.26): omega_n +0.6 %, zeta +4.3 %, DC gain +1.5 %, numerator +2.7 %.
    simple = an.linearize(op_plus, model).simplified()
    wn, zeta = simple.hydromechanical_mode()
    assert wn == pytest.approx(math.sqrt(2569), rel=0.02)  # 8.07 Hz
    assert zeta == pytest.approx(0.11, rel=0.10)
    assert simple.dc_gain()[0, 0] == pytest.approx(707.16e-6, rel=0.05)  # m/rad
    num, den = simple.transfer_function(0, 0)
    # 1.8 / (s^2 + 11.4 s + 2569): leading numerator coefficient over the monic denominator
    assert num[-2] / den[0] == pytest.approx(1.8, rel=0.05)


def test_g_plus_with_servo_matches_eq_5_24(model, op_plus):
    # Measured: omega_n^2 +1.2 %, 2 zeta omega_n +0.005 %.
    full = an.linearize(op_plus, model)
    poles = np.linalg.eigvals(full.A)
    servo = poles[np.argmax(np.abs(poles))]
    assert abs(servo) ** 2 == pytest.approx(3.9e5, rel=0.03)
    assert -2 * servo.real == pytest.approx(439.8, rel=0.03)


def test_g_plus_full_model_is_softer_than_the_thesis(model, op_plus):
    """With every component kept, the open anti-cavitation check valve pins p_r at the floor, so
    only the piston side is compliant: omega_n^2 loses the alpha^2 beta_r / V_r share of Phi."""
    thesis_wn, _ = an.linearize(op_plus, model).simplified().hydromechanical_mode()
    full_wn, _ = an.linearize(op_plus, model, assumptions="full").hydromechanical_mode()
    alg = pl.algebraic(op_plus.state, op_plus.inputs, model)
    p = model.params
    x = op_plus.state[pl.X_POS]
    stiff_p = alg["bulk_modulus_piston_pa"] / (p.piston_area_m2 * x + p.line_volume_piston_m3)
    stiff_r = p.area_ratio ** 2 * alg["bulk_modulus_rod_pa"] / (p.rod_area_m2 * (p.stroke_m - x) + p.line_volume_rod_m3)
    assert full_wn / thesis_wn == pytest.approx(math.sqrt(stiff_p / (stiff_p + stiff_r)), rel=0.03)


@pytest.fixture(scope="module")
def g_minus_thesis(model, op_minus):
    return an.linearize(op_minus, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()


@pytest.fixture(scope="module")
def g_minus_signed(model, op_minus):
    return an.linearize(op_minus, model, spool_for_gain=0.35).simplified()


THESIS_G_MINUS_DC = np.array([[0.75e-3, 134.4e-3], [-26.31e3, -135.27e6]])
"""DC gains of eq. (5.27): [[G11 m/s per rad/s, G12 m/s], [G21 Pa per rad/s, G22 Pa]]."""


def test_g_minus_matches_eq_5_27_with_the_thesis_pump_slope(g_minus_thesis):
    # Measured against eq. (5.27): omega_n 84.29 rad/s (+0.1 %), zeta 0.1377 (-0.2 %); DC gains
    # G11 +0.3 %, G12 -25.5 %, G21 -6.5 %, G22 -12.9 %; zeros G12 +0.366, G21 +4.023;
    # RGA 1.029; G22 zeros s^2 + 22.4 s + 3071 (+0.5 %, +0.3 %).
    wn, zeta = g_minus_thesis.hydromechanical_mode()
    assert wn == pytest.approx(84.2, rel=0.02)
    assert zeta == pytest.approx(0.138, rel=0.05)
    dc = g_minus_thesis.dc_gain()
    ratio = dc / THESIS_G_MINUS_DC
    # G11, G21 within 10 %. G12 and G22 are low through the valve's pressure slope K_qpp
    # (test_g_minus_valve_slope_at_the_25_bar_node): G22 bound 15 %, G12 (low together with its
    # slow zero, +0.366 against +0.43) 30 %.
    assert np.all(np.abs(ratio[[0, 1], [0, 0]] - 1.0) < 0.10), ratio
    assert abs(ratio[1, 1] - 1.0) < 0.15, ratio
    assert abs(ratio[0, 1] - 1.0) < 0.30, ratio
    zeros_12 = g_minus_thesis.zeros(0, 1)
    zeros_21 = g_minus_thesis.zeros(1, 0)
    assert np.any(np.isclose(zeros_12, 0.43, atol=0.1))
    assert np.any(np.isclose(zeros_21, 4.1, atol=0.25))
    rga = an.relative_gain_array(dc)
    assert rga[0, 0] == pytest.approx(1.036, abs=0.015)
    # G22 zeros s^2 + 22.3 s + 3062
    z22 = g_minus_thesis.zeros(1, 1)
    assert np.prod(z22).real == pytest.approx(3062, rel=0.02)
    assert -np.sum(z22).real == pytest.approx(22.3, rel=0.02)


def test_g_minus_valve_slope_at_the_25_bar_node(model, op_minus, g_minus_thesis):
    """25 bar is a node of the valve map's 5 bar pressure grid, so the central difference
    takes the mean of the two cells' slopes for K_qpp (eq. 5.4). The flatter cell above 25 bar
    alone (p_p 20 Pa higher) gives G12 -19.5 %, G22 -5.9 % against eq. (5.27) (measured), the
    figures of a p_p that misses the node; the steeper cell below gives G12 -30.6 %, G22 -18.9 %."""
    ratios = {}
    for side, offset_pa in (("above", 20.0), ("below", -20.0)):
        state = op_minus.state.copy()
        state[pl.X_PP] += offset_pa
        shifted = an.OperatingPoint(state=state, inputs=op_minus.inputs, residual=op_minus.residual)
        g = an.linearize(shifted, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()
        ratios[side] = g.dc_gain() / THESIS_G_MINUS_DC
    mean = g_minus_thesis.dc_gain() / THESIS_G_MINUS_DC
    assert abs(ratios["above"][1, 1] - 1.0) < 0.07 and abs(ratios["above"][0, 1] - 1.0) < 0.21, ratios["above"]
    assert ratios["below"][1, 1] < mean[1, 1] < ratios["above"][1, 1]
    assert ratios["below"][0, 1] < mean[0, 1] < ratios["above"][0, 1]


def test_g_minus_with_the_signed_pump_slope(g_minus_signed, model, op_minus):
    """The physically signed derivative keeps everything but G12's zero, which then sits at
    -K_rleak beta_r / V_r < 0 (left half plane) and flips G12's DC gain.

    Measured: omega_n 84.25 rad/s, zeta 0.1360 (-1.4 %), G21 zero +3.26, G12 zero -0.500,
    RGA 0.965."""
    wn, zeta = g_minus_signed.hydromechanical_mode()
    assert wn == pytest.approx(84.2, rel=0.02)
    assert zeta == pytest.approx(0.138, rel=0.05)
    dc = g_minus_signed.dc_gain()
    assert np.all(np.sign(dc) == np.sign(THESIS_G_MINUS_DC) * np.array([[1, -1], [1, 1]]))
    assert np.any(np.isclose(g_minus_signed.zeros(1, 0), 4.1, atol=1.0))
    zero_12 = g_minus_signed.zeros(0, 1)
    slow = zero_12[np.argmin(np.abs(zero_12))]
    a_rr = g_minus_signed.A[2, 2]  # -K_rleak beta_r / V_r
    assert slow.real == pytest.approx(a_rr, rel=1e-3)
    assert slow.real < 0
    rga = an.relative_gain_array(dc)
    assert rga[0, 0] == pytest.approx(0.965, abs=0.015)


def test_linearize_rejects_unknown_options(model, op_plus):
    with pytest.raises(ValueError, match="assumptions"):
        an.linearize(op_plus, model, assumptions="nope")
    with pytest.raises(ValueError, match="pump_slope"):
        an.linearize(op_plus, model, pump_slope="nope")
