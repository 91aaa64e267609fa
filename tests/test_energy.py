"""The energy ledger of the plant (svdp_gym.plant.integrator.ENERGY_NAMES) and its report in the env.

The pumps' hydraulic energy goes into the valves, the relief, spring, plain and suction check
valves, the leakage, the tank (at p_T), the fluid's compression and the piston; the piston's
work into friction, the end stops, the load's potential and the mass's kinetic energy. The
power terms are integrated by the integrator along its steps, the stored terms summed over the
state changes the steps produce, so the ledger closes only as far as the integration is right.
"""
from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import svdp_gym
from svdp_gym import plant as pl
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.task.observation import INDEX, SCALES
from svdp_gym.plant.parameters import SvdpParameters

P = SvdpParameters()
RPM = 2.0 * math.pi / 60.0
W_MAX = P.servo_speed_limit_rad_s
HYDRAULIC_SINKS = ("valve_throttled_energy_j", "relief_throttled_energy_j", "spring_check_valve_energy_j",
                   "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j", "tank_return_energy_j",
                   "compression_energy_j", "piston_work_j")
MECHANICAL_SINKS = ("friction_energy_j", "end_stop_energy_j", "potential_energy_j", "kinetic_energy_j")
LOSSES = ("valve_throttled_energy_j", "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j",
          "friction_energy_j")
"""Terms that can only dissipate (the lagged spring check-valve flow can run against its
pressure drop, the relief valves have nothing to dissipate in most runs; see
svdp_gym.plant.model.POWER_NAMES)."""


def test_names_cover_the_ledger():
    assert set(pl.ENERGY_NAMES) == {"pump_hydraulic_energy_j", *HYDRAULIC_SINKS, *MECHANICAL_SINKS}
    # The env's throttled power reads entries 1 and 2.
    assert pl.ENERGY_NAMES[:3] == ("pump_hydraulic_energy_j", "valve_throttled_energy_j", "relief_throttled_energy_j")
    assert len(pl.POWER_NAMES) == pl.N_POWER == pl.N_ENERGY - 3


def residuals(energy: dict[str, float]) -> tuple[float, float]:
    """(pump - hydraulic sinks, piston work - mechanical sinks), J."""
    hydraulic = energy["pump_hydraulic_energy_j"] - sum(energy[k] for k in HYDRAULIC_SINKS)
    mechanical = energy["piston_work_j"] - sum(energy[k] for k in MECHANICAL_SINKS)
    return hydraulic, mechanical


def bang_bang(period_ms, valve, seed, duration_s):
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / CONTROL_PERIOD_S))
    u = np.zeros((n, 3))
    for k in range(0, n, period_ms):
        u[k:k + period_ms, 0] = rng.choice([-1.0, 1.0]) * W_MAX
        u[k:k + period_ms, 1] = rng.choice([0.0, 1.0]) if valve else 0.0
    return u


def segments_inputs(segments):
    return np.concatenate([np.tile(np.asarray(u, float), (int(round(d / CONTROL_PERIOD_S)), 1)) for d, u in segments])


RUNS = {
    # name: (start position m, inputs, parameters)
    "b4_case1": (0.75, segments_inputs([(0.5, (0, 0, 0)), (2.0, (-2250 * RPM, 0, 0)), (2.0, (2250 * RPM, 0, 0))]), P),
    "bang_bang_5ms_valve": (0.375, bang_bang(5, True, 0, 2.0), P),
    "bang_bang_1ms": (0.375, bang_bang(1, False, 1, 1.0), P),
    "top_stop_relief": (0.70, segments_inputs([(1.5, (W_MAX, 0, 0))]), P),
    "rod_valve_and_relief": (0.25, segments_inputs([(1.5, (-W_MAX, 0, 0)), (1.0, (2250 * RPM, 0.5, 0)),
                                                    (1.0, (-1500 * RPM, 0.3, 0.3))]), P),
    "tank_at_2_bar": (0.375, bang_bang(5, True, 2, 1.0), dataclasses.replace(P, tank_pressure_pa=2e5)),
    "mass_derivative_term": (0.75, segments_inputs([(0.3, (-2250 * RPM, 0, 0)), (0.05, (0, 0, 0))]),
                             dataclasses.replace(P, mass_derivative_term=1.0)),
    # what a random agent sends: new uniformly random servo and valve references every period
    "uniform_random_1ms": (0.1, np.column_stack([np.random.default_rng(3).uniform(-W_MAX, W_MAX, 2000),
                                                 np.random.default_rng(4).uniform(0.0, 1.0, 2000), np.zeros(2000)]),
                           P),
}


