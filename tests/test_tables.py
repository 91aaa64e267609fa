"""Anchors of the reconstructed lookup tables (thesis sections 2.1, 3.2, 5.2, table 5.1, C.1).

Where each anchor comes from is set out in docs/model.md; the fits are in
svdp_gym/plant/data/README.md. Each bound names the figure measured on the shipped tables.
"""
from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest

from svdp_gym.plant import components
from svdp_gym.plant import tables as tables_module
from svdp_gym.plant.parameters import BAR_TO_PA as BAR
from svdp_gym.plant.parameters import RPM_TO_RAD_S as RPM
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.tables import LookupTables, interp1, interp2, load_tables

P = SvdpParameters()
LPM = 1e-3 / 60
D_P = P.displacement_piston_m3_rev / (2 * np.pi)     # m^3/rad
D_R = P.displacement_rod_m3_rev / (2 * np.pi)


@pytest.fixture(scope="module")
def t() -> LookupTables:
    return load_tables()


def eta_p(t, dp_bar, n_rpm):
    return interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, t.eta_piston_pump, n_rpm * RPM, dp_bar * BAR)


def eta_r(t, dp_bar, n_rpm):
    return interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, t.eta_rod_pump, n_rpm * RPM, dp_bar * BAR)


def pdv(t, x, dp_bar):
    return interp2(t.pdv_spool_grid, t.pdv_dp_grid_pa, t.pdv_flow_m3_s, x, dp_bar * BAR)


def meq(t, x):
    return interp1(t.position_grid_m, t.equivalent_mass_kg, x)


def fg(t, x):
    return interp1(t.position_grid_m, t.gravity_force_n, x)


# --------------------------------------------------------------------------- loader and grids

def test_cached_and_read_only(t):
    assert load_tables() is t
    with pytest.raises(ValueError):
        t.eta_piston_pump[0, 0] = 0.5


@pytest.mark.parametrize("name", ["pump_speed_grid_rad_s", "pump_dp_grid_pa", "pdv_spool_grid", "pdv_dp_grid_pa",
                                  "cv_spring_dp_grid_pa", "position_grid_m"])
def test_grids_uniform_from_zero(t, name):
    g = getattr(t, name)
    assert g[0] == 0.0
    d = np.diff(g)
    assert np.all(d > 0)
    np.testing.assert_allclose(d, d[0], rtol=1e-9)


def test_grid_ranges_match_the_parameters(t):
    """The speed grid ends at the servo limit, the position grid at the stroke (build_tables reads both)."""
    assert t.pump_speed_grid_rad_s[-1] == pytest.approx(P.servo_speed_limit_rad_s, rel=1e-9)   # 10 digits in the CSV
    assert t.pump_dp_grid_pa[-1] == pytest.approx(250 * BAR)
    assert t.eta_piston_pump.shape == t.eta_rod_pump.shape == (t.pump_speed_grid_rad_s.size, t.pump_dp_grid_pa.size)
    assert t.pdv_spool_grid[-1] == pytest.approx(1.0)
    assert t.pdv_dp_grid_pa[-1] >= 250 * BAR - 1
    assert t.pdv_flow_m3_s.shape == (t.pdv_spool_grid.size, t.pdv_dp_grid_pa.size)
    assert t.cv_spring_flow_m3_s.shape == t.cv_spring_dp_grid_pa.shape
    assert t.position_grid_m[-1] == pytest.approx(P.stroke_m, rel=1e-12)
    assert t.equivalent_mass_kg.shape == t.gravity_force_n.shape == t.position_grid_m.shape


def test_files_small_with_provenance():
    data = resources.files("svdp_gym.plant") / "data"
    names = [p.name for p in data.iterdir() if p.name.endswith(".csv")]
    assert len(names) == 6
    for n in names:
        text = (data / n).read_text()
        assert len(text.encode()) < 30_000, n
        assert text.startswith("#") and "tools/build_tables.py" in text.splitlines()[0], n
    assert (data / "README.md").is_file()


