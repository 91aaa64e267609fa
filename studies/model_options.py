"""What the model options beyond the thesis change: the figures of docs/model.md, "Model options".

``mass_derivative_term`` (energy-consistent piston equation) and ``motoring_leakage`` (pump
leakage with the pressure gradient when motoring), each at 1 against the thesis model (both 0):

1. Table 5.1's operating points and the valve-shut equilibria at 750 mm (section 3.2).
2. The figure 3.7 / 3.8 runs (lowest chamber pressure) and the pressure level of appendix B.4's
   case 1 (negative phase).
3. The largest motoring_leakage for which a valve opening still holds p_p at 25 bar.
4. The conservative and high-performance baselines on the quintic and ramp trajectory of each
   direction, and the energy eq. (2.1) as printed adds over each run (integral of 1/2 M_eq' v^3).

    python -m studies.model_options                  # everything (about 1.5 minutes)
    python -m studies.model_options --skip-baselines
"""
from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

import baselines
from svdp_gym.plant import analysis as an
from svdp_gym.plant import model as md
from svdp_gym import plant as pl
from svdp_gym.constants import CONTROL_PERIOD_S, ENV_IDS
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.protocol.rollout import evaluate
from svdp_gym.plant.tables import interp1

RPM = 2.0 * math.pi / 60.0
VARIANTS = {"thesis": {}, "mass_derivative_term=1": {"mass_derivative_term": 1.0},
            "motoring_leakage=1": {"motoring_leakage": 1.0}}
ENV_OF_DIRECTION = {direction: env_id for env_id, direction in ENV_IDS.items()}


def model_of(options: dict) -> md.PlantModel:
    return md.compile_model(dataclasses.replace(NOMINAL, **options))


def steady_states() -> None:
    print("1. steady states (bar): table 5.1 and the valve-shut equilibria at 750 mm")
    for name, options in VARIANTS.items():
        m = model_of(options)
        print(f"   {name}")
        residuals = []
        for x in (0.100, 0.375, 0.650):
            try:
                op = an.pressure_controlled_steady_state(x, -2500 * RPM, 25e5, model=m)
                minus = f"-2500 rpm, 25 bar: p_r {op.p_rod_bar:7.3f}, valve {100 * op.spool_piston:5.2f} %"
            except ValueError:
                op = an.steady_state(x, -2500 * RPM, model=m)
                minus = f"-2500 rpm: 25 bar out of reach, closed {op.p_piston_bar:6.3f} / {op.p_rod_bar:6.3f}"
            gravity = interp1(m.tables.position_grid_m, m.tables.gravity_force_n, x)
            hold = an.steady_state_at_velocity(x, math.copysign(1e-4, gravity), model=m)
            plus = an.steady_state(x, 2500 * RPM, model=m)
            residuals += [op.residual, hold.residual, plus.residual]
            print(f"     {1e3 * x:3.0f} mm  {minus} | holding {hold.p_piston_bar:6.3f} / {hold.p_rod_bar:6.3f} "
                  f"| +2500 rpm {plus.p_piston_bar:6.4f} / {plus.p_rod_bar:6.4f}, "
                  f"{1e3 * plus.piston_velocity_m_s:6.2f} mm/s")
        for rpm in (-250, -1000, -3000):
            op = an.steady_state(0.750, rpm * RPM, model=m)
            print(f"     750 mm, {rpm:5d} rpm, valve shut: p_p {op.p_piston_bar:7.3f}, p_r {op.p_rod_bar:7.3f}, "
                  f"v {1e3 * op.piston_velocity_m_s:7.2f} mm/s")
        print(f"     largest scaled derivative at the table 5.1 points: {min(residuals):.1e} to "
              f"{max(residuals):.1e} 1/s")


def moving_start(position_m: float, speed_rpm: float, m: md.PlantModel) -> tuple[np.ndarray, float]:
    """Figure 3.7 / 3.8: rest pressures, servo at speed, x_dot = Q_pP / A_p."""
    x0 = pl.rest_state(position_m, m)
    w = speed_rpm * RPM
    x0[pl.X_W] = w
    x0[pl.X_VEL] = pl.algebraic(x0, [w, 0.0, 0.0], m)["pump_flow_piston_m3_s"] / m.params.piston_area_m2
    return x0, w


