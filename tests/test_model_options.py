"""The model options beyond the thesis: ``SvdpParameters.mass_derivative_term`` (the
energy-consistent piston equation) and ``SvdpParameters.motoring_leakage`` (pump leakage with
the pressure gradient when a pump is driven by it). Both default to 0, the thesis' eq. (2.1)
and (2.16); docs/model.md ("Model options") has what they change.

Measured figures are the ones ``python -m studies.model_options`` prints.
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from svdp_gym.plant import analysis as an
from svdp_gym.plant import model as md
from svdp_gym import plant as pl
from svdp_gym.plant.parameters import NOMINAL

RPM = 2.0 * math.pi / 60.0
BAR = 1e5
D_P = NOMINAL.displacement_piston_m3_rev / (2.0 * math.pi)
D_R = NOMINAL.displacement_rod_m3_rev / (2.0 * math.pi)


def with_options(**options) -> md.PlantModel:
    return md.compile_model(dataclasses.replace(NOMINAL, **options))


def mass_slope(model: md.PlantModel, position: float) -> float:
    """dM_eq/dx of the linearly interpolated table, from its two neighbouring entries."""
    grid, mass = model.tables.position_grid_m, model.tables.equivalent_mass_kg
    i = int(np.searchsorted(grid, position, side="right")) - 1
    return model.params.equivalent_mass_scale * (mass[i + 1] - mass[i]) / (grid[i + 1] - grid[i])


@pytest.fixture(scope="module")
def holding_minus_2500():
    """The table 5.1 point at 650 mm, -2500 rpm with p_p held at 25 bar (thesis model)."""
    return an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=md.compile_model())


# --- the energy-consistent piston equation ----------------------------------------------------

@pytest.mark.parametrize("weight", [0.5, 1.0])
def test_mass_derivative_term_is_half_the_mass_slope_times_v_squared(holding_minus_2500, weight):
    """M v' = F - weight 1/2 M_eq'(x) v^2, with F the forces of eq. (2.1); weight 0 is eq. (2.1)."""
    x, u = holding_minus_2500.state, holding_minus_2500.inputs
    thesis = with_options()
    option = with_options(mass_derivative_term=weight)
    alg = pl.algebraic(x, u, thesis)
    p = NOMINAL
    force = (p.piston_area_m2 * x[pl.X_PP] - p.rod_area_m2 * x[pl.X_PR] - alg["friction_force_n"]
             - alg["gravity_force_n"] + alg["end_stop_force_n"])
    mass = alg["equivalent_mass_kg"]
    assert pl.rhs(0.0, x, u, thesis)[pl.X_VEL] == pytest.approx(force / mass, rel=1e-12)
    extra = 0.5 * mass_slope(thesis, x[pl.X_POS]) * x[pl.X_VEL] ** 2 / mass
    assert abs(extra) > 1e-3  # 650 mm, -187 mm/s: M_eq' is large near the rod end
    assert pl.rhs(0.0, x, u, option)[pl.X_VEL] == pytest.approx(force / mass - weight * extra, rel=1e-12)
    # nothing else moves
    rest = [i for i in range(pl.N_STATES) if i != pl.X_VEL]
    assert np.array_equal(pl.rhs(0.0, x, u, option)[rest], pl.rhs(0.0, x, u, thesis)[rest])


def free_motion(weight: float):
    """The mechanics alone: pressures at 0, no friction. Launched at 1 m/s from 50 mm, the
    piston climbs through the steep part of M_eq(x) against gravity and falls back (stopped at
    50 mm, before the end stop). Integrates (x, v) with the plant's rhs and, beside them, the
    work of the 1/2 M_eq' v^2 term that eq. (2.1) omits."""
    params = dataclasses.replace(NOMINAL, viscous_friction_positive_n_s_m=0.0, viscous_friction_negative_n_s_m=0.0,
                                 coulomb_friction_n=0.0, mass_derivative_term=weight)
    model = md.compile_model(params)
    state, u = np.zeros(pl.N_STATES), np.zeros(pl.N_INPUTS)
    alg, dx = np.empty(pl.N_ALGEBRAIC), np.empty(pl.N_STATES)
    start = 0.05

    def f(t, y):
        state[pl.X_POS], state[pl.X_VEL] = y[0], y[1]
        md.rhs_into(state, u, model.vector, model.arrays, alg, dx)
        return [y[1], dx[pl.X_VEL], 0.5 * mass_slope(model, y[0]) * y[1] ** 3]

    def back(t, y):
        return y[0] - start
    back.terminal, back.direction = True, -1.0
    sol = solve_ivp(f, (0.0, 2.0), [start, 1.0, 0.0], method="DOP853", rtol=1e-10, atol=[1e-12, 1e-11, 1e-9],
                    events=back, dense_output=True)
    assert sol.success and sol.status == 1  # came back to 50 mm
    return model, sol.sol(np.linspace(0.0, sol.t[-1], 501))