def test_interp_clamps_and_is_exact_on_nodes():
    g = np.linspace(0.0, 2.0, 5)
    v = g ** 2
    assert interp1(g, v, -1.0) == 0.0
    assert interp1(g, v, 5.0) == 4.0
    assert interp1(g, v, 1.5) == pytest.approx(2.25)
    assert interp1(g, v, 1.25) == pytest.approx(0.5 * (1.0 + 2.25))
    vv = np.add.outer(g, 10 * g)
    assert interp2(g, g, vv, 0.25, 1.75) == pytest.approx(0.25 + 17.5)
    assert interp2(g, g, vv, -3, 9) == pytest.approx(20.0)
    assert np.isnan(interp1(g, v, float("nan")))


def test_spring_crack_pressure_read_from_the_table(t):
    """The table's own cracking pressure (last zero-flow point) is the p_spring it was built with."""
    assert t.cv_spring_crack_pa == P.spring_check_valve_crack_pa


def test_malformed_spring_table_is_rejected(monkeypatch):
    read_1d = tables_module._read_1d

    def no_zero_prefix(name):
        grid, values = read_1d(name)
        if name == "cv_spring_flow.csv":
            values = np.linspace(1e-6, 1e-2, grid.size)
        return grid, values

    monkeypatch.setattr(tables_module, "_read_1d", no_zero_prefix)
    with pytest.raises(ValueError, match="cv_spring_flow.csv"):
        tables_module.load_tables.__wrapped__()


# --------------------------------------------------------------------------- pump maps

@pytest.mark.parametrize("n, target", [(250, 0.762), (1000, 0.950), (3000, 0.972)])
def test_eta_pv_anchors(t, n, target):
    # Fitted exactly (measured within 1e-11); bound: the CSV's 6 decimals.
    assert eta_p(t, 25.0, n) == pytest.approx(target, abs=1e-6)


@pytest.mark.parametrize("n, dp_lo, dp_hi, eta_hi, eta_lo", [
    (250, 35.8, 50.3, 0.888, 0.848), (1000, 33.4, 47.9, 0.949, 0.940), (3000, 27.0, 41.5, 0.961, 0.958)])
def test_eta_rv_anchors(t, n, dp_lo, dp_hi, eta_hi, eta_lo):
    # Least squares on 6 anchors with 4 parameters: measured within 1.5e-4; bound 2e-4.
    assert eta_r(t, dp_lo, n) == pytest.approx(eta_hi, abs=2e-4)
    assert eta_r(t, dp_hi, n) == pytest.approx(eta_lo, abs=2e-4)


def test_efficiency_ratio_below_1p05(t):
    """Section 3.2, eq. (3.24): p_p = 25 bar, p_r over the ranges of the force balance (interpolated in speed)."""
    speeds = np.array([250.0, 1000.0, 3000.0])
    pr_lo, pr_hi = np.array([35.8, 33.4, 27.0]), np.array([50.3, 47.9, 41.5])
    ratios = {}
    for n in np.linspace(250, 3000, 23):
        lo, hi = np.interp(n, speeds, pr_lo), np.interp(n, speeds, pr_hi)
        r = [eta_p(t, 25.0, n) / eta_r(t, pr, n) for pr in np.linspace(lo, hi, 8)]
        ratios[n] = (min(r), max(r))
    assert max(hi for _, hi in ratios.values()) < D_R / (D_P * P.area_ratio)    # = 1.05, eq. (3.24)
    # Thesis: highest 1.01 at 3000 rpm, 0.86 at 250 rpm. Measured 1.0147 and 0.8583.
    assert max(ratios, key=lambda n: ratios[n][1]) == 3000.0
    assert ratios[3000.0][1] == pytest.approx(1.01, abs=0.006)
    assert ratios[250.0][0] == pytest.approx(0.86, abs=0.003)


