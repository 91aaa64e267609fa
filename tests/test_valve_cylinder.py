"""The valve-cylinder reference plant, its env ids and its baseline (issue 21; docs/energy.md)."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import svdp_gym  # noqa: F401 (registers the ids)
from svdp_gym.constants import VALVE_CYLINDER_ENV_IDS
from svdp_gym.plant.integrator import ENERGY_NAMES
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.valve_cylinder import (
    Y_PA, Y_PB, Y_POS, Y_PS, Y_VEL, ValveCylinderParameters, ValveCylinderPlant, reference_solution, rest_state,
    simulate,
)
from svdp_gym.protocol import get_suite
from svdp_gym.protocol.rollout import evaluate

E = {name: i for i, name in enumerate(ENERGY_NAMES)}
CP = ValveCylinderParameters(supply_mode="constant_pressure")
HYDRAULIC = ("valve_throttled_energy_j", "relief_throttled_energy_j", "spring_check_valve_energy_j",
             "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j", "tank_return_energy_j",
             "compression_energy_j", "piston_work_j")
MECHANICAL = ("friction_energy_j", "end_stop_energy_j", "potential_energy_j", "kinetic_energy_j")


def _commands() -> np.ndarray:
    """Out, hold, in, into the end stop: every land, the reliefs' and the checks' regimes."""
    return np.r_[np.zeros(20), np.full(400, 0.6), np.zeros(100), np.full(500, -0.8), np.linspace(-0.2, 0.3, 200)]


@pytest.mark.parametrize("supply", [ValveCylinderParameters(), CP], ids=["load_sensing", "constant_pressure"])
def test_ledger_closes(supply):
    x0 = rest_state(0.2, supply=supply)
    _, ledger = simulate(x0, _commands(), supply=supply)
    e = ledger[-1]
    pump = e[E["pump_hydraulic_energy_j"]]
    hydraulic = sum(e[E[k]] for k in HYDRAULIC)
    mechanical = sum(e[E[k]] for k in MECHANICAL)
    assert pump > 100.0 and e[E["valve_throttled_energy_j"]] > 10.0
    assert abs(pump - hydraulic) <= 1e-3 * abs(pump)
    assert abs(e[E["piston_work_j"]] - mechanical) <= 1e-3 * abs(pump)


def test_stored_energies_match_the_states():
    """The quadratures of the potential and compression energies against the states they come from."""
    params = SvdpParameters()
    x0 = rest_state(0.3)
    states, ledger = simulate(x0, np.r_[np.full(300, 0.5), np.zeros(300)])
    from svdp_gym.plant.model import compile_model
    tables = compile_model(params).tables
    gravity = lambda x: float(np.interp(x, tables.position_grid_m, tables.gravity_force_n))  # noqa: E731
    grid = np.linspace(x0[Y_POS], states[-1, Y_POS], 2001)
    potential = np.trapezoid([gravity(x) for x in grid], grid)
    assert ledger[-1, E["potential_energy_j"]] == pytest.approx(potential, rel=1e-3, abs=0.05)
    # int M_eq(x) v dv along the recorded states (eq. 2.1 as printed: not 1/2 M v^2 for a varying M_eq)
    mass = np.interp(states[:, Y_POS], tables.position_grid_m, tables.equivalent_mass_kg)
    mv = np.r_[0.0, mass * states[:, Y_VEL]]
    v = np.r_[0.0, states[:, Y_VEL]]
    kinetic = float(np.sum(0.5 * (mv[1:] + mv[:-1]) * np.diff(v)))
    peak = float(np.max(0.5 * mass * states[:, Y_VEL] ** 2))
    assert peak > 1.0
    assert ledger[-1, E["kinetic_energy_j"]] == pytest.approx(kinetic, abs=0.02 * peak)


@pytest.mark.slow
def test_radau_cross_check():
    x0 = rest_state(0.2)
    commands = np.r_[np.zeros(5), np.full(150, 0.5), np.full(150, -0.5)]
    states, ledger = simulate(x0, commands)
    ref_states, ref_ledger = reference_solution(x0, commands)
    assert np.max(np.abs(states[:, Y_POS] - ref_states[:, Y_POS])) < 5e-5
    assert np.max(np.abs(states[:, Y_VEL] - ref_states[:, Y_VEL])) < 2e-3
    for i in (Y_PA, Y_PB, Y_PS):
        assert np.max(np.abs(states[:, i] - ref_states[:, i])) < 0.5e5
    pump = E["pump_hydraulic_energy_j"]
    assert ledger[-1, pump] == pytest.approx(ref_ledger[-1, pump], rel=5e-3)
    valve = E["valve_throttled_energy_j"]
    assert ledger[-1, valve] == pytest.approx(ref_ledger[-1, valve], rel=5e-3)


def test_steady_extension_load_sensing_hand_calculation():
    """Constant spool y: the meter-in land drops the LS margin less the regulator's droop
    and both lands of the 2:1 spool drop the same, so v = K_A y sqrt(dp) / A_p."""
    supply = ValveCylinderParameters()
    params = SvdpParameters()
    spool = 0.3
    states, _ = simulate(rest_state(0.2), np.full(800, spool))
    x = states[-1]
    drop = x[Y_PS] - x[Y_PA]
    leak = supply.valve_land_leakage_m3_s_pa * (drop - x[Y_PA]) - params.leakage_piston_m3_s_pa * x[Y_PA]
    flow = supply.land_gain * spool * math.sqrt(drop) + leak
    assert x[Y_VEL] == pytest.approx(flow / params.piston_area_m2, rel=3e-3)
    assert x[Y_PB] == pytest.approx(drop, rel=0.03)  # B-T at half the opening, half the flow
    # the compensator's set point p_A + margin, less the band times the displacement it needs
    displacement = params.piston_area_m2 * x[Y_VEL] / supply.pump_max_flow_m3_s
    expected_supply = x[Y_PA] + supply.load_sensing_margin_pa - supply.pump_regulator_band_pa * displacement
    assert x[Y_PS] == pytest.approx(expected_supply, abs=0.3e5)


def test_steady_retraction_constant_pressure_hand_calculation():
    """Constant pressure: p_s at the cut-off less the droop; the meter-out (A-T) and meter-in
    (P-B) lands pass their chamber's flow by the orifice law."""
    params = SvdpParameters()
    spool = -0.1
    states, _ = simulate(rest_state(0.6, supply=CP), np.full(600, spool), supply=CP)
    x = states[-1]
    leak = CP.valve_land_leakage_m3_s_pa * (x[Y_PS] - 2.0 * x[Y_PA]) - params.leakage_piston_m3_s_pa * x[Y_PA]
    flow = -params.piston_area_m2 * x[Y_VEL] + leak  # what the A-T land passes
    # within 1 %: the operating point drifts with F_g(x), so the chambers still compress a little
    assert flow == pytest.approx(CP.land_gain * abs(spool) * math.sqrt(x[Y_PA]), rel=1e-2)
    displacement = params.rod_area_m2 * -x[Y_VEL] / CP.pump_max_flow_m3_s
    assert x[Y_PS] == pytest.approx(CP.pump_cutoff_pressure_pa - CP.pump_regulator_band_pa * displacement, abs=0.3e5)
    # the meter-in land P-B, at half the A-side gain, passes A_r |v| and the rod chamber's leakage
    flow_b = (-params.rod_area_m2 * x[Y_VEL] + CP.valve_land_leakage_m3_s_pa * (2.0 * x[Y_PB] - x[Y_PS])
              + params.leakage_rod_m3_s_pa * x[Y_PB])
    assert x[Y_PS] - x[Y_PB] == pytest.approx((flow_b / (0.5 * CP.land_gain * abs(spool))) ** 2, rel=0.03)


