"""Equivalent mass (figure 2.9) and gravity load tables: the fits to the anchors derived from
the thesis' linear models and force balances (docs/model.md; ``tools/build_tables.py``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import fsolve

from svdp_gym.plant import components
from tools.table_constants import A_P, A_R, ALPHA, BAR, L_C, P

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
