"""The derived anchors and the cross-checks that are not fitted (docs/model.md), printed by
``tools/build_tables.py``: M_eq(650 mm) from the linear models, F_g from the force balances,
the valve flow that holds p_p, natural frequencies over table 5.1.
"""
from __future__ import annotations

import numpy as np

from tools.hydraulic_tables import CV_CRACK_BAR, pump_eta
from tools.mechanics_tables import (
    FG_LAMBDA_M,
    POS_GRID_M,
    TABLE_5_1,
    eq_2_21,
    gravity_anchor_derivation,
    hydraulic_stiffness,
    meq_model,
    table_gravity_force,
)
from tools.table_constants import A_P, ALPHA, BAR, D_P_REV, D_R_REV, LPM, P, RPM

G_S_PLUS_DENOMINATOR = (11.4, 2569.0)   # s^2 + 11.4 s + 2569, eq. (5.26)
G_S_MINUS_WN_RAD_S = 84.2                # G_s- of eq. (5.27), sections 7.2.1, 7.3.1


def meq_650_derivation():
    """M_eq(650 mm) three ways from the linear models of section 5.5 (docs/model.md).

    w_n^2 = Phi A_p^2 / M_eq with Phi = beta_p/V_p + alpha^2 beta_r/V_r at the operating
    pressures of G_s+ (4.7 / 2.5 bar) and G_s- (25 / 63.9 bar), and the damping term of
    G_s+, which is B_v+/M_eq. Each is given with the bulk modulus at the gauge pressure as
    listed and, for contrast, at 1 bar more.
    """
    damping, wn2_plus = G_S_PLUS_DENOMINATOR
    out = [("G_s+ damping term: B_v+ / 11.4", P.viscous_friction_positive_n_s_m / damping, None)]
    for name, (p_p, p_r), wn2 in (("G_s+ w_n^2 = 2569", (4.7, 2.5), wn2_plus),
                                  ("G_s- w_n = 84.2 rad/s", (25.0, 63.9), G_S_MINUS_WN_RAD_S ** 2)):
        out.append((name, hydraulic_stiffness(0.65, p_p, p_r) / wn2,
                    hydraulic_stiffness(0.65, p_p + 1.0, p_r + 1.0) / wn2))
    return out


def flow_imbalance_m3_s(eta_piston, eta_rod, speed_rpm, p_p_bar, p_r_bar):
    """Valve flow Q_pV that holds p_p at steady state at a negative speed (eq. 2.5, 2.6 with
    dp/dt = 0): |omega| (D_r eta_rv / alpha - D_p eta_pv) - C_pLeak p_p - C_rLeak p_r / alpha."""
    omega = abs(speed_rpm) * RPM
    d_p, d_r = D_P_REV / (2 * np.pi), D_R_REV / (2 * np.pi)
    return (omega * (d_r * eta_rod / ALPHA - d_p * eta_piston) - P.leakage_piston_m3_s_pa * p_p_bar * BAR
            - P.leakage_rod_m3_s_pa * p_r_bar * BAR / ALPHA)


def consistency_report(params, meq_z):
    """The derived anchors and the cross-checks that are not fitted (docs/model.md)."""
    pp, pr = params["piston"], params["rod"]
    out = []
    for name, gauge, plus_1_bar in meq_650_derivation():
        extra = "" if plus_1_bar is None else f" (with +1 bar in eq. 2.19: {plus_1_bar:.1f} kg)"
        out.append(f"M_eq(650 mm) from {name}: {gauge:.1f} kg{extra}; table {meq_model(meq_z, 0.65):.1f} kg")
    _, fg = table_gravity_force()
    for x, sources in gravity_anchor_derivation().items():
        found = "; ".join(f"{name} {f / 1e3:.3f} kN" for name, f in sources)
        out.append(f"F_g({x * 1e3:.0f} mm): {found}; table {np.interp(x, POS_GRID_M, fg) / 1e3:.3f} kN")
    fg_c, _ = table_gravity_force()
    x150 = np.linspace(0.0, 0.15, 151)
    deviation = np.max(np.abs(np.interp(x150, POS_GRID_M, fg) - eq_2_21(x150)))
    slope_0 = (fg_c[1] - fg_c[4] / FG_LAMBDA_M) * 1e-3
    out.append(f"F_g vs eq. 2.21 over 0-150 mm: largest difference {deviation:.1f} N; slope at 0 {slope_0:.1f} N/mm "
               f"(eq. 2.21: -23.9)")
    # table 5.1 at -2500 rpm, 650 mm: the rod pump sees p_r minus its suction side at p_spring
    p_r, dp_rod = 63.9, 63.9 - CV_CRACK_BAR
    e_r = float(pump_eta(dp_rod, 2500, pr))
    for dp in (22.5, 25.0):
        e_p = float(pump_eta(dp, 2500, pp))
        q = flow_imbalance_m3_s(e_p, e_r, 2500, 25.0, p_r)
        out.append(f"Q_pV(-2500 rpm, 650 mm), eta_pv at {dp} bar: {q:.3e} m^3/s = {q / LPM:.2f} l/min "
                   f"(eta_rv={e_r:.4f}, eta_pv={e_p:.4f}; thesis 2.12 l/min)")
    # section 3.2 example, -250 rpm, 750 mm, p_p = 25 bar, p_r from force balance
    x = 0.75
    f_g = float(np.interp(x, POS_GRID_M, fg))
    v = -250 * RPM * (D_P_REV / (2 * np.pi)) / A_P
    f = f_g + P.viscous_friction_negative_n_s_m * v - P.coulomb_friction_n
    p_r = (25.0 - f / A_P / BAR) / ALPHA
    e_p = float(pump_eta(25.0, 250, pp))
    e_r2 = float(pump_eta(p_r, 250, pr))
    g = D_P_REV / (2 * np.pi) * e_p - D_R_REV / (2 * np.pi) / ALPHA * e_r2
    out.append(f"sec. 3.2 example (-250 rpm, 750 mm, p_r={p_r:.1f} bar): D_p eta_pv - D_r eta_rv/alpha = {g:.2e} "
               f"(thesis -5.8e-7)")
    for label, x, p_p, p_r in TABLE_5_1:
        k = hydraulic_stiffness(x, p_p, p_r)
        out.append(f"w_n {label:>9s} x={x * 1e3:5.0f} mm: {np.sqrt(k / meq_model(meq_z, x)):6.1f} rad/s")
    return out
