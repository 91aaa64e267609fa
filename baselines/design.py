"""Frequency-domain checks of the thesis' continuous controller designs (chapter 7).

Everything here works on plain ``(num, den)`` polynomial pairs in s (highest power first)
or scipy ``lti`` objects, so a linear model from another module (for example a fresh
linearisation of the env's plant) can be passed in instead of the thesis' own transfer
functions. python-control is deliberately not used: margins and bandwidths come from
``scipy.signal.freqresp`` on a dense logarithmic grid with linear interpolation of the
crossings, which is accurate to far better than the figures printed in the thesis.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Union

import numpy as np
from scipy import signal

from .controllers import (
    Signals,
    ACTIVE_DAMPING_FLOW_GAIN_M3_RAD,
    CONTROLLER_DESIGNS,
    PISTON_AREA_M2,
    SAMPLE_TIME_S,
    ControllerDesign,
    discretise,
)

TransferFunction = Union[tuple, signal.lti]
"""A SISO transfer function: ``(num, den)`` in s (highest power first) or a scipy ``lti``."""

EQUIVALENT_MASS_650MM_KG = 870.0
"""M_eq at the critical operating points (x_p = 650 mm), SPEC section 1 (derived)."""
VISCOUS_FRICTION_N_S_M = {"positive": 9.9e3, "negative": 19.8e3}
"""B_v+ and B_v- (appendix A); with M_eq they give the mechanical part p_L = (M s + B) v / A_p."""

DEFAULT_GRID_RAD_S = np.logspace(-3, 4, 200_001)


def _tf(system: TransferFunction) -> tuple[np.ndarray, np.ndarray]:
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
        n, d = _tf(s)
        num, den = np.polymul(num, n), np.polymul(den, d)
    return num, den


def feedback(forward: TransferFunction, back: TransferFunction = ((1.0,), (1.0,))) -> tuple[np.ndarray, np.ndarray]:
    """Negative-feedback closed loop forward / (1 + forward * back)."""
    nf, df = _tf(forward)
    nb, db = _tf(back)
    return np.polymul(nf, db), np.polyadd(np.polymul(df, db), np.polymul(nf, nb))


def freqresp(system: TransferFunction, w: np.ndarray) -> np.ndarray:
    """Complex frequency response on the grid ``w`` (rad/s)."""
    num, den = _tf(system)
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(num, s) / np.polyval(den, s)


# --------------------------------------------------------------------------------------
# The thesis' plant models (chapter 5)
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LinearPlant:
    """Linear plant [v; p_p] = G [omega_ref; spool] at one critical operating point.

    ``g12``, ``g21`` and ``g22`` are None where the thesis has no such path (G_s+: the valve
    is never active at positive speed). The mechanical data give the virtual load pressure
    the active damping feeds back, p_L = (M_eq s + B_v) v / A_p (force balance, eq. 7.15).
    """

    g11: TransferFunction
    g12: TransferFunction | None = None
    g21: TransferFunction | None = None
    g22: TransferFunction | None = None
    equivalent_mass_kg: float = EQUIVALENT_MASS_650MM_KG
    viscous_friction_n_s_m: float = 9.9e3
    piston_area_m2: float = PISTON_AREA_M2


_NEG_DEN = np.polymul([1.0, 23.14, 7085.0], [1.0, 0.23])

THESIS_PLANTS: dict[str, LinearPlant] = {
    # G_s+ at x_p = 650 mm, +2500 rpm, eq. (5.26)
    "positive": LinearPlant(
        g11=((1.8,), (1.0, 11.4, 2569.0)),
        viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["positive"],
    ),
    # G_s- at x_p = 650 mm, -2500 rpm, 35 % valve, eq. (5.27)
    "negative": LinearPlant(
        g11=(np.polymul([5.05], [1.0, 0.24]), _NEG_DEN),
        g12=(np.polymul([-505.3], [1.0, -0.43]), _NEG_DEN),
        g21=(np.polymul([4e5], np.polymul([1.0, 26.3], [1.0, -4.1])), _NEG_DEN),
        g22=(np.polymul([-7.1e7], [1.0, 22.3, 3062.0]), _NEG_DEN),
        viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["negative"],
    ),
}


def damping_feedback(plant: LinearPlant, c_l: float, flow_gain: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD) -> tuple:
    """H(s) with omega = omega_c - H v: the active damping C_L p_L / K_q expressed on v.

    p_L = (M s + B) v / A_p (eq. 7.15), and the injected 'leakage flow' C_L p_L is turned
    into servo speed through the same flow gain K_q the controller uses (figure 7.20).
    """
    gain = c_l / (flow_gain * plant.piston_area_m2)
    return (gain * plant.equivalent_mass_kg, gain * plant.viscous_friction_n_s_m), (1.0,)


def damped_plant(plant: LinearPlant, c_l: float, flow_gain: float = ACTIVE_DAMPING_FLOW_GAIN_M3_RAD) -> dict:
    """Plant entries with the active-damping loop closed (figures 7.21, 7.25).

    v/omega_c = G11 / (1 + H G11); p_p/spool = G22 - G21 H G12 / (1 + H G11).
    """
    h = damping_feedback(plant, c_l, flow_gain)
    out = {"g11": feedback(plant.g11, h)}
    if plant.g22 is not None:
        if c_l == 0.0:
            out["g22"] = _tf(plant.g22)
        else:
            cross = series(plant.g21, h, plant.g12, feedback(((1.0,), (1.0,)), series(h, plant.g11)))
            n22, d22 = _tf(plant.g22)
            nc, dc = cross
            out["g22"] = (np.polysub(np.polymul(n22, dc), np.polymul(nc, d22)), np.polymul(d22, dc))
    return out


# --------------------------------------------------------------------------------------
# Margins and bandwidth
# --------------------------------------------------------------------------------------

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
    num, den = _tf(open_loop)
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


# --------------------------------------------------------------------------------------
# The thesis' loops
# --------------------------------------------------------------------------------------

def velocity_loop(design: ControllerDesign, plant: TransferFunction | LinearPlant | None = None) -> tuple:
    """Open velocity loop C_v * G_v, with the active damping closed on the plant first."""
    plant = _plant_for(design, plant)
    g = damped_plant(plant, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g11"]
    return series((design.velocity_num, design.velocity_den), g)


def position_loop(design: ControllerDesign, plant: TransferFunction | LinearPlant | None = None) -> tuple:
    """Open position loop K_p * T_v / s (eq. 7.3, 7.12)."""
    t_v = feedback(velocity_loop(design, plant))
    return series(((design.position_gain,), (1.0,)), t_v, ((1.0,), (1.0, 0.0)))


def pressure_loop(design: ControllerDesign, plant: LinearPlant | None = None) -> tuple:
    """Open pressure loop K_pp * G_22 (velocity loop open, damping closed; figures 7.13, 7.26)."""
    plant = _plant_for(design, plant)
    if design.pressure_gain == 0.0 or plant.g22 is None:
        raise ValueError(f"design {design.name!r} has no pressure loop")
    g22 = damped_plant(plant, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g22"]
    return series(((design.pressure_gain,), (1.0,)), g22)


def _plant_for(design: ControllerDesign, plant) -> LinearPlant:
    """The thesis plant of the design's direction, or ``plant`` (a bare TF becomes G_11)."""
    if plant is None:
        return THESIS_PLANTS[design.direction]
    if isinstance(plant, LinearPlant):
        return plant
    base = THESIS_PLANTS[design.direction]
    return LinearPlant(g11=plant, equivalent_mass_kg=base.equivalent_mass_kg,
                       viscous_friction_n_s_m=base.viscous_friction_n_s_m, piston_area_m2=base.piston_area_m2)