@pytest.mark.parametrize("name", ["eta_piston_pump", "eta_rod_pump"])
def test_efficiency_bounds_monotone_and_low_speed(t, name):
    eta = getattr(t, name)
    assert np.all(eta >= 0.0) and np.all(eta <= 1.0)
    assert np.all(np.diff(eta, axis=1) <= 1e-12), "eta must not increase with dp"
    # At dp = 0 only the pressure-independent filling loss remains (measured eta 0.967-0.993),
    # and the slope over the first grid cell is the laminar leakage alone: no steep drop near
    # dp = 0, which would damp the +2500 rpm linear model beyond the thesis' B_v+/M_eq
    # (docs/model.md). Measured slope * n at most 1.405 (28 cc) / 0.637 (14.7 cc); bound 1.5.
    assert np.all(eta[:, 0] > 0.96) and np.all(eta[:, 0] < 1.0)
    speeds = t.pump_speed_grid_rad_s / RPM
    fast = speeds >= 1000
    laminar_slope = (eta[fast, 0] - eta[fast, 1]) / (t.pump_dp_grid_pa[1] / BAR)
    assert np.all(laminar_slope < 1.5 / speeds[fast])
    # below 250 rpm the 250 rpm row is held: continuous, and the flow D*eta*omega -> 0 with omega
    i250 = int(np.argmin(np.abs(t.pump_speed_grid_rad_s - 250 * RPM)))
    for i in range(i250):
        np.testing.assert_array_equal(eta[i], eta[i250])
    d = D_P if name == "eta_piston_pump" else D_R
    for dp in (0.0, 25.0, 60.0):
        q = [d * w * interp2(t.pump_speed_grid_rad_s, t.pump_dp_grid_pa, eta, w, dp * BAR)
             for w in np.linspace(0, 300 * RPM, 61)]
        assert q[0] == 0.0
        assert np.all(np.diff(q) >= 0)
        assert np.max(np.abs(np.diff(q))) < 0.02 * d * 300 * RPM


def test_flow_imbalance_at_the_g_minus_operating_point(t):
    """Section 5.2: the valve bleeds 2.12 l/min at -2500 rpm, 650 mm (p_p 25, p_r 63.9 bar).

    Steady eq. (2.5)-(2.6): Q_pV = |w| (D_r eta_rv / alpha - D_p eta_pv) - C_pLeak p_p - C_rLeak p_r / alpha,
    the rod pump seeing p_r - p_spring. Measured 2.518e-5 m^3/s = 1.51 l/min, 0.71 of the thesis'
    figure (the gap is explained in svdp_gym/plant/data/README.md); bound 0.5 %.
    """
    w = 2500 * RPM
    q = (w * (D_R * eta_r(t, 63.9 - P.spring_check_valve_crack_pa / BAR, 2500) / P.area_ratio
              - D_P * eta_p(t, 25.0, 2500))
         - P.leakage_piston_m3_s_pa * 25 * BAR - P.leakage_rod_m3_s_pa * 63.9 * BAR / P.area_ratio)
    assert q == pytest.approx(2.518e-5, rel=0.005)


# --------------------------------------------------------------------------- PDV

def test_pdv_zero_and_monotone(t):
    q = t.pdv_flow_m3_s
    assert np.all(q >= 0)
    assert np.all(q[0, :] == 0.0) and np.all(q[:, 0] == 0.0)
    assert np.all(np.diff(q, axis=0) >= 0) and np.all(np.diff(q, axis=1) >= 0)


def test_pdv_max_flow(t):
    # Table 2.2: 34 l/min (2 -> 1). Measured 34.0002 l/min at the grid top, 33.77 at 25 bar
    # (pressure factor sqrt(tanh(2.5)) = 0.993).
    assert t.pdv_flow_m3_s.max() == pytest.approx(34 * LPM, rel=1e-4)
    assert pdv(t, 1.0, 25.0) == pytest.approx(33.77 * LPM, rel=1e-3)