def figure_3_7_3_8() -> None:
    print("2. figure 3.7 (from 0 mm) / 3.8 (from 750 mm) runs: lowest chamber pressure, start -> end (bar)")
    runs = ((0.0, 250, 6.0), (0.0, 1000, 4.0), (0.0, 3000, 2.8), (0.75, -250, 3.0), (0.75, -1000, 3.0),
            (0.75, -3000, 2.6))
    for name, options in VARIANTS.items():
        m = model_of(options)
        cells = []
        for start, rpm, duration in runs:
            x0, w = moving_start(start, rpm, m)
            states = pl.simulate(x0, np.tile([w, 0.0, 0.0], (int(duration * 1000), 1)), m)
            lowest = np.minimum(states[:, pl.X_PP], states[:, pl.X_PR]) / 1e5
            cells.append(f"{rpm:+d} rpm {lowest[0]:.2f} -> {lowest[-1]:.2f}")
        print(f"   {name:24s} " + ", ".join(cells))
    print("   appendix B.4 case 1 (750 mm, -2250 rpm for 2 s after 0.5 s at rest): mean of both chamber pressures")
    inputs = np.concatenate([np.zeros((500, 3)), np.tile([-2250 * RPM, 0.0, 0.0], (2000, 1))])
    for name, options in VARIANTS.items():
        m = model_of(options)
        states = pl.simulate(pl.rest_state(0.750, m), inputs, m)
        print(f"   {name:24s} {np.mean(states[500:, pl.X_PP:pl.X_PR + 1]) / 1e5:6.2f} bar")


def reachable_motoring_leakage() -> None:
    print("3. largest motoring_leakage at which a valve opening holds p_p at 25 bar")
    for x, rpm in ((0.100, -2500), (0.650, -2500), (0.750, -250), (0.750, -3000)):
        def holds(weight):
            try:
                an.pressure_controlled_steady_state(x, rpm * RPM, 25e5, model=model_of({"motoring_leakage": weight}))
                return True
            except ValueError:
                return False

        low, high = 0.0, 1.0
        for _ in range(12):
            low, high = ((low + high) / 2, high) if holds((low + high) / 2) else (low, (low + high) / 2)
        print(f"   {1e3 * x:3.0f} mm, {rpm:5d} rpm: {low:.3f}")


def omitted_energy_j(trace: dict[str, np.ndarray], m: md.PlantModel) -> float:
    """Integral of 1/2 M_eq'(x) v^3 over a run: the energy eq. (2.1) adds to the mechanics."""
    grid, mass = m.tables.position_grid_m, m.tables.equivalent_mass_kg
    x, v = trace["piston_position_m"], trace["piston_velocity_m_s"]
    cell = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 2)
    slope = np.where((x > grid[0]) & (x < grid[-1]), (mass[cell + 1] - mass[cell]) / np.diff(grid)[cell], 0.0)
    return float(np.sum(0.5 * m.params.equivalent_mass_scale * slope * v ** 3) * CONTROL_PERIOD_S)


def baseline_runs() -> None:
    print("4. baselines: rms velocity error (mm/s) [negative direction: rms p_p error to 25 bar (bar)]; "
          "energy eq. (2.1) adds per run")
    for family in ("conservative", "high_performance"):
        for direction in ("positive", "negative"):
            for trajectory in ("quintic", "ramp"):
                cells = []
                for name, options in VARIANTS.items():
                    params = dataclasses.replace(NOMINAL, **options)
                    result = evaluate(baselines.make(family, direction), ENV_OF_DIRECTION[direction],
                                      {"trajectory": trajectory, "params": params}, record_first=True)
                    episode = result.episodes[0]
                    cell = f"{name} {episode.metrics['rms_velocity_error_mm_s']:6.2f}"
                    if direction == "negative":
                        cell += f" [{episode.metrics['rms_p_piston_error_to_25bar_bar']:5.2f}]"
                    if not options:
                        cell += f" ({omitted_energy_j(episode.trace, md.compile_model(params)):+.2f} J)"
                    cells.append(cell)
                print(f"   {family:16s} {direction:8s} {trajectory:7s} " + " | ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m studies.model_options", description=__doc__.splitlines()[0])
    parser.add_argument("--skip-baselines", action="store_true", help="leave out the baseline runs (part 4)")
    args = parser.parse_args()
    steady_states()
    figure_3_7_3_8()
    reachable_motoring_leakage()
    if not args.skip_baselines:
        baseline_runs()


if __name__ == "__main__":
    main()
