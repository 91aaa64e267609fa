"""Pump efficiency maps, PDV flow map and spring check valve curve (figures 2.3-2.6, 5.8):
the fits to the thesis' printed anchors and the tables they give (``tools/build_tables.py``).
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, least_squares

from tools.table_constants import BAR, LPM, P, RPM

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
