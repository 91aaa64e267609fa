"""Anchors of the reconstructed lookup tables (data brief section 2, thesis 2.1, 3.2, 5.2, C.1)."""
from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from svdp_gym.tables import LookupTables, interp1, interp2, load_tables

BAR = 1e5
RPM = 2 * np.pi / 60
LPM = 1e-3 / 60
D_P = 28e-6 / (2 * np.pi)     # m^3/rad
D_R = 14.7e-6 / (2 * np.pi)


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


def test_grid_ranges_and_shapes(t):
    assert t.pump_speed_grid_rad_s[-1] == pytest.approx(3000 * RPM)
    assert t.pump_dp_grid_pa[-1] == pytest.approx(250 * BAR)
    assert t.eta_piston_pump.shape == t.eta_rod_pump.shape == (t.pump_speed_grid_rad_s.size, t.pump_dp_grid_pa.size)
    assert t.pdv_spool_grid[-1] == pytest.approx(1.0)
    assert t.pdv_dp_grid_pa[-1] >= 250 * BAR - 1
    assert t.pdv_flow_m3_s.shape == (t.pdv_spool_grid.size, t.pdv_dp_grid_pa.size)
    assert t.cv_spring_flow_m3_s.shape == t.cv_spring_dp_grid_pa.shape
    assert t.position_grid_m[-1] == pytest.approx(0.863)
    assert t.equivalent_mass_kg.shape == t.gravity_force_n.shape == t.position_grid_m.shape


def test_files_small_with_provenance():
    data = resources.files("svdp_gym") / "data"
    names = [p.name for p in data.iterdir() if p.name.endswith(".csv")]
    assert len(names) == 6
    for n in names:
        text = (data / n).read_text()
        assert len(text.encode()) < 30_000, n
        assert text.startswith("#"), n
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


# --------------------------------------------------------------------------- pump maps

@pytest.mark.parametrize("n, target", [(250, 0.762), (1000, 0.950), (3000, 0.972)])
def test_eta_pv_anchors(t, n, target):
    assert eta_p(t, 25.0, n) == pytest.approx(target, abs=0.003)


@pytest.mark.parametrize("n, dp_lo, dp_hi, eta_hi, eta_lo", [
    (250, 35.8, 50.3, 0.888, 0.848), (1000, 33.4, 47.9, 0.949, 0.940), (3000, 27.0, 41.5, 0.961, 0.958)])
def test_eta_rv_anchors(t, n, dp_lo, dp_hi, eta_hi, eta_lo):
    assert eta_r(t, dp_lo, n) == pytest.approx(eta_hi, abs=0.005)
    assert eta_r(t, dp_hi, n) == pytest.approx(eta_lo, abs=0.005)


def test_efficiency_ratio_below_1p05(t):
    """Section 3.2: p_p = 25 bar, p_r from the force balance (ranges interpolated in speed)."""
    speeds = np.array([250.0, 1000.0, 3000.0])
    pr_lo, pr_hi = np.array([35.8, 33.4, 27.0]), np.array([50.3, 47.9, 41.5])
    ratios = {}
    for n in np.linspace(250, 3000, 23):
        lo, hi = np.interp(n, speeds, pr_lo), np.interp(n, speeds, pr_hi)
        r = [eta_p(t, 25.0, n) / eta_r(t, pr, n) for pr in np.linspace(lo, hi, 8)]
        ratios[n] = (min(r), max(r))
        assert max(r) < 1.05
    assert ratios[3000.0][1] == pytest.approx(1.01, abs=0.01)
    assert ratios[250.0][0] == pytest.approx(0.86, abs=0.015)


@pytest.mark.parametrize("name", ["eta_piston_pump", "eta_rod_pump"])
def test_efficiency_bounds_monotone_and_low_speed(t, name):
    eta = getattr(t, name)
    assert np.all(eta >= 0.0) and np.all(eta <= 1.0)
    assert np.all(np.diff(eta, axis=1) <= 1e-12), "eta must not increase with dp"
    # at dp = 0 only the pressure-independent filling loss remains (a few %), and the slope
    # over the first grid cell is the laminar leakage alone: no steep drop near dp = 0, which
    # would damp the +2500 rpm linear model beyond the thesis' B_v+/M_eq (SPEC section 1)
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


def test_flow_imbalance_consistency(t):
    """Derived from table 5.1: the valve bleeds 2.12 l/min at -2500 rpm, 650 mm (factor 1.5 accepted)."""
    q = 1.225e-3 * eta_r(t, 61.4, 2500) - 1.1667e-3 * eta_p(t, 25.0, 2500) - 8.69e-6
    assert 3.53e-5 / 1.5 < q < 3.53e-5 * 1.5


# --------------------------------------------------------------------------- PDV

def test_pdv_zero_and_monotone(t):
    q = t.pdv_flow_m3_s
    assert np.all(q >= 0)
    assert np.all(q[0, :] == 0.0) and np.all(q[:, 0] == 0.0)
    assert np.all(np.diff(q, axis=0) >= 0) and np.all(np.diff(q, axis=1) >= 0)


def test_pdv_max_flow(t):
    assert t.pdv_flow_m3_s.max() == pytest.approx(34 * LPM, rel=0.01)
    assert pdv(t, 1.0, 25.0) == pytest.approx(34 * LPM, rel=0.02)


