"""Transfer-function arithmetic, margins and bandwidths on plain polynomial pairs.

Everything here works on ``(num, den)`` polynomial pairs in s (highest power first) or
scipy ``lti`` objects, so a linear model from another module (for example a fresh
linearisation of the env's plant) can be passed in instead of the thesis' own transfer
functions. python-control is deliberately not used: margins and bandwidths come from
``scipy.signal.freqresp`` on a dense logarithmic grid with linear interpolation of the
crossings, which is accurate to far better than the figures printed in the thesis.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np
from scipy import signal

TransferFunction = Union[tuple, signal.lti]
"""A SISO transfer function: ``(num, den)`` in s (highest power first) or a scipy ``lti``."""

DEFAULT_GRID_RAD_S = np.logspace(-3, 4, 200_001)


def num_den(system: TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """Normalise ``(num, den)`` or a scipy ``lti`` to a pair of 1-D coefficient arrays."""
    if isinstance(system, signal.lti):
        tf = system.to_tf()
        return np.atleast_1d(np.squeeze(tf.num)).astype(float), np.atleast_1d(tf.den).astype(float)
    try:
        num, den = system
    except (TypeError, ValueError):
        raise ValueError("system must be a (num, den) pair or a scipy.signal.lti") from None
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if den.size == 0:
        raise ValueError("system: den must have at least one non-zero coefficient")
    if num.size == 0:
        num = np.array([0.0])
    return num, den


def series(*systems: TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """Product of transfer functions."""
    num, den = np.array([1.0]), np.array([1.0])
    for s in systems:
        n, d = num_den(s)
        num, den = np.polymul(num, n), np.polymul(den, d)
    return num, den


def feedback(forward: TransferFunction, back: TransferFunction = ((1.0,), (1.0,))) -> tuple[np.ndarray, np.ndarray]:
    """Negative-feedback closed loop forward / (1 + forward * back)."""
    nf, df = num_den(forward)
    nb, db = num_den(back)
    return np.polymul(nf, db), np.polyadd(np.polymul(df, db), np.polymul(nf, nb))


def freqresp(system: TransferFunction, w: np.ndarray) -> np.ndarray:
    """Complex frequency response on the grid ``w`` (rad/s)."""
    num, den = num_den(system)
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(num, s) / np.polyval(den, s)


@dataclass(frozen=True)
class LoopFigures:
    """Open-loop margins and closed-loop bandwidth of one SISO loop."""

    gain_margin_db: float
    phase_crossover_rad_s: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    bandwidth_rad_s: float


def _crossings(w: np.ndarray, y: np.ndarray, level: float) -> list[tuple[int, float]]:
    """Indices and log-interpolated frequencies where y crosses level."""
    d = y - level
    idx = np.nonzero(np.signbit(d[:-1]) != np.signbit(d[1:]))[0]
    out = []
    for i in idx:
        f = d[i] / (d[i] - d[i + 1])
        out.append((int(i), float(np.exp(np.log(w[i]) + f * (np.log(w[i + 1]) - np.log(w[i]))))))
    return out


def bandwidth(system: TransferFunction, w: np.ndarray = DEFAULT_GRID_RAD_S) -> float:
    """First frequency where |T| drops 3 dB below its DC (lowest-grid) value (MATLAB's definition)."""
    mag_db = 20.0 * np.log10(np.abs(freqresp(system, w)))
    cross = _crossings(w, mag_db, mag_db[0] - 20.0 * np.log10(np.sqrt(2.0)))
    return cross[0][1] if cross else float("inf")


def loop_figures(open_loop: TransferFunction, w: np.ndarray = DEFAULT_GRID_RAD_S, sign: float = 1.0) -> LoopFigures:
    """Gain/phase margin of L = sign * open_loop and bandwidth of L / (1 + L).

    The gain margin is the smallest over all -180 deg crossings (inf if none); the phase
    margin is taken at the last 0 dB crossing. Phase is unwrapped from the low-frequency end.
    """
    num, den = num_den(open_loop)
    num = sign * num
    resp = freqresp((num, den), w)
    mag_db = 20.0 * np.log10(np.abs(resp))
    phase = np.degrees(np.unwrap(np.angle(resp)))
    # shift so the phase starts in (-360, 0], the convention of a Bode plot of a stable loop
    phase -= 360.0 * np.ceil(phase[0] / 360.0)
    gm, wpc = float("inf"), float("nan")
    for k in range(-3, 2):
        for i, wc in _crossings(w, phase, -180.0 + 360.0 * k):
            f = (phase[i] - (-180.0 + 360.0 * k)) / (phase[i] - phase[i + 1])
            g = -(mag_db[i] + f * (mag_db[i + 1] - mag_db[i]))
            if g < gm:
                gm, wpc = g, wc
    gc = _crossings(w, mag_db, 0.0)
    if gc:
        i, wgc = gc[-1]
        f = -mag_db[i] / (mag_db[i + 1] - mag_db[i])
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        pm = float((ph + 180.0 + 180.0) % 360.0 - 180.0)
    else:
        wgc, pm = float("nan"), float("inf")
    return LoopFigures(gm, wpc, pm, wgc, bandwidth(feedback((num, den)), w))


def second_order_characteristics(system: TransferFunction) -> tuple[float, float]:
    """Natural frequency and damping ratio of the least-damped complex pole pair."""
    _, den = num_den(system)
    poles = np.roots(den)
    cplx = poles[np.abs(poles.imag) > 1e-9]
    if cplx.size == 0:
        return float("nan"), float("nan")
    p = cplx[np.argmin(-cplx.real / np.abs(cplx))]
    return float(np.abs(p)), float(-p.real / np.abs(p))