def test_pdv_anchor_2p12_lpm_at_30p5_percent(t):
    # Section 5.2: 2.12 l/min at 25 bar needs 30.5 %. Measured 30.45 % on the grid; bound 0.1 points.
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pdv(t, mid, 25.0) < 2.12 * LPM else (lo, mid)
    assert lo == pytest.approx(0.305, abs=0.001)


def test_pdv_pressure_compensated(t):
    # Figure 2.3: almost pressure independent above 20 bar. Measured -1.15 % at 20 bar to
    # +0.68 % at 250 bar against 25 bar, at every opening; below the compensator (5 bar) 0.684.
    for x in (0.2, 0.35, 0.6, 1.0):
        ref = pdv(t, x, 25.0)
        change = np.array([pdv(t, x, dp) / ref - 1.0 for dp in np.arange(20.0, 251.0, 10.0)])
        assert -0.0125 < change.min() and change.max() < 0.0075
        assert pdv(t, x, 5.0) / ref == pytest.approx(0.684, abs=0.002)


def test_pdv_flow_gain(t):
    # Figure 5.8: constant above 35 % (measured 46.11 l/min per unit, constant within 0.02 %),
    # much lower below (between 15 and 25 %: measured 0.175 of it).
    xs = np.arange(0.35, 1.0001, 0.05)
    gains = np.diff([pdv(t, x, 25.0) for x in xs]) / 0.05
    np.testing.assert_allclose(gains, gains.mean(), rtol=1e-3)
    assert gains.mean() == pytest.approx(46.11 * LPM, rel=1e-3)
    low = (pdv(t, 0.25, 25.0) - pdv(t, 0.15, 25.0)) / 0.1
    assert low / gains.mean() == pytest.approx(0.175, abs=0.005)


# --------------------------------------------------------------------------- spring CV

def test_spring_cv(t):
    # Figure 2.4 curve (2): closed up to 2.5 bar, then dp(Q) = 2.5 + u + u^2 bar, u = Q / 450 l/min.
    # Measured 41.22 l/min at 2.6 bar, 450 l/min at 4.500 bar, 646.4 l/min at the 6 bar grid end.
    dp, q = t.cv_spring_dp_grid_pa, t.cv_spring_flow_m3_s
    assert np.all(q[dp <= 2.5 * BAR + 1e-6] == 0.0)
    assert np.all(np.diff(q) >= 0)
    assert interp1(dp, q, 2.6 * BAR) == pytest.approx(41.22 * LPM, rel=1e-3)
    dp_450 = np.interp(450 * LPM, q[dp > 2.5 * BAR], dp[dp > 2.5 * BAR])
    assert dp_450 == pytest.approx(4.5 * BAR, abs=0.005 * BAR)
    assert q[-1] == pytest.approx(646.4 * LPM, rel=1e-3)


# --------------------------------------------------------------------------- equivalent mass

def _beta(p):
    return components.bulk_modulus(p, P.oil_bulk_modulus_pa, P.air_content_atm, P.adiabatic_constant,
                                   P.atmospheric_pressure_pa, P.bulk_modulus_pressure_floor_pa)


TABLE_5_1 = [(0.100, 25, 55.7), (0.375, 25, 59.6), (0.650, 25, 63.9),
             (0.100, 5.1, 2.5), (0.375, 3.2, 2.5), (0.650, 2.5, 5.5),
             (0.100, 8.9, 2.5), (0.375, 6.9, 2.5), (0.650, 4.7, 2.5)]


def _wn(t, x, pp, pr):
    """w_n^2 = Phi A_p^2 / M_eq, Phi = beta_p / V_p + alpha^2 beta_r / V_r (section 5.2)."""
    vp = P.piston_area_m2 * x + P.line_volume_piston_m3
    vr = P.rod_area_m2 * (P.stroke_m - x) + P.line_volume_rod_m3
    phi = _beta(pp * BAR) / vp + P.area_ratio ** 2 * _beta(pr * BAR) / vr
    return math.sqrt(phi * P.piston_area_m2 ** 2 / meq(t, x))


