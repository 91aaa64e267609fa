"""Episode plot of the SvDP env for ``render_mode="rgb_array"``, fast enough for video.

Matplotlib (its Agg canvas, no pyplot state) draws only what does not move, once per set of
axis ranges: axes, ticks, labels, grid, legends, the pressure-limit line, and a sheet of
glyphs for the time readout. A frame is that background with the traces rasterised onto it
by numpy. :class:`TraceRenderer` keeps the traces drawn so far and adds only the rows
appended since its last frame, so a frame costs about the same at the start and at the end of
an episode (``benchmarks/render_speed.py``).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib import colors as mcolors
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from svdp_gym.constants import RAD_S_TO_RPM
from svdp_gym.plant.parameters import NOMINAL

HISTORY_COLUMNS = ("t_s", "position_m", "reference_position_m", "velocity_m_s", "reference_velocity_m_s",
                   "p_piston_pa", "p_rod_pa", "servo_speed_rad_s", "valve_spool")
"""Columns of the history rows the env records (SI units)."""

WIDTH_PX = 640
HEIGHT_PX = 480
FRAME_SHAPE = (HEIGHT_PX, WIDTH_PX, 3)
"""Every frame is a uint8 RGB array of this shape, the first (empty history) included."""

_DPI = 100
_PLOT_SCALES = np.array([1.0, 1e3, 1e3, 1e3, 1e3, 1e-5, 1e-5, RAD_S_TO_RPM, 100.0])
"""History column (SI) -> plot unit: s, mm, mm, mm/s, mm/s, bar, bar, rpm, %."""
_SPOOL_RANGE_PCT = (-5.0, 105.0)
_PRESSURE_AXIS_BAR = 100.0
"""Top of the pressure axis to start with: the loaded chamber holds the gravity load at up to
62 bar in negative motion (``python benchmarks/render_speed.py`` episode, conservative
baseline); a relief-valve peak (170 / 200 bar) makes the axis grow to 200 bar."""
_MAX_DOUBLINGS = 12
"""An axis grows by doubling its span up to 2**12 times; values beyond stay at the edge."""
_DASH_PX = (6.0, 4.0)
_READOUT_FONT_PT = 9.0
_READOUT_CELL_PX = (8, 14)  # (width, height) of one monospace glyph cell; 9 pt mono advances 7.5 px
_READOUT_CHARS = " 0123456789.-=ts"


@dataclass(frozen=True)
class PlotRanges:
    """Initial axis ranges of the four panels, in plot units (s, mm, mm/s, bar, rpm).

    Time stays fixed (a later point is drawn at the right edge). The other axes double
    their span on the side a value leaves them, so nothing is clipped; the valve spool
    axis is always -5 to 105 %.
    """

    time_s: tuple[float, float]
    position_mm: tuple[float, float]
    velocity_mm_s: tuple[float, float]
    pressure_bar: tuple[float, float]
    servo_rpm: tuple[float, float]

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"{field.name} must be a pair of numbers (low, high), got {value!r}") from exc
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"{field.name} must be finite with low < high, got {value!r}")
            object.__setattr__(self, field.name, (lo, hi))


def plot_ranges(duration_s: float, reference_velocity_m_s: np.ndarray, pressure_limit_bar: float,
                stroke_m: float = NOMINAL.stroke_m,
                servo_speed_limit_rad_s: float = NOMINAL.servo_speed_limit_rad_s) -> PlotRanges:
    """Ranges that fit an episode before it is run: its duration, the whole stroke, the
    reference velocity with 30 % of its peak as margin, 0 to 100 bar (or twice the pressure
    limit, if higher) and the servo limit with 10 % margin."""
    v_ref = np.asarray(reference_velocity_m_s, dtype=np.float64) * 1e3
    v_ref = v_ref[np.isfinite(v_ref)]
    peak = float(np.abs(v_ref).max()) if v_ref.size else 0.0
    margin = 0.3 * peak if peak > 0.0 else 100.0
    v_lo = min(float(v_ref.min()) if v_ref.size else 0.0, 0.0) - margin
    v_hi = max(float(v_ref.max()) if v_ref.size else 0.0, 0.0) + margin
    stroke_mm = stroke_m * 1e3
    servo_rpm = 1.1 * servo_speed_limit_rad_s * RAD_S_TO_RPM
    return PlotRanges(time_s=(0.0, duration_s), position_mm=(-0.02 * stroke_mm, 1.02 * stroke_mm),
                      velocity_mm_s=(v_lo, v_hi), pressure_bar=(0.0, max(_PRESSURE_AXIS_BAR, 2.0 * pressure_limit_bar)),
                      servo_rpm=(-servo_rpm, servo_rpm))


def _hex_rgb(color: str) -> np.ndarray:
    return np.array([round(255 * c) for c in mcolors.to_rgb(color)], dtype=np.uint8)


@dataclass(frozen=True)
class _Trace:
    column: int
    panel: str  # which axes map: position, velocity, pressure, servo, spool
    color: str
    label: str
    dashed: bool = False


_TRACES = (
    _Trace(2, "position", "0.55", "reference", dashed=True),
    _Trace(1, "position", "C0", "piston"),
    _Trace(4, "velocity", "0.55", "reference", dashed=True),
    _Trace(3, "velocity", "C0", "piston"),
    _Trace(5, "pressure", "C3", "$p_p$ piston side"),
    _Trace(6, "pressure", "C2", "$p_r$ rod side"),
    _Trace(7, "servo", "C1", "servo speed"),
    _Trace(8, "spool", "C4", "valve spool"),
)
_PANELS = ("position", "velocity", "pressure", "servo", "spool")
_GROWING_COLUMNS = {1: "position_mm", 2: "position_mm", 3: "velocity_mm_s", 4: "velocity_mm_s",
                    5: "pressure_bar", 6: "pressure_bar", 7: "servo_rpm"}


def _grow(limits: tuple[float, float], low: float, high: float) -> tuple[float, float]:
    """``limits`` with each side moved out by whole spans until [low, high] fits (capped)."""
    lo, hi = limits
    span = hi - lo
    if high > hi:
        hi += span * (2.0 ** min(math.ceil(math.log2((high - lo) / span)), _MAX_DOUBLINGS) - 1.0)
    if low < lo:
        lo -= span * (2.0 ** min(math.ceil(math.log2((hi - low) / span)), _MAX_DOUBLINGS) - 1.0)
    return lo, hi


def _fit(ranges: PlotRanges, data: np.ndarray) -> PlotRanges:
    """``ranges`` grown to hold the finite values of ``data`` (history rows in plot units)."""
    grown = {}
    for column, name in _GROWING_COLUMNS.items():
        values = data[:, column]
        values = values[np.isfinite(values)]
        if values.size:
            current = grown.get(name, getattr(ranges, name))
            grown[name] = _grow(current, float(values.min()), float(values.max()))
    return dataclasses.replace(ranges, **grown) if grown else ranges


class _Background:
    """The static image of one set of ranges, with the data -> pixel map of every panel."""

    def __init__(self, ranges: PlotRanges, pressure_limit_bar: float) -> None:
        fig = Figure(figsize=(WIDTH_PX / _DPI, HEIGHT_PX / _DPI), dpi=_DPI, facecolor="white")
        canvas = FigureCanvasAgg(fig)
        fig.subplots_adjust(left=0.105, right=0.76, bottom=0.085, top=0.945, hspace=0.16)
        ax_x, ax_v, ax_p, ax_u = fig.subplots(4, 1, sharex=True)
        ax_s = ax_u.twinx()
        axes = {"position": ax_x, "velocity": ax_v, "pressure": ax_p, "servo": ax_u, "spool": ax_s}
        ax_x.set_ylim(*ranges.position_mm)
        ax_v.set_ylim(*ranges.velocity_mm_s)
        ax_p.set_ylim(*ranges.pressure_bar)
        ax_u.set_ylim(*ranges.servo_rpm)
        ax_s.set_ylim(*_SPOOL_RANGE_PCT)
        ax_u.set_xlim(*ranges.time_s)
        ax_x.set_ylabel("position [mm]")
        ax_v.set_ylabel("velocity [mm/s]")
        ax_p.set_ylabel("pressure [bar]")
        ax_u.set_ylabel("servo [rpm]")
        ax_s.set_ylabel("spool [%]")
        ax_u.set_xlabel("time [s]")
        limit_line = ax_p.axhline(pressure_limit_bar, color="k", lw=1.0, ls=":", label=f"{pressure_limit_bar:g} bar limit")
        for ax in axes.values():
            ax.tick_params(labelsize=7)
            ax.yaxis.label.set_size(8)
        ax_u.xaxis.label.set_size(8)
        for ax in (ax_x, ax_v, ax_p, ax_u):
            ax.grid(True, lw=0.4, alpha=0.6)
        handles = {name: [] for name in axes}
        for trace in _TRACES:
            handles[trace.panel].append(Line2D([], [], color=trace.color, lw=1.5, ls="--" if trace.dashed else "-",
                                               label=trace.label))
        handles["pressure"].append(limit_line)
        legend_style = dict(loc="upper left", fontsize=7, frameon=False, handlelength=1.8, borderaxespad=0.0)
        for name, ax in (("position", ax_x), ("velocity", ax_v), ("pressure", ax_p)):
            ax.legend(handles=handles[name], bbox_to_anchor=(1.02, 1.0), **legend_style)
        ax_u.legend(handles=handles["servo"] + handles["spool"], bbox_to_anchor=(1.125, 1.0), **legend_style)
        fig.text(0.105, 1.0 - 4.0 / HEIGHT_PX, "SvDP", fontsize=9, fontweight="bold", va="top")
        canvas.draw()
        self.image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        self.ranges = ranges
        # Pixel = gain * value + offset (linear axes); display y counts up from the bottom.
        t0, t1 = ranges.time_s
        self.maps = {}
        self.rects = {}
        for name, ax in axes.items():
            lo, hi = ax.get_ylim()
            (c0, y0), (c1, y1) = ax.transData.transform([(t0, lo), (t1, hi)])
            col_gain = (c1 - c0) / (t1 - t0)
            row_gain = -(y1 - y0) / (hi - lo)
            self.maps[name] = (col_gain, c0 - col_gain * t0, row_gain, (HEIGHT_PX - y0) - row_gain * lo)
            # Inside the spines, leaving one pixel for the line width.
            self.rects[name] = (math.ceil(c0) + 1, math.floor(c1) - 2, math.ceil(HEIGHT_PX - y1) + 1,
                                math.floor(HEIGHT_PX - y0) - 2)
        cell_w, cell_h = _READOUT_CELL_PX
        self.readout_origin = (2, (WIDTH_PX - 12 * cell_w) // 2)  # (row, col) of "t = 12.345 s"


def _glyphs() -> dict[str, np.ndarray]:
    """Cell images (cell_h, cell_w, 3) of the readout characters, black on white."""
    cell_w, cell_h = _READOUT_CELL_PX
    width = cell_w * len(_READOUT_CHARS)
    fig = Figure(figsize=(width / _DPI, cell_h / _DPI), dpi=_DPI, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    for i, char in enumerate(_READOUT_CHARS):
        fig.text((i + 0.5) * cell_w / width, 3.0 / cell_h, char, family="DejaVu Sans Mono",
                 fontsize=_READOUT_FONT_PT, ha="center", va="baseline")
    canvas.draw()
    sheet = np.asarray(canvas.buffer_rgba())[:, :, :3]
    return {char: sheet[:, i * cell_w:(i + 1) * cell_w].copy() for i, char in enumerate(_READOUT_CHARS)}


def _draw_polyline(image: np.ndarray, cols: np.ndarray, rows: np.ndarray, color: np.ndarray,
                   rect: tuple[int, int, int, int], dash_phase: float | None) -> float | None:
    """Draw the polyline through pixel points (cols, rows), about 2 px wide, clamped to
    ``rect`` = (col_min, col_max, row_min, row_max). Segments with a non-finite end are
    skipped. ``dash_phase``: arc length (px) already drawn of a dashed line, None for solid;
    returns the phase after this polyline."""
    col_min, col_max, row_min, row_max = rect
    finite = np.isfinite(cols) & np.isfinite(rows)
    cols = np.clip(np.where(finite, cols, col_min), col_min, col_max)
    rows = np.clip(np.where(finite, rows, row_min), row_min, row_max)
    d_col = np.diff(cols)
    d_row = np.diff(rows)
    drawn = finite[:-1] & finite[1:]
    samples = np.where(drawn, np.maximum(np.ceil(np.maximum(np.abs(d_col), np.abs(d_row))), 1.0), 0.0).astype(np.intp)
    segment = np.repeat(np.arange(samples.size), samples)
    first_sample = np.cumsum(samples) - samples
    fraction = (np.arange(segment.size) - first_sample[segment]) / samples[segment]
    c = cols[segment] + fraction * d_col[segment]
    r = rows[segment] + fraction * d_row[segment]
    if finite[-1]:  # the end point itself (each segment covers [start, end))
        c = np.append(c, cols[-1])
        r = np.append(r, rows[-1])
    if dash_phase is not None:
        length = np.hypot(d_col, d_row) * drawn
        start_length = dash_phase + np.cumsum(length) - length
        arc = start_length[segment] + fraction * length[segment]
        if finite[-1]:
            arc = np.append(arc, dash_phase + length.sum())
        on, off = _DASH_PX
        keep = np.mod(arc, on + off) < on
        c, r = c[keep], r[keep]
        dash_phase = dash_phase + float(length.sum())
    ci = c.astype(np.intp)  # pixel i spans [i, i + 1), as in matplotlib's display coordinates
    ri = r.astype(np.intp)
    image[ri, ci] = color
    image[ri + 1, ci] = color
    image[ri, ci + 1] = color
    return dash_phase


class TraceRenderer:
    """Frames of one env's episode plot; each env keeps its own (no shared state).

    :meth:`render` takes the whole history each time. Rows appended since the previous
    call are drawn onto the kept image; a history that is not the previous one extended
    (a new episode, other ranges, a rewritten row, detected by the first row and the last
    row drawn) is redrawn from the background, which is cached per range set.
    """

    _MAX_BACKGROUNDS = 8

    def __init__(self, pressure_limit_bar: float) -> None:
        if isinstance(pressure_limit_bar, (bool, np.bool_)) or not isinstance(pressure_limit_bar, (int, float, np.integer, np.floating)):
            raise TypeError(f"pressure_limit_bar must be a real number, got {type(pressure_limit_bar).__name__}")
        if not math.isfinite(pressure_limit_bar) or pressure_limit_bar <= 0:
            raise ValueError(f"pressure_limit_bar must be a finite number > 0, got {pressure_limit_bar!r}")
        self.pressure_limit_bar = float(pressure_limit_bar)
        self._backgrounds: dict[PlotRanges, _Background] = {}
        self._glyph_cells = _glyphs()
        self._colors = [_hex_rgb(trace.color) for trace in _TRACES]
        self._requested: PlotRanges | None = None
        self._background: _Background | None = None
        self._image: np.ndarray | None = None
        self._drawn = 0
        self._first_row: tuple[float, ...] | None = None
        self._last_row: tuple[float, ...] | None = None
        self._dash_phases: list[float | None] = []
        self._time_s = 0.0

    def render(self, history: Sequence[Sequence[float]] | np.ndarray, ranges: PlotRanges) -> np.ndarray:
        """RGB frame, shape :data:`FRAME_SHAPE`, uint8, of ``history`` (rows of
        :data:`HISTORY_COLUMNS`, SI units; may be empty) on axes starting at ``ranges``.

        Panels: position and reference (mm); velocity and reference (mm/s); chamber pressures
        (bar) with the pressure-limit line; servo speed (rpm) and valve spool opening (%).
        The top line reads the time of the last row.
        """
        if not isinstance(ranges, PlotRanges):
            raise TypeError(f"ranges must be a PlotRanges, got {type(ranges).__name__}")
        n = len(history)
        drawn = self._drawn
        extends = (ranges == self._requested and 0 < drawn <= n
                   and _row(history[0]) == self._first_row and _row(history[drawn - 1]) == self._last_row)
        if not extends:
            self._redraw(_as_rows(history[:]), ranges)
        elif n > drawn:
            new = _as_rows(history[drawn - 1:]) * _PLOT_SCALES
            background = self._background
            if _fit(background.ranges, new) != background.ranges:
                self._redraw(_as_rows(history[:]), ranges)
            else:
                self._draw_rows(new)
                self._drawn = n
                self._last_row = _row(history[n - 1])
        frame = self._image.copy()
        self._draw_readout(frame)
        return frame

    def pixel(self, panel: str, time_s: float, value: float) -> tuple[float, float]:
        """(row, col) in the last frame of ``value`` (plot units: mm, mm/s, bar, rpm, %) at
        ``time_s`` on ``panel`` (one of position, velocity, pressure, servo, spool); pixel
        (i, j) spans rows [i, i + 1) and columns [j, j + 1)."""
        if panel not in _PANELS:
            raise ValueError(f"panel must be one of {_PANELS}, got {panel!r}")
        if self._background is None:
            raise RuntimeError("pixel() needs a rendered frame: call render() first")
        col_gain, col_offset, row_gain, row_offset = self._background.maps[panel]
        return row_gain * value + row_offset, col_gain * time_s + col_offset

    # ------------------------------------------------------------------ helpers
    def _redraw(self, rows: np.ndarray, ranges: PlotRanges) -> None:
        data = rows * _PLOT_SCALES
        fitted = _fit(ranges, data)
        background = self._backgrounds.get(fitted)
        if background is None:
            if len(self._backgrounds) >= self._MAX_BACKGROUNDS:
                self._backgrounds.pop(next(iter(self._backgrounds)))
            background = self._backgrounds[fitted] = _Background(fitted, self.pressure_limit_bar)
        self._background = background
        self._requested = ranges
        self._image = background.image.copy()
        self._dash_phases = [0.0 if trace.dashed else None for trace in _TRACES]
        self._drawn = len(rows)
        self._first_row = tuple(rows[0].tolist()) if len(rows) else None
        self._last_row = tuple(rows[-1].tolist()) if len(rows) else None
        self._time_s = 0.0
        if len(rows):
            self._draw_rows(data)

    def _draw_rows(self, data: np.ndarray) -> None:
        """Draw rows (plot units); the first row is the end of what is drawn already, if any."""
        background = self._background
        t = data[:, 0]
        for i, trace in enumerate(_TRACES):
            col_gain, col_offset, row_gain, row_offset = background.maps[trace.panel]
            cols = col_gain * t + col_offset
            rows = row_gain * data[:, trace.column] + row_offset
            self._dash_phases[i] = _draw_polyline(self._image, cols, rows, self._colors[i],
                                                  background.rects[trace.panel], self._dash_phases[i])
        self._time_s = float(t[-1])

    def _draw_readout(self, frame: np.ndarray) -> None:
        text = f"t = {self._time_s:6.3f} s" if math.isfinite(self._time_s) else "t =   -    s"
        cell_w, cell_h = _READOUT_CELL_PX
        row, col = self._background.readout_origin
        for i, char in enumerate(text[:(WIDTH_PX - col) // cell_w]):
            frame[row:row + cell_h, col + i * cell_w:col + (i + 1) * cell_w] = self._glyph_cells.get(char, self._glyph_cells[" "])


def _row(row: Sequence[float]) -> tuple[float, ...]:
    return tuple(float(v) for v in row)


def _as_rows(history: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """History rows as a float array of shape (n, len(HISTORY_COLUMNS)); n may be 0."""
    try:
        rows = np.asarray(history, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"history must be rows of {len(HISTORY_COLUMNS)} numbers ({', '.join(HISTORY_COLUMNS)})") from exc
    if rows.size == 0:
        return np.zeros((0, len(HISTORY_COLUMNS)))
    if rows.ndim != 2 or rows.shape[1] != len(HISTORY_COLUMNS):
        raise ValueError(f"history must have shape (n, {len(HISTORY_COLUMNS)}), got {rows.shape}")
    return rows


def render_history(history: np.ndarray, pressure_limit_bar: float, ranges: PlotRanges | None = None) -> np.ndarray:
    """One frame of ``history`` from scratch (a new :class:`TraceRenderer`, about 0.2 s).

    ``ranges`` default: :func:`plot_ranges` for the history's own time span and reference
    velocity, nominal stroke and servo limit.
    """
    rows = _as_rows(history)
    if ranges is None:
        t = rows[:, 0][np.isfinite(rows[:, 0])]
        t0 = float(t.min()) if t.size else 0.0
        t1 = max(float(t.max()) if t.size else 0.0, t0 + 1e-3)
        ranges = dataclasses.replace(plot_ranges(1.0, rows[:, 4], pressure_limit_bar), time_s=(t0, t1))
    return TraceRenderer(pressure_limit_bar).render(rows, ranges)