def run_plant(name):
    start_m, inputs, params = RUNS[name]
    plant = pl.SvdpPlant(params)
    plant.reset(position_m=start_m)
    states = [plant.state.copy()]
    for row in inputs:
        assert plant.advance_period(*row)
        states.append(plant.state.copy())
    return plant, np.array(states)


@pytest.mark.parametrize("name", list(RUNS))
def test_ledger_closes(name):
    # The compression energy is integrated by the same quadrature as the power flows, from the
    # stages where the hydraulic balance holds exactly, so that ledger closes to rounding:
    # measured |residual| / pump energy 1e-14 at most (9.8e-15, bang_bang_5ms_valve). With the
    # compression energy as trapezoids over the steps it was the integration error: up to
    # 3.9e-4 here and 1.2e-3 over env episodes with random actions. Bound 1e-9. The mechanical
    # ledger / its gross terms, still the integration error of the potential and kinetic
    # trapezoids: 1.5e-5 at most (uniform_random_1ms). Bound 0.1 %.
    plant, _ = run_plant(name)
    energy = dict(zip(pl.ENERGY_NAMES, plant.energy_j.tolist()))
    hydraulic, mechanical = residuals(energy)
    pump = energy["pump_hydraulic_energy_j"]
    assert pump > 50.0  # every run does real work
    assert abs(hydraulic) < 1e-9 * pump, (hydraulic, energy)
    gross = abs(energy["piston_work_j"]) + sum(abs(energy[k]) for k in MECHANICAL_SINKS)
    assert abs(mechanical) < 1e-3 * gross, (mechanical, energy)
    for key in LOSSES:
        assert energy[key] >= 0.0, key
    if name == "tank_at_2_bar":
        # The ledger needs the tank term there: the tank supplies the leakage, which leaves at
        # 0 gauge, so the net flow and the term are negative.
        assert energy["tank_return_energy_j"] < -1e-2 * pump
    else:
        assert energy["tank_return_energy_j"] == 0.0


@pytest.mark.parametrize("name", ["b4_case1", "bang_bang_5ms_valve", "top_stop_relief"])
def test_potential_energy_is_the_table_integral(name):
    """F_g(x) is a piecewise-linear table, so int F_g dx depends on the end positions alone;
    the ledger's trapezoids over the steps must give it, however far the load travelled."""
    plant, states = run_plant(name)
    tables = plant.model.tables
    grid, force = tables.position_grid_m, tables.gravity_force_n
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(grid))])

    def potential(x):
        k = np.clip(np.searchsorted(grid, x) - 1, 0, len(grid) - 2)
        f_x = np.interp(x, grid, force)
        return cumulative[k] + 0.5 * (force[k] + f_x) * (x - grid[k])

    expected = potential(states[-1, pl.X_POS]) - potential(states[0, pl.X_POS])
    ledger = plant.energy_j[pl.ENERGY_NAMES.index("potential_energy_j")]
    assert np.ptp(states[:, pl.X_POS]) > 0.02  # the load really travels (there and back in b4_case1)
    assert ledger == pytest.approx(expected, rel=1e-4, abs=1e-3)


def test_power_terms_match_the_flows_sampled_densely():
    """Each power term, integrated by trapezoids over the states of a 20 us-sampled run (the
    flows from ``power_into``), against the ledger of the same run: the integrator's quadrature
    and the sampled one agree to a small share of the pump energy."""
    model = pl.compile_model(P)
    u = bang_bang(5, True, 4, 0.3)
    x = pl.rest_state(0.375, model)
    energy = np.zeros(pl.N_ENERGY)
    work = pl.Workspace()
    dt = 2e-5
    per_period = int(round(CONTROL_PERIOD_S / dt))
    alg = np.empty(pl.N_ALGEBRAIC)
    power = np.empty(pl.N_POWER)
    samples = []
    for row in u:
        for _ in range(per_period):
            pl.algebraic_into(x, row, model.vector, model.arrays, alg)
            pl.power_into(x, alg, model.vector, power)
            samples.append(power.copy())
            assert pl.advance(x, row, model.vector, model.arrays, dt, 1, energy, work.arrays)
    pl.algebraic_into(x, u[-1], model.vector, model.arrays, alg)
    pl.power_into(x, alg, model.vector, power)
    samples.append(power.copy())
    sampled = np.trapezoid(np.array(samples), dx=dt, axis=0)
    pump = energy[0]
    assert pump > 10.0
    for k, name in enumerate(pl.POWER_NAMES):
        assert energy[k] == pytest.approx(sampled[k], abs=2e-3 * pump), name