def test_meq_anchors(t):
    # Table C.1: 802 kg, -7.15e3 kg/m at 50 mm; 869 kg at 650 mm (docs/model.md). Fitted exactly:
    # measured 802.0 kg, -7150.2 kg/m (1 mm central difference), 869.0 kg.
    assert meq(t, 0.05) == pytest.approx(802, abs=0.01)
    slope = (meq(t, 0.051) - meq(t, 0.049)) / 0.002
    assert slope == pytest.approx(-7.15e3, rel=1e-3)
    assert meq(t, 0.65) == pytest.approx(869, abs=0.01)


def test_meq_u_shape(t):
    # Figure 2.9: U-shaped. Measured minimum 296.3 kg at 301 mm, 1305 kg at 0, 3950 kg at 863 mm.
    m, x = t.equivalent_mass_kg, t.position_grid_m
    assert np.all(m > 0)
    i = int(np.argmin(m))
    assert x[i] == pytest.approx(0.301, abs=0.002)
    assert np.all(np.diff(m[: i + 1]) < 0) and np.all(np.diff(m[i:]) > 0)
    assert m[0] == pytest.approx(1305, rel=1e-3) and m[-1] == pytest.approx(3950, rel=1e-3)


def test_natural_frequency_over_table_5_1(t):
    """Figure 5.4: 50-150 rad/s over table 5.1, lowest at 650 mm for every speed; section 5.5:
    84.2 rad/s (G_s-) and 8.07 Hz = 50.69 rad/s (G_s+) at 650 mm.
    Measured 150.06 (375 mm, -2500 rpm), 50.03 (650 mm, 250 rpm), 84.24, 50.65 rad/s."""
    wn = {(x, pp): _wn(t, x, pp, pr) for x, pp, pr in TABLE_5_1}
    best = max(wn, key=wn.get)
    assert best == (0.375, 25)
    assert wn[best] == pytest.approx(150, abs=0.2)
    assert min(wn.values()) == pytest.approx(50, abs=0.2)
    for pp_set in [(25, 25, 25), (5.1, 3.2, 2.5), (8.9, 6.9, 4.7)]:
        vals = [wn[(x, p)] for x, p in zip((0.1, 0.375, 0.65), pp_set)]
        assert np.argmin(vals) == 2
    assert wn[(0.65, 25)] == pytest.approx(84.2, abs=0.1)
    assert wn[(0.65, 4.7)] == pytest.approx(50.69, abs=0.1)


# --------------------------------------------------------------------------- gravity

@pytest.mark.parametrize("x, f", [(0.0, 3.72e3), (0.1, 2.40e3), (0.375, 1.19e3), (0.65, -0.16e3), (0.75, -0.65e3)])
def test_gravity_anchors(t, x, f):
    # Interpolated exactly (measured 0.000 N); bound: the CSV's 3 decimals.
    assert fg(t, x) == pytest.approx(f, abs=1e-3)


def test_gravity_shape(t):
    x, f = t.position_grid_m, t.gravity_force_n
    assert x[np.argmax(f < 0)] == pytest.approx(0.619, abs=0.001)   # pushing -> pulling at 618-619 mm
    assert np.all(np.diff(f) < 0)
    # Smooth on the 1 mm grid: measured largest second difference 0.28 N; bound 0.5 N.
    assert np.max(np.abs(np.diff(f, 2))) < 0.5
    # Agrees with the printed eq. 2.21 over its usable first 150 mm: measured within 66.8 N; bound 70 N.
    c = [-5.69e-16, 1.88e-12, -2.54e-9, 1.80e-6, -7.22e-4, 0.16, -23.90, 3.72e3]
    for xm in np.linspace(0, 0.15, 16):
        assert fg(t, xm) == pytest.approx(np.polyval(c, xm * 1e3), abs=70)