@dataclass(frozen=True)
class DesignFigures:
    """The figures chapter 7 quotes for one controller set."""

    velocity: LoopFigures
    position: LoopFigures
    pressure: LoopFigures | None
    damped_natural_frequency_rad_s: float
    damped_damping_ratio: float


def second_order_characteristics(system: TransferFunction) -> tuple[float, float]:
    """Natural frequency and damping ratio of the least-damped complex pole pair."""
    _, den = _tf(system)
    poles = np.roots(den)
    cplx = poles[np.abs(poles.imag) > 1e-9]
    if cplx.size == 0:
        return float("nan"), float("nan")
    p = cplx[np.argmin(-cplx.real / np.abs(cplx))]
    return float(np.abs(p)), float(-p.real / np.abs(p))


def design_figures(design: ControllerDesign | str,
                   plant: LinearPlant | TransferFunction | None = None) -> DesignFigures:
    """Margins and bandwidths of the velocity, position and (if any) pressure loop.

    ``plant`` defaults to the thesis' own model of the design's direction; a bare transfer
    function replaces G_11 only (mechanical data for the damping stay the thesis' ones).
    """
    if isinstance(design, str):
        if design not in CONTROLLER_DESIGNS:
            raise ValueError(f"design must be one of {sorted(CONTROLLER_DESIGNS)}, got {design!r}")
        design = CONTROLLER_DESIGNS[design]
    p = _plant_for(design, plant)
    g = damped_plant(p, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g11"]
    wn, zeta = second_order_characteristics(g)
    pressure = None
    if design.pressure_gain != 0.0 and p.g22 is not None:
        pressure = loop_figures(pressure_loop(design, p))
    return DesignFigures(loop_figures(velocity_loop(design, p)), loop_figures(position_loop(design, p)),
                         pressure, wn, zeta)


def discrete_vs_continuous(design: ControllerDesign | str, w: np.ndarray | None = None,
                           sample_time_s: float = SAMPLE_TIME_S) -> dict[str, np.ndarray]:
    """Relative magnitude error and phase error (deg) of the Tustin velocity controller.

    The discrete response is that of the realisation the controller runs (integrator and
    filter discretised separately, which is exactly the Tustin image of the product).
    """
    if isinstance(design, str):
        design = CONTROLLER_DESIGNS[design]
    if w is None:
        w = np.logspace(-1, 2, 400)
    cont = freqresp((design.velocity_num, design.velocity_den), w)
    z = np.exp(1j * w * sample_time_s)
    parts = discretise(design, sample_time_s)
    disc = parts.proportional + _zresp(parts.filter_tf, z) * _zresp(parts.integrator_tf, z)
    return {
        "w": w,
        "magnitude_ratio_error": np.abs(disc) / np.abs(cont) - 1.0,
        "phase_error_deg": np.degrees(np.angle(disc / cont)),
    }


def _zresp(tf: tuple[np.ndarray, np.ndarray], z: np.ndarray) -> np.ndarray:
    num, den = tf
    return np.polyval(num, z) / np.polyval(den, z)


# --------------------------------------------------------------------------------------
# Linear closed-loop simulation (tuning K_t, sanity checks against SPEC section 4)
# --------------------------------------------------------------------------------------

def _plant_ss(plant: LinearPlant, sample_time_s: float):
    """ZOH discretisation of v/omega with outputs [v, p_L, x] (p_L from eq. 7.15)."""
    num, den = _tf(plant.g11)
    num_pl = np.polymul(num, [plant.equivalent_mass_kg / plant.piston_area_m2,
                              plant.viscous_friction_n_s_m / plant.piston_area_m2])
    if num_pl.size > den.size:
        raise ValueError("plant.g11 must be strictly proper to give p_L")
    nums = np.zeros((2, den.size))
    nums[0, den.size - num.size:] = num
    nums[1, den.size - num_pl.size:] = num_pl
    with warnings.catch_warnings():  # leading zeros of the padded rows are intended
        warnings.simplefilter("ignore", signal.BadCoefficients)
        a, b, c, d = signal.tf2ss(nums, den)
    n = a.shape[0]
    # append position x = integral of v
    a2 = np.zeros((n + 1, n + 1)); a2[:n, :n] = a; a2[n, :n] = c[0]
    b2 = np.vstack([b, d[0:1]])
    c2 = np.zeros((3, n + 1)); c2[:2, :n] = c; c2[2, n] = 1.0
    d2 = np.vstack([d, [[0.0]]])
    return signal.cont2discrete((a2, b2, c2, d2), sample_time_s, method="zoh")[:4]


def simulate_linear(controller, plant: LinearPlant, reference_position: np.ndarray,
                    reference_velocity: np.ndarray, sample_time_s: float | None = None) -> dict[str, np.ndarray]:
    """Closed loop of ``controller`` (one row) on the linear velocity plant; valve ignored.

    The plant works in deviations from its operating point, which is fine for the
    velocity/position loops the thesis designs on it; p_L is its deviation too.
    """
    ts = controller.sample_time_s if sample_time_s is None else sample_time_s
    ad, bd, cd, dd = _plant_ss(plant, ts)
    x = np.zeros(ad.shape[0])
    x[-1] = reference_position[0]
    state = controller.initial_state(1)
    n = len(reference_position)
    out = {k: np.zeros(n) for k in ("position", "velocity", "servo")}
    y = cd @ x
    for k in range(n):
        s = Signals(np.array([y[2]]), np.array([y[0]]), np.array([y[1]]), np.zeros(1),
                    np.array([reference_position[k]]), np.array([reference_velocity[k]]))
        u, _, state = controller.step(s, state)
        out["position"][k], out["velocity"][k], out["servo"][k] = y[2], y[0], u[0]
        x = ad @ x + bd[:, 0] * u[0]
        y = cd @ x + dd[:, 0] * u[0]
    return out


def quintic_stroke(stroke_m: float = 0.55, speed_m_s: float = 0.1875, blend_s: float = 0.8,
                   sample_time_s: float = SAMPLE_TIME_S) -> tuple[np.ndarray, np.ndarray]:
    """Reference (x, v) of one stroke whose speed follows a quintic smoothstep up and down."""
    if not (stroke_m > speed_m_s * blend_s and blend_s > 0.0):
        raise ValueError("stroke_m must exceed speed_m_s * blend_s and blend_s must be > 0")
    cruise = (stroke_m - speed_m_s * blend_s) / speed_m_s
    total = 2.0 * blend_s + cruise
    t = np.arange(0.0, total, sample_time_s)

    def smooth(u):
        u = np.clip(u, 0.0, 1.0)
        return u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2)

    v = speed_m_s * (smooth(t / blend_s) - smooth((t - blend_s - cruise) / blend_s))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * sample_time_s)])
    return x, v