def test_kinetic_energy_with_the_mass_derivative_term_is_the_state_change():
    """With ``mass_derivative_term`` = 1 the piston equation conserves 1/2 M_eq v^2 (Lagrange), so
    the ledger's kinetic energy is exactly its change, here a run that ends still moving."""
    plant, states = run_plant("mass_derivative_term")
    alg = [pl.algebraic(x, np.zeros(3), plant.model) for x in (states[0], states[-1])]
    kinetic = [0.5 * a["equivalent_mass_kg"] * x[pl.X_VEL] ** 2 for a, x in zip(alg, (states[0], states[-1]))]
    assert abs(states[-1, pl.X_VEL]) > 0.05
    ledger = plant.energy_j[pl.ENERGY_NAMES.index("kinetic_energy_j")]
    assert ledger == pytest.approx(kinetic[1] - kinetic[0], rel=1e-9)


# --- the env's episode metrics -----------------------------------------------------------------

def feed_forward_with_valve(obs: np.ndarray, valve: float) -> np.ndarray:
    """Servo feed-forward of the reference velocity (ideal pump flow A_p v) with the valve at a
    fixed action, so that the episode throttles in the valve as well."""
    v_ref = float(obs[INDEX["reference_velocity"]]) * SCALES[INDEX["reference_velocity"]]
    per_rad = P.displacement_piston_m3_rev / (2.0 * math.pi)
    servo = v_ref * P.piston_area_m2 / per_rad / W_MAX
    return np.array([np.clip(servo, -1.0, 1.0), valve], dtype=np.float32)


@pytest.mark.parametrize("env_id, valve", [(list(svdp_gym.ENV_IDS)[0], -1.0), (list(svdp_gym.ENV_IDS)[1], -0.4)])
def test_episode_metrics_report_the_whole_ledger(env_id, valve):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    plant = env.unwrapped.plant
    window_start, window_stop = env.unwrapped.trajectory.evaluation_window
    snapshots = {}
    k = 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(feed_forward_with_valve(obs, valve))
        k += 1
        if k in (window_start, window_stop - 1):
            snapshots[k] = plant.energy_j.copy()
    env.close()
    assert truncated and not terminated
    metrics = info["episode_metrics"]
    change = dict(zip(pl.ENERGY_NAMES, (snapshots[window_stop - 1] - snapshots[window_start]).tolist()))
    assert metrics["hydraulic_energy_j"] == change.pop("pump_hydraulic_energy_j")
    for name, value in change.items():
        assert metrics[name] == value, name
    energy = {"pump_hydraulic_energy_j": metrics["hydraulic_energy_j"], **{k: metrics[k] for k in change}}
    hydraulic, mechanical = residuals(energy)
    pump = energy["pump_hydraulic_energy_j"]
    assert pump > 100.0
    # Measured (feed-forward policy): residuals below 1e-7 of the pump energy (2246 J positive,
    # 2527 J negative); spring check valves 19.2 / 35.0 %, suction valves 1.0 / 0.1 %, leakage
    # 0.2 / 0.4 %, proportional valve 0 / 3.1 %, friction 52 / 87 %, potential +28 / -26 %.
    assert abs(hydraulic) < 1e-3 * pump
    assert abs(mechanical) < 1e-3 * pump
    # The terms the metrics used to leave out are a fifth to a third of the pump energy here.
    missing = metrics["spring_check_valve_energy_j"] + metrics["suction_valve_energy_j"] + metrics["leakage_energy_j"]
    assert 0.1 * pump < missing < 0.5 * pump


@pytest.mark.parametrize("env_id", list(svdp_gym.ENV_IDS))
def test_ledger_closes_under_random_actions(env_id):
    # What an untrained agent sends, the hardest inputs for the integrator. Measured over the
    # evaluation window (seed 0): hydraulic residual 6.9e-15 / 8.4e-15 / 7.9e-15 of the pump
    # energy (262.4 / 183.0 / 591.4 J; 1.2e-3 / 9.6e-4 / 1.2e-3 with the compression energy as
    # trapezoids and the bounds before), mechanical 2.7e-6 / 1.8e-6 / 3.1e-6. Bounds 1e-9 and
    # 0.1 %.
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
    env.close()
    metrics = info["episode_metrics"]
    energy = {"pump_hydraulic_energy_j": metrics["hydraulic_energy_j"], **{k: metrics[k] for k in pl.ENERGY_NAMES[1:]}}
    hydraulic, mechanical = residuals(energy)
    pump = energy["pump_hydraulic_energy_j"]
    assert pump > 100.0
    assert abs(hydraulic) < 1e-9 * pump
    assert abs(mechanical) < 1e-3 * pump