@pytest.mark.parametrize("field, value", [("valve_rated_flow_m3_s", 75.0), ("pump_speed_rad_s", -1.0),
                                          ("load_sensing_margin_pa", 20.0), ("valve_damping", float("nan"))])
def test_bad_parameters_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ValveCylinderParameters(**{field: value})


def test_bad_arguments_refused():
    with pytest.raises(ValueError, match="supply_mode"):
        ValveCylinderParameters(supply_mode="open_centre")
    with pytest.raises(ValueError, match="supply_relief_pa"):
        ValveCylinderParameters(supply_relief_pa=140e5)
    with pytest.raises(TypeError, match="pump_time_constant_s"):
        ValveCylinderParameters(pump_time_constant_s="fast")
    with pytest.raises(TypeError, match="supply"):
        ValveCylinderPlant(supply="load sensing")
    with pytest.raises(ValueError, match="mass_derivative_term"):
        ValveCylinderPlant(SvdpParameters(mass_derivative_term=1.0))
    with pytest.raises(ValueError, match="position_m"):
        rest_state(2.0)
    with pytest.raises(ValueError, match="unknown"):
        gym.make("svdp_gym/ValveCylinder-Positive-v0", supply={"pump_size": 1.0})


@pytest.mark.parametrize("env_id", sorted(VALVE_CYLINDER_ENV_IDS))
def test_env_checkers(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id).unwrapped, warn=True)


