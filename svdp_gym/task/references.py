"""A seeded distribution of reference motions for training, and the builders the benchmark uses.

The thesis evaluates on four fixed trajectories (chapter 4); an agent trained on one of them
can memorise it. :func:`draw` gives every episode a new reference from documented ranges
(:class:`ReferenceRanges`), using only the generator it is handed, so that the env's
``reset(seed=s)`` (which passes ``self.np_random``) reproduces the episode exactly.

Families, mixed with given probabilities (in the manner of a switched reference generator):

* direction +1 / -1: one **stroke** in that direction: rest, accelerate, cruise, decelerate,
  dwell. ``quintic`` strokes blend the velocity along the 5th-order smoothstep of
  :mod:`svdp_gym.task.trajectories` (continuous velocity and acceleration); ``ramp`` strokes step
  it (reported acceleration 0, as for the thesis ramps).
* direction 0 (both directions): a **multi_segment** motion (2-5 strokes of alternating
  sign, each with its own length and speed, dwells between them) or a **sinusoid**
  ``x = c - s A cos(2 pi f t)`` over whole cycles (starts and ends at rest at c - s A;
  velocity continuous, acceleration steps by A (2 pi f)^2 at its start and end).

Every position stays at least ``end_margin_m`` (5 mm) from the end stops at 0 and L_c, and
every speed at or below :func:`speed_limit_m_s` of its direction. The evaluation window of a
drawn or built reference is the whole trajectory (rest and dwells included: settling counts).
Each Trajectory's ``description`` holds the drawn values (family, start_m, end_m, speed_m_s,
...) in plain Python types, for logs and the env's reset info.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.task.trajectories import (
    KINDS,
    Trajectory,
    _smoothstep,
    _smoothstep_integral,
    _smoothstep_rate,
)

SPEED_MARGIN = 0.9
"""Fraction of the ideal pump-flow speed bound a reference may use (see :func:`speed_limit_m_s`)."""


def speed_limit_m_s(direction: int, params: SvdpParameters = NOMINAL, margin: float = SPEED_MARGIN) -> float:
    """Highest reference speed (m/s, > 0) that the pumps can deliver in ``direction``, times ``margin``.

    Pump flow is Q = D eta omega (eq. 2.16), with eta <= 1 and |omega| <= the servo limit.
    Positive motion: the 28 cc pump fills the piston chamber, A_p v = D_p eta_p omega, so
    v+ <= omega_max D_p / (2 pi A_p) = 225.8 mm/s nominal (the rod-side pump, which draws
    more than the annulus releases, only lets the rod pressure fall to the floor). Negative
    motion: the 14.7 cc pump fills the annulus, A_r |v| = D_r eta_r |omega|, so |v-| <=
    omega_max D_r / (2 pi A_r) = 237.1 mm/s (the piston chamber's surplus over the 28 cc
    pump is what the valve bleeds). The 90 % default covers the volumetric efficiency at full
    speed (97 % / 96 % at 25-40 bar, figures 2.5 and 2.6, +-2 % when randomised) and leaves a few per cent of
    servo headroom for feedback: 203.2 / 213.4 mm/s. Direction 0 (both) gives the smaller.
    """
    d = _check_direction(direction, (-1, 0, 1))
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 < margin <= 1.0:
        raise ValueError(f"margin must be in (0, 1], got {margin!r}")
    rev_s = params.servo_speed_limit_rad_s / (2.0 * math.pi)
    positive = rev_s * params.displacement_piston_m3_rev / params.piston_area_m2
    negative = rev_s * params.displacement_rod_m3_rev / params.rod_area_m2
    bound = positive if d > 0 else (negative if d < 0 else min(positive, negative))
    return float(margin) * bound


@dataclass(frozen=True)
class ReferenceRanges:
    """Ranges of :func:`draw`; every value is drawn uniformly from its (low, high) range.

    Why these ranges:

    * ``end_margin_m`` 5 mm: references use the whole stroke L_c = 863 mm but never come
      nearer an end stop than this (the env ends the episode 0.1 mm from a stop), where the
      thesis kept 100 mm (chapter 4) to stay in its tested range.
    * ``min_stroke_m`` 50 mm: shorter moves hardly leave the blend; 50 mm at 20 mm/s is
      already a 2.5 s stroke.
    * ``min_speed_m_s`` 20 mm/s up to :func:`speed_limit_m_s` x ``speed_margin`` (90 %):
      from creeping (at 500 rpm, about 38 mm/s, the lab pressure stayed below 25 bar,
      figure 4.2) to what the pumps can just deliver; the thesis' 187.5 mm/s is inside in
      both directions.
    * ``blend_time_s`` 0.2-1.5 s around the thesis' 0.8 s: peak acceleration 15/8 v / T up
      to 2.0 m/s^2 at the top speed (the thesis' quintic: 0.44 m/s^2). A stroke too short to
      reach its speed within 2 blends gets the longest blend it can (length / speed).
    * ``initial_rest_s`` 0.2-1.5 s (thesis 1 s) and ``final_dwell_s`` 0.5-2 s (thesis 1 s
      at the far end): the start and the settling after the stroke both count.
    * ``stroke_families``: quintic 70 %, ramp 30 %: mostly trackable references, some
      velocity steps like the thesis ramps (chapter 4.2).
    * ``full_families``: multi-segment 60 %, sinusoid 40 %.
    * ``segments`` 2-5 strokes of alternating sign with ``segment_dwell_s`` 0.2-1.5 s between.
    * sinusoid: ``amplitude_m`` 20-300 mm (at most what the lowest frequency allows),
      ``frequency_hz`` 0.1-1 Hz (the top lowered so that the peak speed A 2 pi f stays
      within the smaller of the two limits), 1-4 ``cycles`` but at most ``max_periodic_s``
      12 s of motion (one cycle at least); peak acceleration A (2 pi f)^2 <= 1.3 m/s^2
      (203 mm/s times 2 pi rad/s).
    """

    end_margin_m: float = 0.005
    min_stroke_m: float = 0.05
    min_speed_m_s: float = 0.02
    speed_margin: float = SPEED_MARGIN
    blend_time_s: tuple[float, float] = (0.2, 1.5)
    initial_rest_s: tuple[float, float] = (0.2, 1.5)
    final_dwell_s: tuple[float, float] = (0.5, 2.0)
    stroke_families: tuple[tuple[str, float], ...] = (("quintic", 0.7), ("ramp", 0.3))
    full_families: tuple[tuple[str, float], ...] = (("multi_segment", 0.6), ("sinusoid", 0.4))
    segments: tuple[int, int] = (2, 5)
    segment_dwell_s: tuple[float, float] = (0.2, 1.5)
    amplitude_m: tuple[float, float] = (0.02, 0.3)
    frequency_hz: tuple[float, float] = (0.1, 1.0)
    cycles: tuple[int, int] = (1, 4)
    max_periodic_s: float = 12.0

    def __post_init__(self) -> None:
        stroke = NOMINAL.stroke_m
        _positive("end_margin_m", self.end_margin_m)
        _positive("min_stroke_m", self.min_stroke_m)
        if 2.0 * self.end_margin_m + self.min_stroke_m > stroke:
            raise ValueError(f"2 end_margin_m + min_stroke_m must fit in the stroke {stroke} m")
        _positive("min_speed_m_s", self.min_speed_m_s)
        if not 0.0 < self.speed_margin <= 1.0:
            raise ValueError(f"speed_margin must be in (0, 1], got {self.speed_margin}")
        if self.min_speed_m_s >= speed_limit_m_s(0, margin=self.speed_margin):
            raise ValueError(f"min_speed_m_s must be below {speed_limit_m_s(0, margin=self.speed_margin)} m/s")
        for name in ("blend_time_s", "initial_rest_s", "final_dwell_s", "segment_dwell_s", "amplitude_m", "frequency_hz"):
            _interval(name, getattr(self, name))
        for name in ("segments", "cycles"):
            lo, hi = _interval(name, getattr(self, name))
            if lo != int(lo) or hi != int(hi) or lo < 1 or (name == "segments" and lo < 2):
                raise ValueError(f"{name} must be integers (segments >= 2, cycles >= 1), got {getattr(self, name)}")
        if 2.0 * self.amplitude_m[0] + 2.0 * self.end_margin_m > stroke:
            raise ValueError("amplitude_m's low end does not fit in the stroke")
        if self.amplitude_m[0] * 2.0 * math.pi * self.frequency_hz[0] > speed_limit_m_s(0, margin=self.speed_margin):
            raise ValueError("the smallest amplitude at the lowest frequency already exceeds the speed limit")
        _positive("max_periodic_s", self.max_periodic_s)
        _families("stroke_families", self.stroke_families, KINDS)
        _families("full_families", self.full_families, ("multi_segment", "sinusoid"))


# ----------------------------------------------------------------------------- builders


def stroke(start_m: float, end_m: float, speed_m_s: float, *, kind: str = "quintic", blend_time_s: float = 0.8,
           initial_rest_s: float = 1.0, final_dwell_s: float = 1.0, name: str | None = None,
           dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """One stroke start_m -> end_m at cruise speed ``speed_m_s`` (> 0), direction sign(end - start).

    Rest ``initial_rest_s`` at start_m, move, dwell ``final_dwell_s`` at end_m. ``kind``
    "quintic" blends over ``blend_time_s`` (at most |end - start| / speed), "ramp" steps the
    velocity (``blend_time_s`` is then ignored). The evaluation window is the whole trajectory.
    """
    _check_kind(kind)
    length = float(end_m) - float(start_m)
    if length == 0.0:
        raise ValueError(f"end_m must differ from start_m, both are {start_m}")
    sign = 1 if length > 0 else -1
    traj = multi_segment(start_m, [end_m], [speed_m_s], [final_dwell_s], kind=kind, blend_time_s=blend_time_s,
                         initial_rest_s=initial_rest_s, direction=sign, name=name or f"stroke_{kind}", dt_s=dt_s)
    built = traj.description
    description = {"family": "stroke", "kind": kind, "start_m": built["start_m"], "end_m": built["end1_m"],
                   "speed_m_s": built["speed1_m_s"], "blend_s": built["blend1_s"],
                   "initial_rest_s": built["initial_rest_s"], "final_dwell_s": built["dwell1_s"]}
    return _with_description(traj, description)


def multi_segment(start_m: float, ends_m: Sequence[float], speeds_m_s: Sequence[float], dwells_s: Sequence[float], *,
                  kind: str = "quintic", blend_time_s: float | Sequence[float] = 0.8, initial_rest_s: float = 1.0,
                  direction: int = 0, name: str = "multi_segment", dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """Strokes start_m -> ends_m[0] -> ends_m[1] ..., stroke i at speeds_m_s[i], then a dwell dwells_s[i].

    ``blend_time_s`` is one value or one per stroke (quintic only; each at most the stroke's
    length / speed). ``direction`` (+1, -1 or 0) must be 0 unless every stroke moves that way.
    The evaluation window is the whole trajectory.
    """
    _check_kind(kind)
    d = _check_direction(direction, (-1, 0, 1))
    stroke_m = NOMINAL.stroke_m
    ends = [_real(f"ends_m[{i}]", e) for i, e in enumerate(ends_m)]
    speeds = [_real(f"speeds_m_s[{i}]", v) for i, v in enumerate(speeds_m_s)]
    dwells = [_real(f"dwells_s[{i}]", w) for i, w in enumerate(dwells_s)]
    if not ends or len(speeds) != len(ends) or len(dwells) != len(ends):
        raise ValueError(f"ends_m, speeds_m_s and dwells_s must be non-empty and of equal length, "
                         f"got {len(ends)}, {len(speeds)}, {len(dwells)}")
    if isinstance(blend_time_s, (int, float, np.integer, np.floating)) and not isinstance(blend_time_s, bool):
        blends = [float(blend_time_s)] * len(ends)
    else:
        blends = [_real(f"blend_time_s[{i}]", b) for i, b in enumerate(blend_time_s)]
        if len(blends) != len(ends):
            raise ValueError(f"blend_time_s must be one value or {len(ends)} values, got {len(blends)}")
    x = _real("start_m", start_m)
    rest = _real("initial_rest_s", initial_rest_s)
    if rest < 0.0:
        raise ValueError(f"initial_rest_s must be >= 0, got {rest}")
    for value, label in [(x, "start_m")] + [(e, f"ends_m[{i}]") for i, e in enumerate(ends)]:
        if not 0.0 <= value <= stroke_m:
            raise ValueError(f"{label} must lie in [0, {stroke_m}] m (the stroke L_c), got {value}")
    pieces: list[tuple[float, int, float, float, float]] = []  # (start time, sign, speed, blend, duration)
    t = rest
    previous = x
    for i, (end, v, dwell, blend) in enumerate(zip(ends, speeds, dwells, blends)):
        length = abs(end - previous)
        if length == 0.0:
            raise ValueError(f"ends_m[{i}] = {end} repeats the position before it: every stroke must move")
        if v <= 0.0:
            raise ValueError(f"speeds_m_s[{i}] must be > 0, got {v}")
        if dwell < 0.0:
            raise ValueError(f"dwells_s[{i}] must be >= 0, got {dwell}")
        sign = 1 if end > previous else -1
        if d != 0 and sign != d:
            raise ValueError(f"stroke {i} moves {sign:+d} but direction is {d:+d}: use direction=0 for both ways")
        if kind == "quintic":
            if not 0.0 < blend <= length / v * (1.0 + 1e-12):
                raise ValueError(f"blend_time_s[{i}] must be in (0, {length / v:.4f}] s (stroke / speed), got {blend}")
            blend = min(blend, length / v)
            duration = length / v + blend
        else:
            blend = 0.0
            duration = length / v
        pieces.append((t, sign, v, blend, duration))
        t += duration + dwell
        previous = end
    n = int(math.floor(t / dt_s + 1e-9)) + 1
    grid = np.arange(n) * dt_s
    pos = np.full(n, x)
    vel = np.zeros(n)
    acc = np.zeros(n)
    for t0, sign, v, blend, duration in pieces:
        tau = grid - t0
        if kind == "quintic":
            u_up = tau / blend
            u_down = (tau - (duration - blend)) / blend
            pos += sign * v * blend * (_smoothstep_integral(u_up) - _smoothstep_integral(u_down))
            vel += sign * v * np.maximum(_smoothstep(u_up) - _smoothstep(u_down), 0.0)  # no -1e-17 from rounding
            acc += sign * v / blend * (_smoothstep_rate(u_up) - _smoothstep_rate(u_down))
        else:
            pos += sign * v * np.clip(tau, 0.0, duration)
            vel += np.where((tau >= 0.0) & (tau < duration), sign * v, 0.0)
    np.clip(pos, 0.0, stroke_m, out=pos)  # rounding only: the analytic path stays inside
    description: dict[str, float | int | str] = {
        "family": "multi_segment", "kind": kind, "start_m": x, "n_strokes": len(ends), "initial_rest_s": rest}
    for i, (end, v, dwell, piece) in enumerate(zip(ends, speeds, dwells, pieces), start=1):
        description.update({f"end{i}_m": end, f"speed{i}_m_s": v, f"blend{i}_s": piece[3], f"dwell{i}_s": dwell})
    return Trajectory(grid, pos, vel, acc, (0, n), d, name, dt_s, description)


def sinusoid(centre_m: float, amplitude_m: float, frequency_hz: float, cycles: int, *, start: str = "low",
             initial_rest_s: float = 1.0, final_dwell_s: float = 1.0, name: str = "sinusoid",
             dt_s: float = CONTROL_PERIOD_S) -> Trajectory:
    """``cycles`` whole periods of x = centre -+ amplitude cos(2 pi f t), direction 0.

    start "low" begins (and ends) at rest at centre - amplitude and moves up first, "high" at
    centre + amplitude moving down. Velocity is continuous; the acceleration steps by
    amplitude (2 pi f)^2 where the motion starts and stops. Window: the whole trajectory.
    """
    if start not in ("low", "high"):
        raise ValueError(f"start must be 'low' or 'high', got {start!r}")
    c = _real("centre_m", centre_m)
    a = _real("amplitude_m", amplitude_m)
    f = _real("frequency_hz", frequency_hz)
    rest = _real("initial_rest_s", initial_rest_s)
    dwell = _real("final_dwell_s", final_dwell_s)
    if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise ValueError(f"cycles must be an integer >= 1, got {cycles!r}")
    if a <= 0.0 or f <= 0.0:
        raise ValueError(f"amplitude_m and frequency_hz must be > 0, got {a}, {f}")
    if rest < 0.0 or dwell < 0.0:
        raise ValueError(f"initial_rest_s and final_dwell_s must be >= 0, got {rest}, {dwell}")
    if c - a < 0.0 or c + a > NOMINAL.stroke_m:
        raise ValueError(f"centre_m +- amplitude_m must lie in [0, {NOMINAL.stroke_m}] m, got [{c - a}, {c + a}]")
    s = 1.0 if start == "low" else -1.0
    omega = 2.0 * math.pi * f
    motion_s = int(cycles) / f
    n = int(math.floor((rest + motion_s + dwell) / dt_s + 1e-9)) + 1
    grid = np.arange(n) * dt_s
    phase = omega * np.clip(grid - rest, 0.0, motion_s)
    moving = (grid > rest) & (grid < rest + motion_s)
    pos = c - s * a * np.cos(phase)
    vel = np.where(moving, s * a * omega * np.sin(phase), 0.0)
    acc = np.where(moving, s * a * omega * omega * np.cos(phase), 0.0)
    description = {"family": "sinusoid", "centre_m": c, "amplitude_m": a, "frequency_hz": f, "cycles": int(cycles),
                   "start": start, "speed_m_s": a * omega, "initial_rest_s": rest, "final_dwell_s": dwell}
    return Trajectory(grid, np.clip(pos, 0.0, NOMINAL.stroke_m), vel, acc, (0, n), 0, name, dt_s, description)


# ----------------------------------------------------------------------------- the distribution


def draw(direction: int, rng: np.random.Generator, ranges: ReferenceRanges | None = None) -> Trajectory:
    """A reference drawn from ``ranges`` (default :class:`ReferenceRanges`) with ``rng`` only.

    direction +1 / -1: one stroke in that direction (quintic or ramp); 0: a multi-segment
    motion or a sinusoid (both directions). Same generator state, same trajectory.
    """
    d = _check_direction(direction, (-1, 0, 1))
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    r = ReferenceRanges() if ranges is None else ranges
    if not isinstance(r, ReferenceRanges):
        raise TypeError(f"ranges must be a ReferenceRanges or None, got {type(r).__name__}")
    if d != 0:
        return _draw_stroke(d, rng, r)
    family = _choose(rng, r.full_families)
    return _draw_multi_segment(rng, r) if family == "multi_segment" else _draw_sinusoid(rng, r)


def _draw_stroke(d: int, rng: np.random.Generator, r: ReferenceRanges) -> Trajectory:
    low, high = r.end_margin_m, NOMINAL.stroke_m - r.end_margin_m
    kind = _choose(rng, r.stroke_families)
    while True:  # two points uniform in the usable stroke, at least min_stroke_m apart (accepted ~89 %)
        a, b = rng.uniform(low, high, size=2)
        if abs(a - b) >= r.min_stroke_m:
            break
    start, end = (min(a, b), max(a, b)) if d > 0 else (max(a, b), min(a, b))
    speed = rng.uniform(r.min_speed_m_s, speed_limit_m_s(d, margin=r.speed_margin))
    blend = min(rng.uniform(*r.blend_time_s), abs(end - start) / speed)
    rest = rng.uniform(*r.initial_rest_s)
    dwell = rng.uniform(*r.final_dwell_s)
    return stroke(float(start), float(end), float(speed), kind=kind, blend_time_s=float(blend),
                  initial_rest_s=float(rest), final_dwell_s=float(dwell), name=f"drawn_stroke_{kind}")


def _draw_multi_segment(rng: np.random.Generator, r: ReferenceRanges) -> Trajectory:
    low, high = r.end_margin_m, NOMINAL.stroke_m - r.end_margin_m
    kind = _choose(rng, r.stroke_families)
    count = int(rng.integers(r.segments[0], r.segments[1] + 1))
    sign = 1 if rng.random() < 0.5 else -1
    x = rng.uniform(low, high - r.min_stroke_m) if sign > 0 else rng.uniform(low + r.min_stroke_m, high)
    start = x
    ends, speeds, dwells, blends = [], [], [], []
    for i in range(count):
        room = high - x if sign > 0 else x - low  # >= min_stroke_m: the previous stroke came from there
        x = x + sign * rng.uniform(r.min_stroke_m, room)
        speed = rng.uniform(r.min_speed_m_s, speed_limit_m_s(sign, margin=r.speed_margin))
        length = abs(x - (ends[-1] if ends else start))
        blends.append(float(min(rng.uniform(*r.blend_time_s), length / speed)))
        ends.append(float(x))
        speeds.append(float(speed))
        last = i == count - 1
        dwells.append(float(rng.uniform(*(r.final_dwell_s if last else r.segment_dwell_s))))
        sign = -sign
    rest = rng.uniform(*r.initial_rest_s)
    return multi_segment(float(start), ends, speeds, dwells, kind=kind, blend_time_s=blends,
                         initial_rest_s=float(rest), direction=0, name=f"drawn_multi_segment_{kind}")


def _draw_sinusoid(rng: np.random.Generator, r: ReferenceRanges) -> Trajectory:
    low, high = r.end_margin_m, NOMINAL.stroke_m - r.end_margin_m
    v_top = speed_limit_m_s(0, margin=r.speed_margin)
    a_top = min(r.amplitude_m[1], 0.5 * (high - low), v_top / (2.0 * math.pi * r.frequency_hz[0]))
    amplitude = rng.uniform(r.amplitude_m[0], a_top)
    centre = rng.uniform(low + amplitude, high - amplitude)
    f_top = min(r.frequency_hz[1], v_top / (2.0 * math.pi * amplitude))
    frequency = rng.uniform(r.frequency_hz[0], f_top)
    most = max(1, min(r.cycles[1], int(math.floor(r.max_periodic_s * frequency))))
    cycles = int(rng.integers(r.cycles[0], max(r.cycles[0], most) + 1))
    start = "low" if rng.random() < 0.5 else "high"
    rest = rng.uniform(*r.initial_rest_s)
    dwell = rng.uniform(*r.final_dwell_s)
    return sinusoid(float(centre), float(amplitude), float(frequency), cycles, start=start,
                    initial_rest_s=float(rest), final_dwell_s=float(dwell), name="drawn_sinusoid")


# ----------------------------------------------------------------------------- helpers


def _choose(rng: np.random.Generator, families: tuple[tuple[str, float], ...]) -> str:
    names = [name for name, _ in families]
    weights = np.array([w for _, w in families], dtype=np.float64)
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def _with_description(traj: Trajectory, description: dict[str, Any]) -> Trajectory:
    return Trajectory(traj.time_s, traj.position_m, traj.velocity_m_s, traj.acceleration_m_s2, traj.evaluation_window,
                      traj.direction, traj.name, traj.dt_s, description)


def _check_kind(kind: Any) -> None:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")


def _check_direction(direction: Any, accepted: tuple[int, ...]) -> int:
    if isinstance(direction, bool) or not isinstance(direction, (int, np.integer)) or int(direction) not in accepted:
        raise ValueError(f"direction must be one of {accepted}, got {direction!r}")
    return int(direction)


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise TypeError(f"{name} must be a finite real number, got {value!r}")
    return float(value)


def _positive(name: str, value: Any) -> None:
    if _real(name, value) <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value}")


def _interval(name: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, tuple) or len(value) != 2:
        raise TypeError(f"{name} must be a (low, high) tuple, got {value!r}")
    lo, hi = _real(f"{name}[0]", value[0]), _real(f"{name}[1]", value[1])
    if not 0.0 <= lo <= hi:
        raise ValueError(f"{name} must satisfy 0 <= low <= high, got {value}")
    return lo, hi


def _families(name: str, families: Any, accepted: tuple[str, ...]) -> None:
    if not isinstance(families, tuple) or not families:
        raise TypeError(f"{name} must be a non-empty tuple of (name, probability) pairs, got {families!r}")
    for entry in families:
        if not isinstance(entry, tuple) or len(entry) != 2 or entry[0] not in accepted:
            raise ValueError(f"{name} entries must be (name, probability) with name in {accepted}, got {entry!r}")
        if _real(f"{name} probability", entry[1]) < 0.0:
            raise ValueError(f"{name} probabilities must be >= 0, got {entry!r}")
    if sum(w for _, w in families) <= 0.0:
        raise ValueError(f"{name} probabilities must not all be 0")