def test_pdv_anchor_2p12_lpm_at_30p5_percent(t):
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pdv(t, mid, 25.0) < 2.12 * LPM else (lo, mid)
    assert lo == pytest.approx(0.305, abs=0.02)


def test_pdv_pressure_compensated(t):
    for x in (0.2, 0.35, 0.6, 1.0):
        ref = pdv(t, x, 25.0)
        for dp in np.arange(20.0, 251.0, 10.0):
            assert pdv(t, x, dp) == pytest.approx(ref, rel=0.03)
        assert pdv(t, x, 5.0) < 0.9 * ref      # below the compensator the flow rises from 0


def test_pdv_flow_gain(t):
    xs = np.arange(0.35, 1.0001, 0.05)
    gains = np.diff([pdv(t, x, 25.0) for x in xs]) / 0.05
    np.testing.assert_allclose(gains, gains.mean(), rtol=0.05)
    low = (pdv(t, 0.25, 25.0) - pdv(t, 0.15, 25.0)) / 0.1
    assert low < 0.5 * gains.mean()


# --------------------------------------------------------------------------- spring CV

def test_spring_cv(t):
    dp, q = t.cv_spring_dp_grid_pa, t.cv_spring_flow_m3_s
    assert np.all(q[dp <= 2.5 * BAR + 1e-6] == 0.0)
    assert interp1(dp, q, 2.6 * BAR) > 0
    assert np.all(np.diff(q) >= 0)
    assert q[-1] >= 450 * LPM
    dp_450 = np.interp(450 * LPM, q[dp > 2.5 * BAR], dp[dp > 2.5 * BAR])
    assert 3.5 * BAR <= dp_450 <= 5.0 * BAR      # rises slightly: 2.5 bar -> ~4.5 bar


# --------------------------------------------------------------------------- equivalent mass

def _beta(p):
    e0, cad, patm, bf = 0.005, 1.4, 1e5, 5000e5
    eps = 1 / (((1 - e0) / e0) * (patm / p) ** (-1 / cad) + 1)
    return 1 / (1 / bf + eps * (1 / (cad * p) - 1 / bf))


TABLE_5_1 = [(0.100, 25, 55.7), (0.375, 25, 59.6), (0.650, 25, 63.9),
             (0.100, 5.1, 2.5), (0.375, 3.2, 2.5), (0.650, 2.5, 5.5),
             (0.100, 8.9, 2.5), (0.375, 6.9, 2.5), (0.650, 4.7, 2.5)]


def _wn(t, x, pp, pr):
    vp, vr = 6.2e-3 * x + 1.11e-3, 3.1e-3 * (0.863 - x) + 1.11e-3
    phi = _beta(pp * BAR) / vp + 0.25 * _beta(pr * BAR) / vr
    return np.sqrt(phi * 6.2e-3 ** 2 / meq(t, x))


def test_meq_anchors(t):
    assert meq(t, 0.05) == pytest.approx(802, rel=0.03)
    slope = (meq(t, 0.051) - meq(t, 0.049)) / 0.002
    assert slope == pytest.approx(-7.15e3, rel=0.10)
    assert 866 <= meq(t, 0.65) <= 872


def test_meq_u_shape(t):
    m, x = t.equivalent_mass_kg, t.position_grid_m
    assert np.all(m > 0)
    i = int(np.argmin(m))
    assert 0.2 < x[i] < 0.55
    assert np.all(np.diff(m[: i + 1]) < 0) and np.all(np.diff(m[i:]) > 0)
    assert m[0] > 1.5 * m[i] and m[-1] > 1.5 * m[i]


def test_natural_frequency_over_table_5_1(t):
    wn = {(x, pp): _wn(t, x, pp, pr) for x, pp, pr in TABLE_5_1}
    best = max(wn, key=wn.get)
    assert best[0] == 0.375
    assert wn[best] == pytest.approx(150, abs=10)
    assert min(wn.values()) == pytest.approx(50, abs=5)
    for pp_set in [(25, 25, 25), (5.1, 3.2, 2.5), (8.9, 6.9, 4.7)]:   # lowest at 650 mm for each speed
        vals = [wn[(x, p)] for x, p in zip((0.1, 0.375, 0.65), pp_set)]
        assert np.argmin(vals) == 2
    assert wn[(0.65, 25)] == pytest.approx(84.2, abs=1.0)     # G_s- natural frequency
    assert wn[(0.65, 4.7)] == pytest.approx(50.7, abs=1.0)    # G_s+: 8.07 Hz


# --------------------------------------------------------------------------- gravity

@pytest.mark.parametrize("x, f", [(0.0, 3.72e3), (0.1, 2.40e3), (0.375, 1.19e3), (0.65, -0.16e3), (0.75, -0.65e3)])
def test_gravity_anchors(t, x, f):
    assert fg(t, x) == pytest.approx(f, abs=100)


def test_gravity_shape(t):
    x, f = t.position_grid_m, t.gravity_force_n
    x0 = x[np.argmax(f < 0)]
    assert 0.55 < x0 < 0.65
    assert np.max(np.abs(np.diff(f, 2))) < 5.0      # smooth on the 1 mm grid
    # agrees with the printed eq. 2.21 over its usable first 150 mm
    c = [-5.69e-16, 1.88e-12, -2.54e-9, 1.80e-6, -7.22e-4, 0.16, -23.90, 3.72e3]
    for xm in np.linspace(0, 0.15, 16):
        assert fg(t, xm) == pytest.approx(np.polyval(c, xm * 1e3), abs=150)