def mechanical_energy(model: md.PlantModel, x: float, v: float) -> float:
    """1/2 M_eq v^2 + the work against F_g from 0 to x (exact for the linear table) + the end-stop springs."""
    grid, force = model.tables.position_grid_m, model.tables.gravity_force_n
    mass = model.params.equivalent_mass_scale * float(np.interp(x, grid, model.tables.equivalent_mass_kg))
    cells = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(grid))])
    if x <= grid[0]:
        potential = force[0] * (x - grid[0])
    else:
        i = int(np.searchsorted(grid, x, side="right")) - 1
        s = x - grid[i]
        potential = cells[i] + force[i] * s + 0.5 * (force[i + 1] - force[i]) / (grid[i + 1] - grid[i]) * s * s
    stiffness, stroke = model.params.end_stop_stiffness_n_m, model.params.stroke_m
    potential += 0.5 * stiffness * (min(x, 0.0) ** 2 + max(x - stroke, 0.0) ** 2)
    return 0.5 * mass * v * v + potential


@pytest.mark.slow  # each integration takes 3-4 s (the M_eq and F_g tables kink every mm)
def test_energy_consistent_mechanics_conserve_energy():
    # Measured: it climbs to 232.1 mm; largest |E - E0| 4.2e-5 J of E0 = 563.7 J (bound 1e-3 J).
    model, states = free_motion(1.0)
    energy = np.array([mechanical_energy(model, x, v) for x, v in states[:2].T])
    assert states[0].max() > 0.2
    assert np.max(np.abs(energy - energy[0])) < 1e-3


@pytest.mark.slow
def test_eq_2_1_gains_the_work_of_the_omitted_term():
    # Measured: eq. (2.1) as printed loses up to 135.8 J on the way up, so the piston turns at
    # 160.7 mm instead of 232.1 mm, and gets it back on the way down; E - E0 equals the work of
    # 1/2 M_eq' v^3 within 2.3e-5 J (bound 1e-3 J).
    model, states = free_motion(0.0)
    energy = np.array([mechanical_energy(model, x, v) for x, v in states[:2].T])
    assert np.max(np.abs(energy - energy[0] - states[2])) < 1e-3
    assert np.min(energy - energy[0]) < -100.0
    assert states[0].max() < 0.17


def test_energy_consistent_steady_state_balances_the_inertial_force():
    """At a steady velocity the term is a force, 1/2 M_eq' v^2: with it the +2500 rpm state at
    650 mm (M_eq' = 5.2e3 kg/m there) needs A_p p_p - A_r p_r larger by that amount."""
    # Measured: p_p 4.703 -> 4.846 bar.
    thesis = an.steady_state(0.650, 2500 * RPM, model=with_options())
    option_model = with_options(mass_derivative_term=1.0)
    option = an.steady_state(0.650, 2500 * RPM, model=option_model)
    for op, model in ((thesis, with_options()), (option, option_model)):
        assert op.residual < an.STEADY_STATE_TOLERANCE
    p = NOMINAL

    def net_force(op):
        alg = pl.algebraic(op.state, op.inputs, option_model)
        return (p.piston_area_m2 * op.state[pl.X_PP] - p.rod_area_m2 * op.state[pl.X_PR]
                - alg["gravity_force_n"] - alg["friction_force_n"])

    inertial = 0.5 * mass_slope(option_model, 0.650) * option.piston_velocity_m_s ** 2
    assert net_force(thesis) == pytest.approx(0.0, abs=1e-6)
    assert net_force(option) == pytest.approx(inertial, rel=1e-6)
    assert option.p_piston_bar - thesis.p_piston_bar == pytest.approx(0.143, abs=0.01)


