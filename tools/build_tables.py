#!/usr/bin/env python
"""Build the lookup tables of the SvDP model (svdp_gym/plant/data/*.csv).

The thesis ("Development of Control Strategies for the SvDP Concept") shows the
pump efficiency maps, the PDV flow map, the spring check valve curve and the
equivalent mass only as figures (2.3-2.6, 2.9), and gives the gravity load as a
7th-order polynomial that is unusable beyond ~150 mm (eq. 2.21).  This script
rebuilds every table from documented fits that meet the numbers the thesis
does print (sections 2.2, 3.2, 5.2, 10.3, table 5.1, appendix C.1); how each
anchor is derived from the thesis is set out in docs/model.md.  Every table is
one function below; its docstring lists the anchors it meets.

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

import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, fsolve, least_squares

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from a checkout without installing
    sys.path.insert(0, str(ROOT))

from svdp_gym.plant import components  # noqa: E402
from svdp_gym.plant.parameters import BAR_TO_PA, RPM_TO_RAD_S, SvdpParameters  # noqa: E402

DATA_DIR = ROOT / "svdp_gym" / "plant" / "data"

BAR = BAR_TO_PA                  # Pa
RPM = RPM_TO_RAD_S               # rad/s per rpm
LPM = 1.0e-3 / 60.0              # m^3/s per l/min

P = SvdpParameters()             # appendix A, table A.1, with the errata of docs/model.md
D_P_REV = P.displacement_piston_m3_rev
D_R_REV = P.displacement_rod_m3_rev
A_P, A_R, ALPHA = P.piston_area_m2, P.rod_area_m2, P.area_ratio
L_C = P.stroke_m

# ---------------------------------------------------------------------------
# Pump volumetric efficiencies (figures 2.5, 2.6)
# ---------------------------------------------------------------------------
# Section 3.2 anchors: (speed rpm, dp bar, eta).  For the rod pump the thesis
# gives ranges of eta over ranges of p_r; the higher eta goes with the lower dp.
PISTON_ANCHORS = np.array([(250, 25.0, 0.762), (1000, 25.0, 0.950), (3000, 25.0, 0.972)])
ROD_ANCHORS = np.array([
    (250, 35.8, 0.888), (250, 50.3, 0.848),
    (1000, 33.4, 0.949), (1000, 47.9, 0.940),
    (3000, 27.0, 0.961), (3000, 41.5, 0.958),
])
PUMP_N_MIN_RPM = 250.0           # lowest speed with data; held constant below

PUMP_SPEED_MAX_RPM = round(P.servo_speed_limit_rad_s / RPM, 6)  # the servo limit, 3000 rpm
PUMP_SPEED_GRID_RPM = np.arange(0.0, PUMP_SPEED_MAX_RPM + 1e-9, 125.0)     # 25 points
PUMP_DP_GRID_BAR = np.arange(0.0, 250.0 + 1e-9, 5.0)           # 51 points


def pump_loss(dp_bar, n_rpm, a, n_s, c_inf, n_0):
    """1 - eta for the pump-map model (dp in bar, n in rpm, n > 0).

    loss = a * dp/n * (1 + (n_s/n)^2)      laminar leakage
         + c_inf * (1 - exp(-n/n_0))       speed term (filling loss)

    The first term is Q_leak/(D*omega) with Q_leak = k*dp*(1 + (n_s/n)^2),
    k = a * D_rev/60 / 1e5 [m^3/(s Pa)]; the (n_s/n)^2 factor is the extra
    leakage of gear pumps at low speed.  The second term is a pressure-independent
    loss that grows with speed (incomplete filling of the tooth gaps), so eta < 1
    even at dp = 0. It must not depend on dp: the damping term 11.4 of the thesis'
    G_s+ (eq. 5.26) equals B_v+/M_eq(650 mm) exactly (docs/model.md), so the maps'
    pressure slope near the +2500 rpm operating point (rod pump at dp ~ 0) is only the
    laminar term; an earlier version that faded this term in over 5 bar added 15 % to
    the G_s+ damping.
    """
    dp_bar = np.asarray(dp_bar, float)
    n_rpm = np.asarray(n_rpm, float)
    lam = a * dp_bar / n_rpm * (1.0 + (n_s / n_rpm) ** 2)
    spd = c_inf * (1.0 - np.exp(-n_rpm / n_0)) * np.ones_like(dp_bar)
    return lam + spd


def fit_pump_models():
    """Fit the rod pump (4 parameters, least squares on 6 anchors), then the
    piston pump (3 parameters, exact on its 3 anchors) sharing the rod pump's
    speed scale n_0."""

    def rod_res(z):
        a, n_s, c_inf, n_0 = z
        eta = 1.0 - pump_loss(ROD_ANCHORS[:, 1], ROD_ANCHORS[:, 0], a, n_s, c_inf, n_0)
        return eta - ROD_ANCHORS[:, 2]

    rod = least_squares(rod_res, [0.6, 80.0, 0.03, 450.0],
                        bounds=([0, 0, 0, 10], [10, 2000, 0.2, 5000]), xtol=1e-14, ftol=1e-14)
    a_r, ns_r, c_r, n0 = rod.x

    def pis_res(z):
        a, n_s, c_inf = z
        eta = 1.0 - pump_loss(PISTON_ANCHORS[:, 1], PISTON_ANCHORS[:, 0], a, n_s, c_inf, n0)
        return eta - PISTON_ANCHORS[:, 2]

    pis = least_squares(pis_res, [1.3, 200.0, 0.02],
                        bounds=([0, 0, 0], [10, 2000, 0.2]), xtol=1e-14, ftol=1e-14)
    a_p, ns_p, c_p = pis.x
    return {
        "piston": dict(a=a_p, n_s=ns_p, c_inf=c_p, n_0=n0),
        "rod": dict(a=a_r, n_s=ns_r, c_inf=c_r, n_0=n0),
    }


def pump_eta(dp_bar, n_rpm, params):
    """Volumetric efficiency from the fitted model, extended below 250 rpm by
    holding the 250 rpm value (so Q = D*eta*omega -> 0 linearly with omega),
    clipped to [0, 1]."""
    n_eff = np.maximum(np.asarray(n_rpm, float), PUMP_N_MIN_RPM)
    return np.clip(1.0 - pump_loss(dp_bar, n_eff, **params), 0.0, 1.0)


def table_pump_efficiencies():
    """eta_pv (28 cc) and eta_rv (14.7 cc) on |speed| 0..3000 rpm x |dp| 0..250 bar.

    Anchors met (section 3.2): eta_pv(25 bar) = 76.2 / 95.0 / 97.2 % at
    250 / 1000 / 3000 rpm (exact); eta_rv = 88.8-84.8 % for 35.8-50.3 bar at
    250 rpm, 94.9-94.0 % for 33.4-47.9 bar at 1000 rpm, 96.1-95.8 % for
    27.0-41.5 bar at 3000 rpm (least squares, all within 0.02 points).
    eta_pv/eta_rv at p_p = 25 bar and the section 3.2 p_r ranges: 0.86-0.90
    at 250 rpm, <= 1.015 at 3000 rpm, so < 1.05 everywhere.
    Monotone non-increasing in dp, in [0, 1]; below 250 rpm the 250 rpm row
    is held.
    """
    params = fit_pump_models()
    n, dp = np.meshgrid(PUMP_SPEED_GRID_RPM, PUMP_DP_GRID_BAR, indexing="ij")
    eta_p = pump_eta(dp, n, params["piston"])
    eta_r = pump_eta(dp, n, params["rod"])
    return params, eta_p, eta_r


# ---------------------------------------------------------------------------
# Proportional directional valve, direction 2 -> 1 (figures 2.3, 5.8)
# ---------------------------------------------------------------------------
PDV_Q_MAX_LPM = 34.0          # table 2.2, 2 -> 1
PDV_X_LIN = 0.35              # flow gain constant above 35 % (figure 5.8)
PDV_ANCHOR = (0.305, 25.0, 2.12)   # (spool, dp bar, l/min), section 5.2
PDV_DP_C_BAR = 10.0           # pressure scale of the compensator
PDV_SPOOL_GRID = np.linspace(0.0, 1.0, 41)                  # every 2.5 %
PDV_DP_GRID_BAR = np.arange(0.0, 250.0 + 1e-9, 5.0)         # 51 points


def pdv_pressure_factor(dp_bar):
    """h(dp) = sqrt(tanh(dp/dp_c)): square-root orifice at small dp,
    compensated (-> 1) above ~20 bar; h(20) = 0.982, h(25) = 0.993."""
    return np.sqrt(np.tanh(np.maximum(np.asarray(dp_bar, float), 0.0) / PDV_DP_C_BAR))


def fit_pdv_spool_curve():
    """Spool characteristic Q_x(x) [l/min] = Q35*(x/0.35)^m below 35 %,
    Q35 + G*(x - 0.35) above, with G = (34 - Q35)/0.65 and C1 continuity at
    35 % (m = 0.35*G/Q35).  Q35 is solved so that Q_x(0.305)*h(25 bar) = 2.12."""
    x_a, dp_a, q_a = PDV_ANCHOR
    target = q_a / float(pdv_pressure_factor(dp_a))

    def resid(q35):
        g = (PDV_Q_MAX_LPM - q35) / (1.0 - PDV_X_LIN)
        m = PDV_X_LIN * g / q35
        return q35 * (x_a / PDV_X_LIN) ** m - target

    q35 = brentq(resid, 2.2, 10.0, xtol=1e-14)
    g = (PDV_Q_MAX_LPM - q35) / (1.0 - PDV_X_LIN)
    m = PDV_X_LIN * g / q35
    return q35, g, m


def pdv_spool_flow_lpm(x, q35, g, m):
    x = np.clip(np.asarray(x, float), 0.0, 1.0)
    low = q35 * (x / PDV_X_LIN) ** m
    high = q35 + g * (x - PDV_X_LIN)
    return np.where(x < PDV_X_LIN, low, high)


def table_pdv():
    """PDV flow Q(x_pV, dp), 2 -> 1, in m^3/s, spool 0..1 x dp 0..250 bar.

    Q = Q_x(x) * h(dp).  Anchors met: 34 l/min at full opening (dp >~ 40 bar,
    33.8 l/min at 25 bar); 2.12 l/min at 30.5 % and 25 bar (exact in the
    formula, ~30.4 % after linear interpolation on the grid); pressure
    compensated: Q(20 bar) is 1.2 % below and Q(250 bar) 0.7 % above
    Q(25 bar); flow gain constant above 35 % (46 l/min per unit) and much
    lower below (about 7 l/min per unit at 20 %).  Exactly 0 at x = 0 and at
    dp = 0, non-decreasing in both.
    """
    q35, g, m = fit_pdv_spool_curve()
    x, dp = np.meshgrid(PDV_SPOOL_GRID, PDV_DP_GRID_BAR, indexing="ij")
    q = pdv_spool_flow_lpm(x, q35, g, m) * pdv_pressure_factor(dp) * LPM
    return (q35, g, m), q


# ---------------------------------------------------------------------------
# Spring-loaded check valve (figure 2.4, curve 2)
# ---------------------------------------------------------------------------
CV_CRACK_BAR = P.spring_check_valve_crack_pa / BAR   # p_spring, table A.1: 2.5 bar
CV_DP_AT_QMAX_BAR = 4.5       # chosen: 2.5 bar at 0 flow -> 4.5 bar at 450 l/min
CV_Q_MAX_LPM = 450.0
CV_DP_GRID_BAR = np.arange(0.0, 6.0 + 1e-9, 0.05)     # 121 points


def table_spring_cv():
    """Static flow of the spring CV vs pressure drop, m^3/s, dp 0..6 bar.

    dp(Q) = 2.5 bar + 1 bar * u + 1 bar * u^2,  u = Q / 450 l/min
    (spring rate + orifice-like term, split evenly), i.e.
    Q = 450 l/min * (sqrt(1 + 4 (dp - 2.5 bar)/1 bar) - 1) / 2 above cracking.
    Anchors met: 0 flow up to the 2.5 bar cracking pressure, 450 l/min at
    4.5 bar, pressure rising slightly (2 bar over the rated flow range);
    646 l/min at the grid end (6 bar), held beyond.
    """
    span = CV_DP_AT_QMAX_BAR - CV_CRACK_BAR     # 2 bar split in linear + square
    c1 = c2 = span / 2.0
    excess = np.maximum(CV_DP_GRID_BAR - CV_CRACK_BAR, 0.0)
    u = (-c1 + np.sqrt(c1 * c1 + 4.0 * c2 * excess)) / (2.0 * c2)
    return u * CV_Q_MAX_LPM * LPM


# ---------------------------------------------------------------------------
# Equivalent mass (figure 2.9)
# ---------------------------------------------------------------------------
POS_GRID_M = np.linspace(0.0, L_C, int(round(L_C / 1e-3)) + 1)   # every 1 mm, 864 points
MEQ_L2_M = 0.12                                 # chosen decay length at the rod end
MEQ_TARGET_375 = 312.0                          # kg, gives w_n = 150 rad/s at 375 mm, -2500 rpm


def bulk_modulus(p_pa: float) -> float:
    """Eq. 2.17-2.19 at the gauge pressure as listed (the plant's own kernel and parameters)."""
    return components.bulk_modulus(float(p_pa), P.oil_bulk_modulus_pa, P.air_content_atm, P.adiabatic_constant,
                                   P.atmospheric_pressure_pa, P.bulk_modulus_pressure_floor_pa)


# table 5.1 operating points: (label, x m, p_p bar, p_r bar)
TABLE_5_1 = [
    ("-2500 rpm", 0.100, 25.0, 55.7), ("-2500 rpm", 0.375, 25.0, 59.6), ("-2500 rpm", 0.650, 25.0, 63.9),
    ("+-250 rpm", 0.100, 5.1, 2.5), ("+-250 rpm", 0.375, 3.2, 2.5), ("+-250 rpm", 0.650, 2.5, 5.5),
    ("+2500 rpm", 0.100, 8.9, 2.5), ("+2500 rpm", 0.375, 6.9, 2.5), ("+2500 rpm", 0.650, 4.7, 2.5),
]


def hydraulic_stiffness(x, p_p_bar, p_r_bar):
    """Phi * A_p^2 [N/m] with Phi = beta_p/V_p + alpha^2 beta_r/V_r."""
    v_p = A_P * x + P.line_volume_piston_m3
    v_r = A_R * (L_C - x) + P.line_volume_rod_m3
    phi = bulk_modulus(p_p_bar * BAR) / v_p + ALPHA ** 2 * bulk_modulus(p_r_bar * BAR) / v_r
    return phi * A_P ** 2


def meq_model(z, x):
    m0, a, l1, b = z
    return m0 + a * np.exp(-x / l1) + b * np.exp(-(L_C - x) / MEQ_L2_M)


def meq_slope(z, x):
    m0, a, l1, b = z
    return -a / l1 * np.exp(-x / l1) + b / MEQ_L2_M * np.exp(-(L_C - x) / MEQ_L2_M)


def fit_meq():
    """Solve M0, A, L1, B of M(x) = M0 + A e^{-x/L1} + B e^{-(L_c-x)/L2}
    (L2 fixed) for: M(50 mm) = 802, M'(50 mm) = -7150 kg/m (table C.1),
    M(650 mm) = 869 kg (w_n = 84.2 rad/s at 650 mm, -2500 rpm, and 50.7 rad/s
    at +2500 rpm, section 5.3), M(375 mm) = 312 kg (highest w_n of table 5.1,
    at 375 mm / -2500 rpm, = 150 rad/s, figure 5.4)."""

    def eqs(z):
        return [meq_model(z, 0.05) - 802.0, meq_slope(z, 0.05) + 7150.0,
                meq_model(z, 0.65) - 869.0, meq_model(z, 0.375) - MEQ_TARGET_375]

    z = fsolve(eqs, [250.0, 1000.0, 0.075, 3500.0], xtol=1e-13)
    assert np.max(np.abs(eqs(z))) < 1e-6, "M_eq fit did not converge"
    return z


def table_equivalent_mass():
    """M_eq(x_p) on 0..0.863 m every 1 mm, kg.

    Anchors met: 802 kg and -7.15e3 kg/m at 50 mm; 869 kg at 650 mm;
    U-shaped, minimum ~296 kg near 300 mm, steep rise to both ends
    (1305 kg at 0, 3950 kg at 863 mm); natural frequencies over table 5.1
    span 50-150 rad/s, highest at 375 mm (-2500 rpm), lowest at 650 mm.
    Smooth (sum of exponentials), positive everywhere.
    """
    z = fit_meq()
    return z, meq_model(z, POS_GRID_M)


# ---------------------------------------------------------------------------
# Gravity load (anchors from the thesis' force balances, docs/model.md)
# ---------------------------------------------------------------------------
# Rounded to 10 N from gravity_anchor_derivation(): eq. 2.21's constant term and the
# 6.4 kN load of section 3.2 at 0, table 5.1's force balances at 100 / 375 / 650 mm, the
# -200 N of section 10.3 at 750 mm.
FG_ANCHORS = np.array([(0.0, 3.72e3), (0.100, 2.40e3), (0.375, 1.19e3), (0.650, -0.16e3), (0.750, -0.65e3)])
FG_LAMBDA_M = 0.08     # decay length of the exponential term
TABLE_5_1_SPEED_M_S = 0.1875    # velocity of table 5.1's +-2500 rpm rows


def gravity_anchor_derivation():
    """F_g at the anchor positions from the steady force balance eq. (3.20),
    F_g = A_p (p_p - alpha p_r) - B_v v - F_c sign(v), with the thesis' own numbers.

    Returns {position m: [(source, F_g N), ...]}; both velocity signs of table 5.1 are
    listed separately, since their agreement is the check that the reading is right.
    """
    def balance(p_p_bar, p_r_bar, v):
        viscous = P.viscous_friction_positive_n_s_m if v > 0 else P.viscous_friction_negative_n_s_m
        return A_P * (p_p_bar - ALPHA * p_r_bar) * BAR - viscous * v - math.copysign(P.coulomb_friction_n, v)

    rows = {label: {x: (p_p, p_r) for lab, x, p_p, p_r in TABLE_5_1 if lab == label}
            for label in ("-2500 rpm", "+2500 rpm")}
    out = {0.0: [("eq. 2.21 constant term", 3.72e3),
                 ("sec. 3.2: 6.4 kN at +225 mm/s", 6.4e3 - P.viscous_friction_positive_n_s_m * 0.225
                  - P.coulomb_friction_n)]}
    for x in (0.100, 0.375, 0.650):
        out[x] = [(f"table 5.1, {label}", balance(*rows[label][x], sign * TABLE_5_1_SPEED_M_S))
                  for label, sign in (("-2500 rpm", -1.0), ("+2500 rpm", 1.0))]
    out[0.750] = [("sec. 10.3: F_g + F_c = -200 N", -200.0 - P.coulomb_friction_n)]
    return out


def fg_basis(x):
    x = np.asarray(x, float)
    return np.stack([np.ones_like(x), x, x ** 2, x ** 3, np.exp(-x / FG_LAMBDA_M)], axis=-1)


def eq_2_21(x_m):
    """Printed 7th-order fit (x in mm); for checking the first 150 mm only."""
    coeffs = [-5.69e-16, 1.88e-12, -2.54e-9, 1.80e-6, -7.22e-4, 0.16, -23.90, 3.72e3]
    return np.polyval(coeffs, np.asarray(x_m, float) * 1e3)


def table_gravity_force():
    """F_g(x_p) on 0..0.863 m every 1 mm, N (positive opposes positive motion).

    F(x) = c0 + c1 x + c2 x^2 + c3 x^3 + c4 exp(-x/0.08 m), interpolating the
    five anchors exactly: 3.72 kN at 0, 2.40 at 100 mm, 1.19 at 375 mm,
    -0.16 at 650 mm, -0.65 at 750 mm.  Crosses zero at ~618 mm; monotone
    decreasing over the whole stroke (-1.13 kN at 863 mm).  The exponential
    term reproduces the steep start of eq. 2.21 (slope -22.6 vs -23.9 N/mm at
    0; within 0.07 kN of eq. 2.21 over 0-150 mm).
    """
    c = np.linalg.solve(fg_basis(FG_ANCHORS[:, 0]), FG_ANCHORS[:, 1])
    return c, fg_basis(POS_GRID_M) @ c


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------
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


def main():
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
