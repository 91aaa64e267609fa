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
...) in plain Python types, for logs and the env's reset info. The builders of the three
shapes (:func:`stroke`, :func:`multi_segment`, :func:`sinusoid`) are
:mod:`svdp_gym.task.reference_shapes`', importable from here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.task.reference_shapes import _check_direction, _real, multi_segment, sinusoid, stroke
from svdp_gym.task.trajectories import KINDS, Trajectory

__all__ = ["SPEED_MARGIN", "speed_limit_m_s", "ReferenceRanges", "draw", "stroke", "multi_segment", "sinusoid"]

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