def tune_anti_windup(design: ControllerDesign, candidates: np.ndarray, step_m_s: float = 0.1875,
                     duration_s: float = 1.5) -> tuple[float, np.ndarray]:
    """rms velocity error after a saturating velocity step (start of the ramp trajectory) per K_t.

    Returns the best K_t and the rms errors. Used once to pick the defaults in
    CONTROLLER_DESIGNS; the 187.5 mm/s step of the ramp trajectory saturates the servo.
    """
    from dataclasses import replace

    from .controllers import CascadeController

    plant = THESIS_PLANTS[design.direction]
    t = np.arange(0.0, duration_s, SAMPLE_TIME_S)
    sign = 1.0 if design.direction == "positive" else -1.0
    v_ref = np.full_like(t, sign * step_m_s)
    x_ref = np.cumsum(v_ref) * SAMPLE_TIME_S
    rms = []
    for kt in candidates:
        ctrl = CascadeController(replace(design, anti_windup_gain=float(kt)))
        out = simulate_linear(ctrl, plant, x_ref, v_ref)
        err = v_ref - out["velocity"]
        rms.append(np.sqrt(np.mean(err ** 2)) if np.all(np.isfinite(err)) else np.inf)
    rms = np.asarray(rms)
    return float(candidates[int(np.argmin(rms))]), rms
