"""Fidelity of the SvDP plant: the numbers the README quotes, printed by one command.

1. The 1 kHz integrator against scipy Radau (rtol 1e-8) on the open-loop step tests of
   appendix B.4 (velocity rms difference in % of peak, pressure rms differences in bar).
2. Table 5.1 steady states next to the thesis.
3. The linear models of chapter 5 (G_s+, G_s-) next to eq. (5.26) and (5.27).

    python -m studies.plant_fidelity          # everything (about 2 minutes)
    python -m studies.plant_fidelity --skip-reference
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from svdp_gym.plant import analysis as an
from svdp_gym import plant as pl
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.tables import interp1

RPM = 2.0 * math.pi / 60.0
STEP_TESTS = {
    "B.4 case 1: 750 mm, -/+2250 rpm, 2 s each": (0.750, 2250.0, 2.0),
    "B.4 case 2: 620 mm, -/+1000 rpm, 5.5 s each": (0.620, 1000.0, 5.5),
}
TABLE_5_1 = {  # (row, position m) -> (p_p, p_r) bar
    ("-2500 rpm, p_p held at 25 bar", 0.100): (25.0, 55.7), ("-2500 rpm, p_p held at 25 bar", 0.375): (25.0, 59.6),
    ("-2500 rpm, p_p held at 25 bar", 0.650): (25.0, 63.9),
    ("0 mm/s (holding)", 0.100): (5.1, 2.5), ("0 mm/s (holding)", 0.375): (3.2, 2.5), ("0 mm/s (holding)", 0.650): (2.5, 5.5),
    ("+2500 rpm", 0.100): (8.9, 2.5), ("+2500 rpm", 0.375): (6.9, 2.5), ("+2500 rpm", 0.650): (4.7, 2.5),
}


def step_test_accuracy(model: pl.PlantModel, substeps: int) -> None:
    print(f"1. integrator (substeps={substeps}) vs Radau rtol 1e-8")
    print(f"   {'test':46s} {'v rms diff':>11s} {'p_p rms':>9s} {'p_r rms':>9s}")
    for name, (x0, speed_rpm, duration) in STEP_TESTS.items():
        segments = [(0.5, np.zeros(3)), (duration, np.array([-speed_rpm * RPM, 0.0, 0.0])),
                    (duration, np.array([speed_rpm * RPM, 0.0, 0.0]))]
        start = pl.rest_state(x0, model)
        _, reference = an.reference_open_loop(start, segments, model)
        inputs = np.concatenate([np.tile(u, (int(round(d / CONTROL_PERIOD_S)), 1)) for d, u in segments])
        fast = pl.simulate(start, inputs, model, substeps)
        peak = np.max(np.abs(reference[:, pl.X_VEL]))
        dv = np.sqrt(np.mean((fast[:, pl.X_VEL] - reference[:, pl.X_VEL]) ** 2)) / peak * 100
        dp = [np.sqrt(np.mean((fast[:, i] - reference[:, i]) ** 2)) / 1e5 for i in (pl.X_PP, pl.X_PR)]
        print(f"   {name:46s} {dv:9.3f} %  {dp[0]:7.3f} bar {dp[1]:6.3f} bar")


def table_5_1(model: pl.PlantModel) -> None:
    print("2. table 5.1 steady states (bar): model / thesis")
    for (row, x), (p_p, p_r) in TABLE_5_1.items():
        if row.startswith("-2500"):
            op = an.pressure_controlled_steady_state(x, -2500 * RPM, 25e5, model=model)
            extra = f"valve {100 * op.spool_piston:4.1f} %"
        elif row.startswith("+2500"):
            op = an.steady_state(x, 2500 * RPM, model=model)
            extra = f"v {1e3 * op.piston_velocity_m_s:5.1f} mm/s"
        else:
            gravity = interp1(model.tables.position_grid_m, model.tables.gravity_force_n, x)
            op = an.steady_state_at_velocity(x, math.copysign(1e-4, gravity), model=model)
            extra = f"servo {op.state[pl.X_W] / RPM:5.1f} rpm"
        print(f"   {row:30s} {1e3 * x:5.0f} mm  p_p {op.p_piston_bar:6.2f} / {p_p:5.1f}"
              f"   p_r {op.p_rod_bar:6.2f} / {p_r:5.1f}   {extra}")


def linear_models(model: pl.PlantModel) -> None:
    print("3. linear models at 650 mm")
    plus = an.linearize(an.steady_state(0.650, 2500 * RPM, model=model), model).simplified()
    wn, zeta = plus.hydromechanical_mode()
    print(f"   G_s+ (+2500 rpm): wn {wn:6.2f} rad/s ({wn / 2 / math.pi:4.2f} Hz) / 50.69 (8.07 Hz), "
          f"zeta {zeta:5.3f} / 0.11, gain {1e6 * plus.dc_gain()[0, 0]:6.1f} / 707.2 um/rad")
    full_wn, _ = an.linearize(an.steady_state(0.650, 2500 * RPM, model=model), model,
                              assumptions="full").hydromechanical_mode()
    print(f"   G_s+ with every component (check valves kept): wn {full_wn:6.2f} rad/s")
    op = an.pressure_controlled_steady_state(0.650, -2500 * RPM, 25e5, model=model)
    thesis_dc = np.array([[0.75e-3, 134.4e-3], [-26.31e3, -135.27e6]])
    for reading in an.PUMP_SLOPES:
        g = an.linearize(op, model, spool_for_gain=0.35, pump_slope=reading).simplified()
        wn, zeta = g.hydromechanical_mode()
        dc = g.dc_gain()
        z12 = g.zeros(0, 1)
        z21 = g.zeros(1, 0)
        rga = an.relative_gain_array(dc)[0, 0]
        print(f"   G_s- (-2500 rpm, 35 % valve, pump slope '{reading}'): wn {wn:6.2f} / 84.2 rad/s, "
              f"zeta {zeta:5.3f} / 0.138, RGA(0) {rga:5.3f} / 1.036")
        print("      DC gains " + ", ".join(f"G{i + 1}{j + 1} {dc[i, j]:+.3g} / {thesis_dc[i, j]:+.3g}"
                                          for i in range(2) for j in range(2)))
        z11 = g.zeros(0, 0)
        z22 = g.zeros(1, 1)
        poles = np.linalg.eigvals(g.A)
        print(f"      slow zeros: G12 {z12[np.argmin(np.abs(z12))].real:+.3f} / +0.43, "
              f"G21 {z21[np.argmin(np.abs(z21 - 4.1))].real:+.3f} / +4.1, "
              f"G11 {z11[np.argmin(np.abs(z11))].real:+.3f} / -0.24; slow pole "
              f"{poles[np.argmin(np.abs(poles))].real:+.3f} / -0.23; G22 zeros s^2 + "
              f"{-np.sum(z22).real:.1f} s + {np.prod(z22).real:.0f} / s^2 + 22.3 s + 3062")


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m studies.plant_fidelity", description=__doc__.splitlines()[0])
    parser.add_argument("--substeps", type=int, default=pl.DEFAULT_SUBSTEPS)
    parser.add_argument("--skip-reference", action="store_true", help="skip the Radau comparison (~80 s)")
    args = parser.parse_args()
    model = pl.compile_model()
    if not args.skip_reference:
        step_test_accuracy(model, args.substeps)
    table_5_1(model)
    linear_models(model)


if __name__ == "__main__":
    main()