def test_env_same_task_as_svdp():
    vc = gym.make("svdp_gym/ValveCylinder-Full-v0")
    svdp = gym.make("svdp_gym/SvDP-Full-v0")
    assert vc.observation_space == svdp.observation_space and vc.action_space == svdp.action_space
    obs, info = vc.reset(seed=0)
    _, svdp_info = svdp.reset(seed=0)
    assert set(info) == set(svdp_info)
    for _ in range(50):
        obs, reward, terminated, truncated, info = vc.step(np.array([0.4, -1.0], dtype=np.float32))
    assert obs[4] == pytest.approx(info["valve_spool"]) and info["valve_spool"] == pytest.approx(0.4, abs=0.05)
    assert info["servo_speed_rpm"] == 0.0 and info["piston_velocity_m_s"] > 0.01
    assert set(info) >= set(svdp_info)


def test_episode_metrics_carry_the_ledger():
    result = evaluate(baselines.make("valve_cylinder", "positive"), "svdp_gym/ValveCylinder-Positive-v0")
    m = result.episodes[0].metrics
    assert m["hydraulic_energy_j"] > m["piston_work_j"] > 0.0
    assert m["valve_throttled_energy_j"] > 0.0
    closes = sum(m[k] for k in HYDRAULIC)
    assert m["hydraulic_energy_j"] == pytest.approx(closes, rel=1e-3)


def test_supply_mode_changes_energy_not_tracking():
    """Constant pressure throttles the difference to the cut-off in the lands."""
    out = {}
    for mode in ("load_sensing", "constant_pressure"):
        supply = {"supply_mode": mode}
        result = evaluate(baselines.make("valve_cylinder", "positive", supply=supply),
                          "svdp_gym/ValveCylinder-Positive-v0", {"supply": supply})
        out[mode] = result.episodes[0].metrics
    assert out["constant_pressure"]["valve_throttled_energy_j"] > 3 * out["load_sensing"]["valve_throttled_energy_j"]
    assert out["constant_pressure"]["rms_velocity_error_mm_s"] < 10.0


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["positive", "negative", "full"])
def test_baseline_tracks_as_well_as_conservative(direction):
    """On the validation suite's nominal cases of the direction (where it was tuned)."""
    for case in get_suite("validation").cases:
        if case.condition != "nominal" or not case.name.startswith(direction):
            continue
        svdp = evaluate(baselines.make("conservative", direction), case.env_id, case.env_kwargs)
        vc = evaluate(baselines.make("valve_cylinder", direction),
                      case.env_id.replace("SvDP-", "ValveCylinder-"), case.env_kwargs)
        vc_error = vc.episodes[0].metrics["rms_velocity_error_mm_s"]
        assert not vc.episodes[0].terminated
        assert vc_error <= svdp.episodes[0].metrics["rms_velocity_error_mm_s"], case.name


def test_pump_shaft_power_by_hand():
    """Wilson's losses of the swash-plate pump (efficiency.py): slip, friction, drag by hand."""
    from svdp_gym.plant.valve_cylinder import Y_EPS
    from svdp_gym.plant.valve_cylinder.efficiency import AXIAL_PISTON_PUMP, PumpLosses, shaft_power_w
    supply = ValveCylinderParameters()
    x = np.zeros((2, 8))
    x[:, Y_PS] = 150e5
    x[0, Y_EPS], x[1, Y_EPS] = 1.0 - AXIAL_PISTON_PUMP.slip_at_rated, 0.0  # full stroke; none (standby flow 0)
    power = shaft_power_w(x, supply, 0.0)
    q_max = supply.pump_max_flow_m3_s
    d_rad = supply.pump_displacement_m3_rev / (2 * math.pi)
    drag = d_rad * AXIAL_PISTON_PUMP.drag_pressure_pa * supply.pump_speed_rad_s
    # full stroke at the rated 150 bar: eta_v = 0.97, the friction on the full displacement
    assert power["volumetric"][0] == pytest.approx(0.03 * q_max * 150e5, rel=1e-12)
    assert power["hydraulic"][0] / (power["hydraulic"][0] + power["volumetric"][0]) == pytest.approx(0.97)
    assert power["friction"][0] == pytest.approx(AXIAL_PISTON_PUMP.friction_coefficient * q_max * 150e5, rel=1e-12)
    eta_hm = d_rad * 150e5 / (d_rad * 150e5 * (1 + AXIAL_PISTON_PUMP.friction_coefficient) + drag / supply.pump_speed_rad_s)
    assert (power["hydraulic"][0] + power["volumetric"][0]) / power["shaft"][0] == pytest.approx(eta_hm, rel=1e-12)
    # no delivery: the shaft still pays the slip the swash plate displaces, its friction and the drag
    assert power["shaft"][1] == pytest.approx(0.03 * q_max * 150e5 * (1 + AXIAL_PISTON_PUMP.friction_coefficient)
                                              + drag, rel=1e-12)
    with pytest.raises(ValueError, match="friction_coefficient"):
        PumpLosses(friction_coefficient=-0.1)
    with pytest.raises(ValueError, match="states"):
        shaft_power_w(np.zeros(8), supply, 0.0)