def b4_case_1_inputs(negative_s: float = 2.0) -> np.ndarray:
    """Appendix B.4 case 1 from 750 mm: 0.5 s at rest, then -2250 rpm."""
    return np.concatenate([np.zeros((500, pl.N_INPUTS)), np.tile([-2250 * RPM, 0.0, 0.0], (int(negative_s * 1000), 1))])


def test_mass_derivative_term_barely_moves_the_b4_pressure_level():
    """The 1 kHz integrator integrates the same right-hand side (the term sits in
    ``model.derivative_into``, which the integrator also calls on its own): in case 1 of appendix
    B.4 it moves the mean chamber pressure of the negative phase by 0.02 bar (measured 30.13 ->
    30.11 bar; bound 0.5 bar)."""
    levels = {}
    for weight in (0.0, 1.0):
        model = with_options(mass_derivative_term=weight)
        states = pl.simulate(pl.rest_state(0.750, model), b4_case_1_inputs(), model)
        assert np.all(np.isfinite(states))
        levels[weight] = np.mean(states[500:, pl.X_PP:pl.X_PR + 1]) / BAR
    assert levels[0.0] == pytest.approx(30.1, abs=0.5)
    assert abs(levels[1.0] - levels[0.0]) < 0.5, levels


@pytest.mark.slow  # Radau, 2-3 s
def test_mass_derivative_term_in_the_integrator_matches_the_reference():
    # Measured over 0.1 s at rest and 0.5 s at -2250 rpm: velocity 0.0017 % of peak, p_p 0.0011
    # bar, p_r 0.0022 bar rms (bounds 0.5 % and 0.1 bar).
    model = with_options(mass_derivative_term=1.0)
    x0 = pl.rest_state(0.750, model)
    _, reference = an.reference_open_loop(x0, [(0.1, np.zeros(3)), (0.5, np.array([-2250 * RPM, 0.0, 0.0]))], model)
    inputs = np.concatenate([np.zeros((100, pl.N_INPUTS)), np.tile([-2250 * RPM, 0.0, 0.0], (500, 1))])
    fast = pl.simulate(x0, inputs, model)
    peak = np.max(np.abs(reference[:, pl.X_VEL]))
    assert np.sqrt(np.mean((fast[:, pl.X_VEL] - reference[:, pl.X_VEL]) ** 2)) / peak < 0.005
    for index in (pl.X_PP, pl.X_PR):
        assert np.sqrt(np.mean((fast[:, index] - reference[:, index]) ** 2)) / BAR < 0.1


# --- pump leakage when motoring ---------------------------------------------------------------

def test_motoring_pump_leaks_with_the_pressure_gradient(holding_minus_2500):
    """At -2500 rpm the 28 cc pump is driven by p_p (flow from 25 bar to 2.7 bar): with the
    option its map's leakage D |omega| (1 - eta) adds to the displaced flow instead of being taken
    from it. The 14.7 cc pump lifts oil into the rod chamber (pumping): unchanged."""
    x, u = holding_minus_2500.state, holding_minus_2500.inputs
    w = x[pl.X_W]
    thesis = pl.algebraic(x, u, with_options())
    assert thesis["pump_flow_piston_m3_s"] == pytest.approx(D_P * thesis["efficiency_piston_pump"] * w, rel=1e-12)
    for weight in (0.5, 1.0):
        option = pl.algebraic(x, u, with_options(motoring_leakage=weight))
        eta_p, eta_r = option["efficiency_piston_pump"], option["efficiency_rod_pump"]
        assert option["pump_flow_piston_m3_s"] == pytest.approx(D_P * w * (eta_p + 2 * weight * (1 - eta_p)),
                                                                 rel=1e-12)
        assert option["pump_flow_rod_m3_s"] == thesis["pump_flow_rod_m3_s"] == pytest.approx(D_R * eta_r * w,
                                                                                                 rel=1e-12)
    # 2 (1 - eta) D |omega| = 4.03 l/min more out of the piston chamber (measured, eta 0.971)
    extra = (option["pump_flow_piston_m3_s"] - thesis["pump_flow_piston_m3_s"]) * 60e3
    assert extra == pytest.approx(-4.03, abs=0.05)


