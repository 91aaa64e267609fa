"""Lookup tables of the SvDP model (reconstructions of thesis figures 2.3-2.6, 2.9).

The CSV files in ``svdp_gym/plant/data`` are written by ``tools/build_tables.py``;
``svdp_gym/plant/data/README.md`` documents how each was built and which thesis
anchors it meets, ``docs/model.md`` where the anchors come from.  All values are SI.  The thesis interpolates its tables
linearly, and so does this module (the numba plant has its own kernels that
rely on the grids being uniform and starting at 0).

Conventions
-----------
Pump volumetric efficiencies ``eta_piston_pump`` (28 cc/rev) and
``eta_rod_pump`` (14.7 cc/rev), shape (n_speed, n_dp):
    indexed by |shaft speed| [rad/s] (0..3000 rpm) and by |pressure difference
    across the pump| [Pa] (0..250 bar).  Section 3.2 of the thesis looks the
    maps up with the chamber pressure itself (p_p = 25 bar -> eta_pv), which
    equals the pressure difference when the pump's other port is at tank
    pressure; the plant should pass |p_chamber - p_pump_side|.  The pump flow
    is Q = D * eta * omega (eq. 2.16).  Below 250 rpm (no data) the 250 rpm
    row is held, so Q goes to 0 linearly with omega.  Values in [0, 1],
    non-increasing in dp; eta(dp = 0) < 1 by a pressure-independent filling
    loss of 0.7-3.3 %.
PDV flow ``pdv_flow_m3_s``, shape (n_x, n_pdp):
    static flow 2 -> 1 [m^3/s] vs spool position (0..1, fraction of full
    opening) and pressure drop across the valve [Pa].  >= 0, exactly 0 at
    x = 0 and at dp = 0, non-decreasing in both; 34 l/min at full opening.
Spring check valve ``cv_spring_flow_m3_s``, shape (n_cv,):
    static flow [m^3/s] vs pressure drop across the valve [Pa]; 0 up to the
    2.5 bar cracking pressure ``cv_spring_crack_pa`` (read from the table, so a
    plant with another p_spring can shift the curve), 450 l/min at 4.5 bar;
    clamped beyond the grid.
Equivalent mass ``equivalent_mass_kg`` and gravity load ``gravity_force_n``,
shape (n_pos,):
    vs piston position x_p [m], 0 .. 0.863 m.  F_g > 0 pushes against positive
    (extending) motion: it enters eq. 2.1 as F_ext on the left-hand side,
    M_eq xdd + B_v xd + F_c + F_g = A_p p_p - A_r p_r.

Interpolation is clamped at the grid ends (``interp1``, ``interp2``).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np

__all__ = ["LookupTables", "load_tables", "interp1", "interp2"]


@dataclass(frozen=True)
class LookupTables:
    """All grids uniform and increasing, starting at 0 (lets the numba plant index in O(1))."""

    pump_speed_grid_rad_s: np.ndarray   # (n_speed,) |shaft speed|, 0 .. 3000 rpm in rad/s
    pump_dp_grid_pa: np.ndarray         # (n_dp,) |pressure difference across pump|, 0 .. 250 bar in Pa
    eta_piston_pump: np.ndarray         # (n_speed, n_dp) volumetric efficiency of the 28 cc pump, 0..1
    eta_rod_pump: np.ndarray            # (n_speed, n_dp) of the 14.7 cc pump
    pdv_spool_grid: np.ndarray          # (n_x,) spool position 0 .. 1
    pdv_dp_grid_pa: np.ndarray          # (n_pdp,) pressure drop 0 .. >=250 bar, Pa
    pdv_flow_m3_s: np.ndarray           # (n_x, n_pdp) flow 2->1, m^3/s, >= 0
    cv_spring_dp_grid_pa: np.ndarray    # (n_cv,) pressure drop across the spring CV, Pa
    cv_spring_flow_m3_s: np.ndarray     # (n_cv,) static flow through the spring CV, m^3/s
    position_grid_m: np.ndarray         # (n_pos,) 0 .. 0.863 m
    equivalent_mass_kg: np.ndarray      # (n_pos,) M_eq(x_p)
    gravity_force_n: np.ndarray         # (n_pos,) F_g(x_p), positive = pushing against positive motion
    cv_spring_crack_pa: float           # largest tabulated pressure drop with zero spring CV flow


def _read_lines(name: str) -> list[str]:
    text = (resources.files("svdp_gym.plant") / "data" / name).read_text(encoding="utf-8")
    return [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]


def _uniform(grid: np.ndarray, name: str) -> np.ndarray:
    """Check the grid is uniform, increasing and starts at 0; return an exact linspace."""
    grid = np.asarray(grid, float)
    if grid.ndim != 1 or grid.size < 2:
        raise ValueError(f"{name}: grid must be 1-D with at least 2 points")
    step = np.diff(grid)
    if grid[0] != 0.0 or np.any(step <= 0) or np.max(np.abs(step - step.mean())) > 1e-6 * step.mean():
        raise ValueError(f"{name}: grid must be uniform, increasing and start at 0")
    out = np.linspace(0.0, grid[-1], grid.size)
    out.setflags(write=False)
    return out


def _frozen(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _read_2d(name: str):
    lines = _read_lines(name)
    grid_b = np.array([float(v) for v in lines[0].split(",")[1:]])
    body = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    grid_a = body[:, 0]
    values = body[:, 1:]
    if values.shape != (grid_a.size, grid_b.size):
        raise ValueError(f"{name}: malformed table")
    return _uniform(grid_a, name), _uniform(grid_b, name), _frozen(values)


def _read_1d(name: str):
    lines = _read_lines(name)
    body = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return _uniform(body[:, 0], name), _frozen(body[:, 1])


@functools.lru_cache(maxsize=None)
def load_tables() -> LookupTables:
    """Read all tables from the package data (cached; arrays are read-only)."""
    n_p, dp_p, eta_p = _read_2d("eta_piston_pump.csv")
    n_r, dp_r, eta_r = _read_2d("eta_rod_pump.csv")
    if not (np.array_equal(n_p, n_r) and np.array_equal(dp_p, dp_r)):
        raise ValueError("the two pump maps must share their grids")
    x_v, dp_v, q_v = _read_2d("pdv_flow.csv")
    dp_cv, q_cv = _read_1d("cv_spring_flow.csv")
    closed = np.flatnonzero(q_cv == 0.0)
    if closed.size == 0 or closed[0] != 0 or np.any(np.diff(closed) != 1) or closed[-1] == q_cv.size - 1:
        raise ValueError("cv_spring_flow.csv: the flow must be 0 from dp = 0 up to the cracking pressure, then > 0")
    x_m, meq = _read_1d("equivalent_mass.csv")
    x_g, fg = _read_1d("gravity_force.csv")
    if not np.array_equal(x_m, x_g):
        raise ValueError("M_eq and F_g must share their position grid")
    return LookupTables(
        pump_speed_grid_rad_s=n_p, pump_dp_grid_pa=dp_p,
        eta_piston_pump=eta_p, eta_rod_pump=eta_r,
        pdv_spool_grid=x_v, pdv_dp_grid_pa=dp_v, pdv_flow_m3_s=q_v,
        cv_spring_dp_grid_pa=dp_cv, cv_spring_flow_m3_s=q_cv,
        position_grid_m=x_m, equivalent_mass_kg=meq, gravity_force_n=fg,
        cv_spring_crack_pa=float(dp_cv[closed[-1]]),
    )


def _locate(grid: np.ndarray, x: float):
    """Index i and weight t in [0, 1] of x on a uniform grid, clamped.

    A NaN x gives t = NaN, so NaN propagates to the result."""
    n = grid.size
    step = (grid[-1] - grid[0]) / (n - 1)
    s = (float(x) - grid[0]) / step
    if s != s:
        return 0, float("nan")
    if s <= 0.0:
        return 0, 0.0
    if s >= n - 1:
        return n - 2, 1.0
    i = int(s)
    return i, s - i


def interp1(grid, values, x) -> float:
    """Linear interpolation on a uniform grid, clamped at the ends."""
    grid = np.asarray(grid)
    values = np.asarray(values)
    i, t = _locate(grid, x)
    return float(values[i] + t * (values[i + 1] - values[i]))


def interp2(grid_a, grid_b, values, a, b) -> float:
    """Bilinear interpolation on uniform grids (values[i_a, i_b]), clamped."""
    grid_a = np.asarray(grid_a)
    grid_b = np.asarray(grid_b)
    values = np.asarray(values)
    i, t = _locate(grid_a, a)
    j, u = _locate(grid_b, b)
    v00 = values[i, j]
    v01 = values[i, j + 1]
    v10 = values[i + 1, j]
    v11 = values[i + 1, j + 1]
    return float((1 - t) * ((1 - u) * v00 + u * v01) + t * ((1 - u) * v10 + u * v11))
