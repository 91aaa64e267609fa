#!/usr/bin/env python
"""Build the lookup tables of the SvDP model (svdp_gym/plant/data/*.csv).

The thesis ("Development of Control Strategies for the SvDP Concept") shows the
pump efficiency maps, the PDV flow map, the spring check valve curve and the
equivalent mass only as figures (2.3-2.6, 2.9), and gives the gravity load as a
7th-order polynomial that is unusable beyond ~150 mm (eq. 2.21).  This script
rebuilds every table from documented fits that meet the numbers the thesis
does print (sections 2.2, 3.2, 5.2, 10.3, table 5.1, appendix C.1); how each
anchor is derived from the thesis is set out in docs/model.md.  Every table is
one function of ``tools/hydraulic_tables.py`` or ``tools/mechanics_tables.py``; its
docstring lists the anchors it meets; ``tools/cross_checks.py`` holds the cross-checks.

The physical constants (areas, displacements, stroke, volumes, fluid, friction,
servo speed limit, spring cracking pressure) come from
``svdp_gym.plant.parameters.SvdpParameters``; only the fit choices and the thesis'
printed anchors are written here.

Run ``python tools/build_tables.py`` from the repository root.  The output is
deterministic (no randomness, fixed formatting).  Besides writing the tables it
prints the fitted constants and the cross-checks of docs/model.md (equivalent
mass at 650 mm from the linear models, gravity load from the force balances,
natural frequencies over table 5.1).  All quantities are SI inside; the fit
constants are written in the units they were fitted in (bar, rpm, l/min) and
converted explicitly.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from a checkout without installing
    sys.path.insert(0, str(ROOT))

from tools.cross_checks import consistency_report  # noqa: E402
from tools.hydraulic_tables import (  # noqa: E402
    CV_DP_GRID_BAR,
    PDV_DP_C_BAR,
    PDV_DP_GRID_BAR,
    PDV_SPOOL_GRID,
    PUMP_DP_GRID_BAR,
    PUMP_SPEED_GRID_RPM,
    PUMP_SPEED_MAX_RPM,
    table_pdv,
    table_pump_efficiencies,
    table_spring_cv,
)
from tools.mechanics_tables import MEQ_L2_M, POS_GRID_M, table_equivalent_mass, table_gravity_force  # noqa: E402
from tools.table_constants import BAR, D_P_REV, D_R_REV, L_C, RPM  # noqa: E402

DATA_DIR = ROOT / "svdp_gym" / "plant" / "data"


def _fmt_row(vals, fmt):
    return ",".join(fmt % v for v in vals)


def write_2d(name, comments, corner, grid_a, grid_b, values, fmt_grid="%.10g", fmt_val="%.6f"):
    lines = ["# " + c for c in comments]
    lines.append(corner + "," + _fmt_row(grid_b, fmt_grid))
    for a, row in zip(grid_a, values):
        lines.append((fmt_grid % a) + "," + _fmt_row(row, fmt_val))
    (DATA_DIR / name).write_text("\n".join(lines) + "\n")


def write_1d(name, comments, header, grid, values, fmt_grid="%.10g", fmt_val="%.6f"):
    lines = ["# " + c for c in comments]
    lines.append(header)
    for a, v in zip(grid, values):
        lines.append((fmt_grid % a) + "," + (fmt_val % v))
    (DATA_DIR / name).write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    """Write every table to svdp_gym/plant/data and print the fits and the cross-checks."""
    parser = argparse.ArgumentParser(prog="python tools/build_tables.py", description=__doc__.split("\n\n")[0])
    parser.parse_args(argv)
    DATA_DIR.mkdir(parents=True, exist_ok=True)
    speed_rad = PUMP_SPEED_GRID_RPM * RPM
    dp_pa = PUMP_DP_GRID_BAR * BAR

    params, eta_p, eta_r = table_pump_efficiencies()
    for key, name, eta, pump in (("piston", "eta_piston_pump.csv", eta_p, "28 cc/rev (piston side)"),
                                 ("rod", "eta_rod_pump.csv", eta_r, "14.7 cc/rev (rod side)")):
        p = params[key]
        write_2d(name, [
            f"Volumetric efficiency of the {pump} gear pump, reconstruction of thesis figure "
            f"{'2.5' if key == 'piston' else '2.6'} (built by tools/build_tables.py, see svdp_gym/plant/data/README.md "
            "and docs/model.md).",
            f"rows: |shaft speed| in rad/s (0..{PUMP_SPEED_MAX_RPM:g} rpm every 125 rpm); columns: |pressure "
            "difference across the pump| in Pa (0..250 bar every 5 bar); values: eta, dimensionless 0..1.",
            f"eta = 1 - a*dp/n*(1+(n_s/n)^2) - c_inf*(1-exp(-n/n_0)) "
            f"[dp bar, n rpm], a={p['a']:.6g}, n_s={p['n_s']:.6g}, c_inf={p['c_inf']:.6g}, "
            f"n_0={p['n_0']:.6g}; clipped to [0,1]; n<250 rpm uses the 250 rpm value.",
        ], "speed_rad_s\\dp_pa", speed_rad, dp_pa, eta)

    (q35, g, m), q = table_pdv()
    write_2d("pdv_flow.csv", [
        "Static flow of the 2/2 proportional directional valve, direction 2->1, reconstruction of thesis "
        "figures 2.3 and 5.8 (built by tools/build_tables.py, see svdp_gym/plant/data/README.md and docs/model.md).",
        "rows: spool position 0..1 (every 0.025); columns: pressure drop in Pa (0..250 bar every 5 bar); "
        "values: flow in m^3/s.",
        f"Q = Q_x(x)*sqrt(tanh(dp/{PDV_DP_C_BAR:g} bar)); Q_x = {q35:.6g}*(x/0.35)^{m:.6g} l/min below 35 %, "
        f"{q35:.6g} + {g:.6g}*(x-0.35) l/min above.",
    ], "spool\\dp_pa", PDV_SPOOL_GRID, PDV_DP_GRID_BAR * BAR, q, fmt_grid="%.10g", fmt_val="%.5g")

    q_cv = table_spring_cv()
    write_1d("cv_spring_flow.csv", [
        "Static flow of the spring-loaded check valve S 30 A2.0 vs pressure drop, reconstruction of thesis "
        "figure 2.4 curve (2) (built by tools/build_tables.py, see svdp_gym/plant/data/README.md and docs/model.md).",
        "columns: pressure drop in Pa (0..6 bar every 0.05 bar), flow in m^3/s.",
        "dp(Q) = 2.5 bar + 1 bar*u + 1 bar*u^2 with u = Q/(450 l/min): cracks at 2.5 bar, 450 l/min at 4.5 bar.",
    ], "dp_pa,flow_m3_s", CV_DP_GRID_BAR * BAR, q_cv, fmt_val="%.6g")

    meq_z, meq = table_equivalent_mass()
    m0, a, l1, b = meq_z
    write_1d("equivalent_mass.csv", [
        "Equivalent mass of the backhoe link 4 acting on the piston, reconstruction of thesis figure 2.9 "
        "(built by tools/build_tables.py, see svdp_gym/plant/data/README.md and docs/model.md).",
        f"columns: piston position in m (0..{L_C:g} every 1 mm), equivalent mass in kg.",
        f"M = {m0:.6g} + {a:.6g}*exp(-x/{l1:.6g}) + {b:.6g}*exp(-({L_C:g}-x)/{MEQ_L2_M:g}) kg [x in m].",
    ], "x_m,M_eq_kg", POS_GRID_M, meq, fmt_val="%.4f")

    fg_c, fg = table_gravity_force()
    write_1d("gravity_force.csv", [
        "Gravity load on the piston, F_g(x_p) in eq. 2.1 (F_ext, positive = pushing against positive motion); "
        "smooth fit through anchors from the thesis' force balances (table 5.1, sections 3.2 and 10.3; "
        "not eq. 2.21) (built by tools/build_tables.py, see svdp_gym/plant/data/README.md and docs/model.md).",
        f"columns: piston position in m (0..{L_C:g} every 1 mm), force in N.",
        "F = " + " + ".join(f"{c:.8g}*{t}" for c, t in zip(fg_c, ["1", "x", "x^2", "x^3", "exp(-x/0.08)"]))
        + " N [x in m].",
    ], "x_m,F_g_n", POS_GRID_M, fg, fmt_val="%.3f")

    print("pump fits:")
    for k, p in params.items():
        d_rev = D_P_REV if k == "piston" else D_R_REV
        k_si = p["a"] * d_rev / 60.0 / BAR
        print(f"  {k}: " + ", ".join(f"{n}={v:.6g}" for n, v in p.items()) + f", k={k_si:.4g} m^3/(s Pa)")
    print(f"PDV: Q35={q35:.6g} l/min, gain={g:.6g} l/min per unit, exponent m={m:.6g}")
    print("M_eq: M0=%.6g A=%.6g L1=%.6g B=%.6g (L2=%g)" % (m0, a, l1, b, MEQ_L2_M))
    print("F_g coefficients:", np.array2string(fg_c, precision=8))
    for line in consistency_report(params, meq_z):
        print("  " + line)
    for f in sorted(DATA_DIR.glob("*.csv")):
        print(f"wrote {f.relative_to(DATA_DIR.parents[1])} ({f.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