def test_motoring_law_is_continuous_at_zero_pressure_difference():
    """The switch between the laws is a tanh over 0.1 bar (model.MOTORING_TRANSITION_PA):
    continuous through dp = 0 and fully switched 1 bar away from it."""
    model = with_options(motoring_leakage=1.0)
    x = pl.rest_state(0.650, model)
    u = np.array([2500 * RPM, 0.0, 0.0])
    x[pl.X_W] = u[0]
    flows, efficiencies = [], []
    differences = np.linspace(-1.0, 1.0, 2001) * BAR  # p_p - p_pp; > 0 is pumping at omega > 0
    for dp in differences:
        x[pl.X_PP] = x[pl.X_PPP] + dp
        alg = pl.algebraic(x, u, model)
        flows.append(alg["pump_flow_piston_m3_s"])
        efficiencies.append(alg["efficiency_piston_pump"])
    flows, efficiencies = np.array(flows), np.array(efficiencies)
    ideal = D_P * u[0]
    assert flows[-1] == pytest.approx(ideal * efficiencies[-1], rel=1e-9)  # pumping: eq. (2.16)
    assert flows[0] == pytest.approx(ideal * (2.0 - efficiencies[0]), rel=1e-9)  # motoring
    assert np.max(np.abs(np.diff(flows))) < 0.01 * (flows[0] - flows[-1])  # 1 mbar steps


def test_with_motoring_leakage_negative_rotation_no_longer_raises_the_pressures():
    """Figure 3.8 and table 5.1's -2500 rpm row need eq. (2.16) as printed: with the physical
    law the motoring 28 cc pump takes out more than the retracting piston displaces, so the
    lowest pressure stays at the floor and no valve opening holds 25 bar."""
    # Measured with the valve closed at -2500 rpm: p_p 2.76 / 2.75 / 2.74 bar at 100 / 375 /
    # 650 mm (thesis model: 93-97 bar, up to the rod relief); the 25 bar point stays reachable
    # up to motoring_leakage 0.34 at 650 mm.
    model = with_options(motoring_leakage=1.0)
    with pytest.raises(ValueError, match="with the valve closed p_p still falls"):
        an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=model)
    closed = an.steady_state(0.650, -2500 * RPM, model=model)
    assert closed.residual < an.STEADY_STATE_TOLERANCE
    assert closed.p_piston_bar < 3.0
    assert an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5,
                                               model=with_options(motoring_leakage=0.3)).spool_piston > 0.0


def test_with_motoring_leakage_positive_rotation_is_unchanged():
    """At +2500 rpm the 28 cc pump lifts oil and the 14.7 cc one circulates through the open
    anti-cavitation check valve: table 5.1's +2500 rpm row moves by less than 1 mbar."""
    # Measured: p_p 4.7026 -> 4.7024 bar at 650 mm.
    thesis = an.steady_state(0.650, 2500 * RPM, model=with_options())
    option = an.steady_state(0.650, 2500 * RPM, model=with_options(motoring_leakage=1.0))
    assert abs(option.p_piston_bar - thesis.p_piston_bar) < 1e-3
    assert abs(option.piston_velocity_m_s - thesis.piston_velocity_m_s) < 1e-5
