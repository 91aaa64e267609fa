"""The air-release fluid option (``SvdpParameters.air_release``, docs/lab.md "Fluid model").

Off (the default) the plant is the thesis' eq. (2.17)-(2.19) with a constant epsilon_A0, bit
for bit; on, each volume's free air is a state that is released toward a pressure-dependent
equilibrium and absorbed again, and the same checks as the rest of the plant hold: the energy
ledger, the Radau cross-check, the switching-accuracy bounds, the vapour-pressure floor.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from svdp_gym import plant as pl
from svdp_gym.plant import analysis
from svdp_gym.plant import components as c
from svdp_gym.plant import model as md
from svdp_gym.plant.parameters import NOMINAL

BAR = 1e5
RPM = math.pi / 30.0
ON = dataclasses.replace(NOMINAL, air_release=1.0)
AIR = (md.X_EP, md.X_ER, md.X_EPP, md.X_ERP)
PRESSURES = (md.X_PP, md.X_PR, md.X_PPP, md.X_PRP)

# The state after 400 ms of these inputs from rest at 300 mm, recorded on the tree before the
# option existed (commit 83b6949, ``pl.simulate``), as float.hex: the option off must give it
# bit for bit (the four free-air states are appended and stay 0).
BEFORE_THE_OPTION = (
    '0x1.3e2c9e4b159aep-2', '-0x1.1365862d351f8p-3', '0x1.640161f280094p+18', '0x1.345e9f10f8864p+20',
    '0x1.001d0c28692e5p+18', '-0x1.02b57ec948abdp+10', '-0x1.78fdb9effea45p+7', '-0x1.2b80a69c971cap-36',
    '0x1.fa0e19ee8d07cp-11', '0x0.0p+0', '0x0.0p+0', '0x0.0p+0', '0x1.b0d310ab34189p-11',
    '0x1.38478fb0776e2p-303')


def recorded_inputs() -> np.ndarray:
    u = np.zeros((400, 3))
    u[:200, 0] = 2500 * RPM
    u[200:, 0] = -1800 * RPM
    u[100:300, 1] = 0.5
    return u


def test_option_off_is_the_tree_before_bit_for_bit():
    x = pl.simulate(pl.rest_state(0.3), recorded_inputs())
    assert x.shape[1] == len(BEFORE_THE_OPTION) + 4
    assert [float(v).hex() for v in x[-1, :14]] == list(BEFORE_THE_OPTION)
    assert np.all(x[:, 14:] == 0.0)


def test_option_off_ignores_the_options_parameters():
    # Off, none of the option's parameters is read: a rollout with all of them changed equals
    # the nominal one exactly, states and energy ledger.
    changed = dataclasses.replace(NOMINAL, air_content_low_atm=0.1, air_release_pressure_pa=1e5,
                                  air_dissolution_pressure_pa=20e5, air_release_time_constant_s=0.01,
                                  air_absorption_time_constant_s=0.02, vapour_pressure_pa=4e4)
    runs = []
    for params in (NOMINAL, changed):
        plant = pl.SvdpPlant(params)
        plant.reset(position_m=0.65)
        states = []
        for row in recorded_inputs():
            plant.step(*row)
            states.append(plant.state.copy())
        runs.append((np.array(states), plant.energy_j.copy()))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])


def test_option_off_has_constant_free_air_and_the_thesis_bulk_modulus():
    x = pl.rest_state(0.3)
    x[md.X_EP] = 0.03  # a free-air state that is not 0 is ignored off
    dx = pl.rhs(0.0, x, np.array([100.0, 0.2, 0.0]))
    alg = pl.algebraic(x, np.array([100.0, 0.2, 0.0]))
    assert all(dx[k] == 0.0 for k in AIR)
    p = NOMINAL
    assert alg["bulk_modulus_piston_pa"] == c.bulk_modulus(x[md.X_PP], p.oil_bulk_modulus_pa, p.air_content_atm,
                                                           p.adiabatic_constant, p.atmospheric_pressure_pa,
                                                           p.bulk_modulus_pressure_floor_pa)


def test_air_release_is_accepted_only_as_0_or_1():
    for value in (0.5, 2.0):
        with pytest.raises(ValueError, match="air_release"):
            dataclasses.replace(NOMINAL, air_release=value)
    with pytest.raises(ValueError, match="air_release_pressure_pa"):
        dataclasses.replace(ON, air_release_pressure_pa=12e5, air_dissolution_pressure_pa=10e5)


def test_equilibrium_free_air_falls_from_the_low_to_the_high_content_with_pressure():
    p = ON
    args = (p.air_content_atm, p.air_content_low_atm, p.air_release_pressure_pa, p.air_dissolution_pressure_pa)
    assert c.equilibrium_free_air(0.0, *args) == p.air_content_low_atm
    assert c.equilibrium_free_air(p.air_release_pressure_pa, *args) == p.air_content_low_atm
    assert c.equilibrium_free_air(p.air_dissolution_pressure_pa, *args) == p.air_content_atm
    assert c.equilibrium_free_air(100e5, *args) == p.air_content_atm
    grid = np.linspace(0.0, 20e5, 201)
    values = np.array([c.equilibrium_free_air(q, *args) for q in grid])
    assert np.all(np.diff(values) <= 0.0) and values[0] > values[-1]


@pytest.mark.parametrize("pressure_bar, toward, tau", [(2.5, "low", "release"), (30.0, "high", "absorption")])
def test_free_air_relaxes_with_its_own_time_constant(pressure_bar, toward, tau):
    # At a held pressure d(eps)/dt = (eps_eq(p) - eps) / tau, tau the release time constant
    # while air comes out of solution and the (longer) absorption one while it dissolves.
    x = pl.rest_state(0.3, ON)
    x[md.X_PP] = pressure_bar * BAR
    x[md.X_EP] = 0.01
    dx = pl.rhs(0.0, x, np.zeros(3), ON)
    target = ON.air_content_low_atm if toward == "low" else ON.air_content_atm
    time_constant = ON.air_release_time_constant_s if tau == "release" else ON.air_absorption_time_constant_s
    assert dx[md.X_EP] == pytest.approx((target - 0.01) / time_constant, rel=1e-12)
    assert ON.air_release_time_constant_s < ON.air_absorption_time_constant_s


def test_released_air_raises_the_pressure_of_a_closed_volume():
    # Air coming out of solution takes volume: in the closed piston chamber at rest (no flow in
    # or out) the pressure rises at beta / V times the released volume flow, V d(eps_A)/d(eps)
    # d(eps)/dt, and falls while air dissolves.
    x = pl.rest_state(0.3, ON)
    u = np.zeros(3)
    equilibrium = c.equilibrium_free_air(x[md.X_PP], ON.air_content_atm, ON.air_content_low_atm,
                                         ON.air_release_pressure_pa, ON.air_dissolution_pressure_pa)
    assert 0.006 < equilibrium < 0.03
    for free_air, sign in ((0.005, 1.0), (0.03, -1.0)):  # below / above that equilibrium
        x[md.X_EP] = free_air
        alg = pl.algebraic(x, u, ON)
        rate = (equilibrium - free_air) / (ON.air_release_time_constant_s if sign > 0
                                           else ON.air_absorption_time_constant_s)
        _, slope = c.free_air_ratio(x[md.X_PP], free_air, ON.adiabatic_constant, ON.atmospheric_pressure_pa,
                                    ON.bulk_modulus_pressure_floor_pa)
        volume = md.chamber_volumes(x[md.X_POS], md.compile_model(ON).vector)[0]
        assert alg["air_release_flow_piston_m3_s"] == pytest.approx(volume * slope * rate, rel=1e-12)
        assert np.sign(alg["air_release_flow_piston_m3_s"]) == sign
        dx = pl.rhs(0.0, x, u, ON)
        assert alg["pump_flow_piston_m3_s"] == 0.0 and alg["valve_flow_piston_m3_s"] == 0.0
        expected = alg["bulk_modulus_piston_pa"] / volume * (alg["air_release_flow_piston_m3_s"]
                                                             - alg["leakage_flow_piston_m3_s"])
        assert dx[md.X_PP] == pytest.approx(expected, rel=1e-9)
        assert np.sign(dx[md.X_PP] + alg["bulk_modulus_piston_pa"] / volume * alg["leakage_flow_piston_m3_s"]) == sign


def test_rest_state_starts_the_free_air_at_its_equilibrium():
    x = pl.rest_state(0.1, ON)
    dx = pl.rhs(0.0, x, np.zeros(3), ON)
    assert all(x[k] > 0.0 and dx[k] == 0.0 for k in AIR)


def test_cavitation_floor_holds_the_absolute_pressure_above_the_vapour_pressure():
    p = ON
    vapour_gauge = p.vapour_pressure_pa - p.atmospheric_pressure_pa
    assert c.cavitation_factor(vapour_gauge + 1e5, -1e-4, p.atmospheric_pressure_pa, p.vapour_pressure_pa) == 1.0
    assert c.cavitation_factor(vapour_gauge, -1e-4, p.atmospheric_pressure_pa, p.vapour_pressure_pa) == \
        c.CAVITATION_FLOOR_FACTOR
    assert c.cavitation_factor(vapour_gauge, 1e-4, p.atmospheric_pressure_pa, p.vapour_pressure_pa) == 1.0
    # Pump-side volumes starved by check valves that barely open (k_CV at its lower bound): at
    # +-3000 rpm the pump empties V_pP (V_rP) faster than they feed it. Measured: without the
    # option the pressure falls to -22.1 (-11.3) bar gauge, far below vacuum; with it it stops
    # at -0.980 bar, the 2 kPa absolute floor.
    # (the run without it takes a minute, so only the option's run is repeated here)
    params = dataclasses.replace(ON, check_valve_gain=1e-8)
    for sign, volume in ((1.0, md.X_PPP), (-1.0, md.X_PRP)):
        u = np.tile([sign * 3000 * RPM, 0.0, 0.0], (300, 1))
        states = pl.simulate(pl.rest_state(0.4, params), u, params)
        assert np.all(np.isfinite(states))
        lowest = states[:, volume].min() + p.atmospheric_pressure_pa  # absolute
        assert 0.99 * p.vapour_pressure_pa < lowest < p.vapour_pressure_pa + 0.1 * c.CAVITATION_BAND_PA


def ledger_residuals(plant: pl.SvdpPlant) -> tuple[float, float, float]:
    e = dict(zip(pl.ENERGY_NAMES, plant.energy_j.tolist()))
    hydraulic_sinks = ("valve_throttled_energy_j", "relief_throttled_energy_j", "spring_check_valve_energy_j",
                       "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j", "tank_return_energy_j",
                       "compression_energy_j", "piston_work_j")
    mechanical_sinks = ("friction_energy_j", "end_stop_energy_j", "potential_energy_j", "kinetic_energy_j")
    hydraulic = e["pump_hydraulic_energy_j"] - sum(e[k] for k in hydraulic_sinks)
    mechanical = e["piston_work_j"] - sum(e[k] for k in mechanical_sinks)
    gross = abs(e["piston_work_j"]) + sum(abs(e[k]) for k in mechanical_sinks)
    return hydraulic / e["pump_hydraulic_energy_j"], mechanical / gross, e["pump_hydraulic_energy_j"]


@pytest.mark.parametrize("start_m, period_ms, valve, seed",
                         [(0.1, 5, True, 0), (0.65, 20, False, 1), (0.375, 1, True, 2)])
def test_ledger_closes_with_the_option_on(start_m, period_ms, valve, seed):
    # The released air's volume flow against the pressure is part of the compression power
    # (model.quadrature_into), so the hydraulic ledger closes to rounding as with the option
    # off (bound 1e-9 of the pump energy, tests/test_energy.py), the mechanical one to 0.1 %.
    segments = analysis.bang_bang_segments(period_ms, valve, seed, ON.servo_speed_limit_rad_s, 2.0)
    plant = pl.SvdpPlant(ON)
    plant.reset(position_m=start_m)
    for row in analysis.segment_inputs(segments):
        assert plant.advance_period(*row)
    hydraulic, mechanical, pump = ledger_residuals(plant)
    assert pump > 50.0
    assert abs(hydraulic) < 1e-9, hydraulic
    assert abs(mechanical) < 1e-3, mechanical
    moved = [abs(plant.state[k] - pl.rest_state(start_m, ON)[k]) for k in AIR]
    assert max(moved) > 1e-4  # the free air really changed


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.mark.slow
@pytest.mark.parametrize("case", ["b4_2250rpm", "switching_5ms_valve"])
def test_option_on_matches_the_radau_reference(case):
    # The bounds of tests/test_plant.py (B.4 step test: 0.01 % of the peak velocity, 0.01 bar)
    # and tests/test_switching.py (bang-bang: 1 %, 0.2 bar chambers, 0.3 bar pump side), and
    # the free air to 1e-5.
    model = pl.compile_model(ON)
    if case == "b4_2250rpm":
        w = 2250 * RPM
        segments = [(0.5, [0.0, 0.0, 0.0]), (2.0, [-w, 0.0, 0.0]), (2.0, [w, 0.0, 0.0])]
        x0, bounds = pl.rest_state(0.75, model), (1e-4, 0.01, 0.01)
    else:
        segments = analysis.bang_bang_segments(5, True, 0, ON.servo_speed_limit_rad_s, 1.0)
        x0, bounds = pl.rest_state(0.375, model), (0.01, 0.2, 0.3)
    fast = pl.simulate(x0, analysis.segment_inputs(segments), model)
    _, ref = analysis.reference_open_loop(x0, segments, model)
    assert np.all(np.isfinite(fast))
    peak = np.max(np.abs(ref[:, pl.X_VEL]))
    assert rms(fast[:, pl.X_VEL] - ref[:, pl.X_VEL]) / peak < bounds[0]
    for index, bound in ((md.X_PP, bounds[1]), (md.X_PR, bounds[1]), (md.X_PPP, bounds[2]), (md.X_PRP, bounds[2])):
        assert rms(fast[:, index] - ref[:, index]) / BAR < bound, pl.STATE_NAMES[index]
    for index in AIR:
        assert np.max(np.abs(fast[:, index] - ref[:, index])) < 1e-5, pl.STATE_NAMES[index]


@pytest.mark.parametrize("period_ms, seed", [(7, 3), (2, 0), (13, 1)])
def test_option_on_untuned_switching_from_100_mm_stays_within_bounds(period_ms, seed):
    # The sweep of benchmarks/switching_accuracy.py from 100 mm, valve shut, against the fast
    # integrator at a fiftieth of its bounds (within 0.003 bar of Radau). (7 ms, seed 3) is
    # the sweep's worst run with the option: 0.212 bar in p_p against Radau at the plant's
    # bounds, 0.096 bar at 0.7 of them (integrator.AIR_RELEASE_TOLERANCE_SCALE). Bounds:
    # appendix B.4's 1 % and 0.2 bar, 0.3 bar on the pump side.
    model = pl.compile_model(ON)
    segments = analysis.bang_bang_segments(period_ms, False, seed, ON.servo_speed_limit_rad_s, 1.0)
    x0 = pl.rest_state(0.1, model)
    inputs = analysis.segment_inputs(segments)
    fast = pl.simulate(x0, inputs, model)
    tight = pl.simulate(x0, inputs, model, tolerance_scale=0.02)
    peak = np.max(np.abs(tight[:, pl.X_VEL]))
    assert rms(fast[:, pl.X_VEL] - tight[:, pl.X_VEL]) / peak < 0.01
    for index, bound in ((md.X_PP, 0.2), (md.X_PR, 0.2), (md.X_PPP, 0.3), (md.X_PRP, 0.3)):
        assert rms(fast[:, index] - tight[:, index]) / BAR < bound, pl.STATE_NAMES[index]
