"""Episode plot of the SvDP env for ``render_mode="rgb_array"``.

Matplotlib's Agg canvas is used directly (``matplotlib.figure.Figure`` + ``FigureCanvasAgg``),
so rendering touches no pyplot global state and works in worker processes without a display.
"""
from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

HISTORY_COLUMNS = ("t_s", "position_m", "reference_position_m", "velocity_m_s", "reference_velocity_m_s",
                   "p_piston_pa", "p_rod_pa", "servo_speed_rad_s", "valve_spool")
"""Columns of the history rows the env records (SI units)."""

WIDTH_PX = 720
HEIGHT_PX = 720
_DPI = 100


def render_history(history: np.ndarray, pressure_limit_bar: float) -> np.ndarray:
    """RGB image (HEIGHT_PX, WIDTH_PX, 3) uint8 of an episode so far.

    ``history``: shape (n, 9), one row per control period, columns :data:`HISTORY_COLUMNS`
    (n = 0 gives empty axes). Panels: position and reference (mm); velocity and reference
    (mm/s); chamber pressures (bar) with the ``pressure_limit_bar`` line; servo speed (rpm)
    and valve spool opening (%).
    """
    h = np.asarray(history, dtype=np.float64)
    if h.size == 0:
        h = np.zeros((0, len(HISTORY_COLUMNS)))
    if h.ndim != 2 or h.shape[1] != len(HISTORY_COLUMNS):
        raise ValueError(f"history must have shape (n, {len(HISTORY_COLUMNS)}), got {h.shape}")
    limit = float(pressure_limit_bar)
    if not math.isfinite(limit):
        raise ValueError(f"pressure_limit_bar must be finite, got {pressure_limit_bar}")
    t, x, x_ref, v, v_ref, p_p, p_r, speed, spool = h.T

    fig = Figure(figsize=(WIDTH_PX / _DPI, HEIGHT_PX / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    ax_x, ax_v, ax_p, ax_u = axes

    ax_x.plot(t, x_ref * 1e3, color="0.55", lw=1.2, ls="--", label="reference")
    ax_x.plot(t, x * 1e3, color="C0", lw=1.2, label="piston")
    ax_x.set_ylabel("position [mm]")

    ax_v.plot(t, v_ref * 1e3, color="0.55", lw=1.2, ls="--", label="reference")
    ax_v.plot(t, v * 1e3, color="C0", lw=1.0, label="piston")
    ax_v.set_ylabel("velocity [mm/s]")

    ax_p.plot(t, p_p * 1e-5, color="C3", lw=1.0, label="$p_p$ piston side")
    ax_p.plot(t, p_r * 1e-5, color="C2", lw=1.0, label="$p_r$ rod side")
    ax_p.axhline(limit, color="k", lw=1.0, ls=":", label=f"{limit:g} bar limit")
    ax_p.set_ylabel("pressure [bar]")

    ax_u.plot(t, speed * (60.0 / (2.0 * math.pi)), color="C1", lw=1.0, label="servo speed")
    ax_u.set_ylabel("servo [rpm]")
    ax_s = ax_u.twinx()
    ax_s.plot(t, spool * 100.0, color="C4", lw=1.0, label="valve spool")
    ax_s.set_ylabel("spool [%]")
    ax_s.set_ylim(-5.0, 105.0)
    ax_u.set_xlabel("time [s]")

    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax_s.legend(loc="lower right", fontsize=7, framealpha=0.8)
    if t.size:
        ax_u.set_xlim(float(t[0]), max(float(t[-1]), float(t[0]) + 1e-3))
    title = f"SvDP   t = {float(t[-1]) if t.size else 0.0:.3f} s"
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(pad=0.6, h_pad=0.3)

    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    return image
