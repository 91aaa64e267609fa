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

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.task.trajectories import BLEND_TIME_S, CRUISE_SPEED_M_S, HIGH_M, LOW_M, MIDDLE_DWELL_S

from svdp_gym.plant.parameters import RPM_TO_RAD_S

from .controllers import (
    ACTIVE_DAMPING_FLOW_GAIN_M3_RAD,
    CONTROLLER_DESIGNS,
    PISTON_AREA_M2,
    PRESSURE_REFERENCE_PA,
    ControllerDesign,
    Signals,
    discretise,
)

TransferFunction = Union[tuple, signal.lti]
"""A SISO transfer function: ``(num, den)`` in s (highest power first) or a scipy ``lti``."""

VISCOUS_FRICTION_N_S_M = {"positive": NOMINAL.viscous_friction_positive_n_s_m,
                          "negative": NOMINAL.viscous_friction_negative_n_s_m}
"""B_v+ and B_v- (table A.1); with M_eq they give the mechanical part p_L = (M s + B) v / A_p."""
EQUIVALENT_MASS_650MM_KG = VISCOUS_FRICTION_N_S_M["positive"] / 11.35
"""M_eq0 at the critical operating points (x_p = 650 mm), 872 kg: the s-coefficient of
eq. (7.24) is B_v+/M_eq0 = 11.35 1/s (eq. 7.20 with C_L = 0); eq. (7.25) gives the same
872 kg as B_v-/22.71."""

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
    viscous_friction_n_s_m: float = VISCOUS_FRICTION_N_S_M["positive"]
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
# The thesis' design figures (chapter 7)
# --------------------------------------------------------------------------------------

PUBLISHED_DESIGN_FIGURES: tuple[tuple[str, str, str, float, str, str], ...] = (
    # (design, loop, LoopFigures attribute, published value, kind, thesis source)
    ("conservative_positive", "velocity", "gain_margin_db", 11.0, "gm", "7.1.1, fig. 7.3"),
    ("conservative_positive", "velocity", "phase_margin_deg", 57.6, "pm", "7.1.1, fig. 7.3"),
    ("conservative_positive", "velocity", "bandwidth_rad_s", 18.65, "bw", "7.1.1, table 9.1"),
    ("conservative_positive", "position", "bandwidth_rad_s", 11.54, "bw", "7.1.2, fig. 7.5"),
    ("conservative_negative", "velocity", "gain_margin_db", 10.0, "gm", "7.2.3, fig. 7.14"),
    ("conservative_negative", "velocity", "phase_margin_deg", 58.2, "pm", "7.2.3, fig. 7.14"),
    ("conservative_negative", "velocity", "bandwidth_rad_s", 34.77, "bw", "7.2.3, table 9.1"),
    ("conservative_negative", "position", "gain_margin_db", 10.0, "gm", "7.2.4, fig. 7.16"),
    ("conservative_negative", "position", "phase_margin_deg", 63.4, "pm", "7.2.4, fig. 7.16"),
    ("conservative_negative", "position", "bandwidth_rad_s", 17.34, "bw", "7.2.4"),
    ("conservative_negative", "pressure", "gain_crossover_rad_s", 6.1, "bw", "7.2.2, fig. 7.13"),
    ("conservative_negative", "pressure", "bandwidth_rad_s", 6.2, "bw", "7.2.2"),
    ("high_performance_positive", "velocity", "phase_margin_deg", 52.1, "pm", "7.3.2, fig. 7.22"),
    ("high_performance_positive", "velocity", "gain_crossover_rad_s", 68.9, "bw", "7.3.2, fig. 7.22"),
    ("high_performance_positive", "velocity", "bandwidth_rad_s", 108.6, "bw", "7.3.2, table 9.1"),
    ("high_performance_positive", "position", "gain_crossover_rad_s", 10.9, "bw", "7.3.2"),
    ("high_performance_positive", "position", "bandwidth_rad_s", 13.5, "bw", "7.3.2"),
    ("high_performance_negative", "velocity", "phase_margin_deg", 52.1, "pm", "7.3.3, fig. 7.27"),
    ("high_performance_negative", "velocity", "gain_crossover_rad_s", 111.0, "bw", "7.3.3, fig. 7.27"),
    ("high_performance_negative", "velocity", "bandwidth_rad_s", 174.3, "bw", "7.3.3, table 9.1"),
    ("high_performance_negative", "position", "gain_crossover_rad_s", 17.4, "bw", "7.3.3"),
    ("high_performance_negative", "pressure", "gain_crossover_rad_s", 17.4, "bw", "7.3.3, fig. 7.26"),
)
"""Every margin, crossover and bandwidth chapter 7 prints for the four sets."""

DESIGN_TOLERANCES = {"gm": 1.5, "pm": 5.0, "bw": 0.15}
"""Acceptance band of a design figure against the published one (the "band" column of
``python -m baselines.design``): 1.5 dB (gain margin), 5 deg (phase margin), 15 %
(crossover / bandwidth frequencies). The tests bound the measured deviations more tightly."""


def design_deviation(value: float, published: float, kind: str) -> float:
    """Deviation in the unit of ``DESIGN_TOLERANCES[kind]``: dB, deg, or relative."""
    if kind not in DESIGN_TOLERANCES:
        raise ValueError(f"kind must be one of {sorted(DESIGN_TOLERANCES)}, got {kind!r}")
    return value - published if kind in ("gm", "pm") else value / published - 1.0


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
                           sample_time_s: float = CONTROL_PERIOD_S) -> dict[str, np.ndarray]:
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
# Linear closed-loop simulation (tuning K_t, the thesis' linear ramp error, docs/baselines.md)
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


def quintic_stroke(stroke_m: float = HIGH_M - LOW_M, speed_m_s: float = CRUISE_SPEED_M_S,
                   blend_s: float = BLEND_TIME_S, sample_time_s: float = CONTROL_PERIOD_S,
                   dwell_s: float = 0.0, smoothstep: str = "quintic") -> tuple[np.ndarray, np.ndarray]:
    """Reference (x, v) of one stroke whose speed follows a smoothstep up and down, followed
    by ``dwell_s`` at rest (the env's metrics window is stroke + 1 s dwell).

    ``smoothstep``: "quintic" (the env's trajectory, continuous acceleration) or "cubic"
    (acceleration steps at the blend ends), to compare blend shapes on the linear model.
    """
    if not (stroke_m > speed_m_s * blend_s and blend_s > 0.0):
        raise ValueError("stroke_m must exceed speed_m_s * blend_s and blend_s must be > 0")
    if not dwell_s >= 0.0:
        raise ValueError(f"dwell_s must be >= 0, got {dwell_s}")
    shapes = {"quintic": lambda u: u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2),
              "cubic": lambda u: u ** 2 * (3.0 - 2.0 * u)}
    if smoothstep not in shapes:
        raise ValueError(f"smoothstep must be one of {sorted(shapes)}, got {smoothstep!r}")
    cruise = (stroke_m - speed_m_s * blend_s) / speed_m_s
    total = 2.0 * blend_s + cruise + dwell_s
    t = np.arange(0.0, total, sample_time_s)

    def smooth(u):
        return shapes[smoothstep](np.clip(u, 0.0, 1.0))

    v = speed_m_s * (smooth(t / blend_s) - smooth((t - blend_s - cruise) / blend_s))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * sample_time_s)])
    return x, v


def tune_anti_windup(design: ControllerDesign, candidates: np.ndarray, step_m_s: float = CRUISE_SPEED_M_S,
                     duration_s: float = 1.5) -> tuple[float, np.ndarray]:
    """rms velocity error after a saturating velocity step (start of the ramp trajectory) per K_t.

    Returns the best K_t and the rms errors. Used once to pick the defaults in
    CONTROLLER_DESIGNS; the 187.5 mm/s step of the ramp trajectory saturates the servo.
    """
    from dataclasses import replace

    from .controllers import CascadeController

    plant = THESIS_PLANTS[design.direction]
    t = np.arange(0.0, duration_s, CONTROL_PERIOD_S)
    sign = 1.0 if design.direction == "positive" else -1.0
    v_ref = np.full_like(t, sign * step_m_s)
    x_ref = np.cumsum(v_ref) * CONTROL_PERIOD_S
    rms = []
    for kt in candidates:
        ctrl = CascadeController(replace(design, anti_windup_gain=float(kt)))
        out = simulate_linear(ctrl, plant, x_ref, v_ref)
        err = v_ref - out["velocity"]
        rms.append(np.sqrt(np.mean(err ** 2)) if np.all(np.isfinite(err)) else np.inf)
    rms = np.asarray(rms)
    return float(candidates[int(np.argmin(rms))]), rms


# --------------------------------------------------------------------------------------
# The plant module's own linearisation at the thesis' critical operating points
# --------------------------------------------------------------------------------------

CRITICAL_POSITION_M = 0.650
CRITICAL_SERVO_SPEED_RAD_S = 2500.0 * RPM_TO_RAD_S
"""Section 5.2: the critical operating points are x_p = 650 mm at +-2500 rpm."""


def plant_linearisation() -> dict[str, LinearPlant]:
    """G_s+ and G_s- of the env's nonlinear plant, linearised as chapter 5 does (section 5.5).

    Positive: steady state at +2500 rpm; negative: -2500 rpm with the valve holding p_p at
    25 bar, flow gain taken at 35 % opening and the pump slope read as the thesis does
    (docs/model.md section 7). M_eq is the model table's value at 650 mm.
    """
    from svdp_gym.plant import analysis
    from svdp_gym.plant import compile_model
    from svdp_gym.plant.tables import interp1

    model = compile_model()
    mass = float(interp1(model.tables.position_grid_m, model.tables.equivalent_mass_kg, CRITICAL_POSITION_M))
    plus = analysis.linearize(analysis.steady_state(CRITICAL_POSITION_M, CRITICAL_SERVO_SPEED_RAD_S, model=model),
                              model).simplified()
    op_minus = analysis.pressure_controlled_steady_state(CRITICAL_POSITION_M, -CRITICAL_SERVO_SPEED_RAD_S,
                                                         PRESSURE_REFERENCE_PA, model=model)
    minus = analysis.linearize(op_minus, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()
    return {
        "positive": LinearPlant(g11=plus.transfer_function(0, 0), equivalent_mass_kg=mass,
                                viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["positive"]),
        "negative": LinearPlant(g11=minus.transfer_function(0, 0), g12=minus.transfer_function(0, 1),
                                g21=minus.transfer_function(1, 0), g22=minus.transfer_function(1, 1),
                                equivalent_mass_kg=mass, viscous_friction_n_s_m=VISCOUS_FRICTION_N_S_M["negative"]),
    }


# --------------------------------------------------------------------------------------
# python -m baselines.design: every linear-model figure docs/baselines.md quotes
# --------------------------------------------------------------------------------------

def linear_quintic_errors(design: ControllerDesign, blend_s: float = BLEND_TIME_S,
                          dwell_s: float = MIDDLE_DWELL_S, smoothstep: str = "quintic") -> dict[str, float]:
    """Tracking errors of ``design`` on the thesis' linear plant of its direction, one stroke
    (see :func:`quintic_stroke`) plus ``dwell_s`` at rest.

    rms / max velocity error v_ref - v (mm/s), rms position error (mm), and the rms of the
    velocity loop's input v_ref + K_pos (x_ref - x) - v (mm/s), an alternative error definition.
    """
    from .controllers import CascadeController

    sign = 1.0 if design.direction == "positive" else -1.0
    x, v = quintic_stroke(blend_s=blend_s, dwell_s=dwell_s, smoothstep=smoothstep)
    out = simulate_linear(CascadeController(design), THESIS_PLANTS[design.direction], sign * x, sign * v)
    e_v, e_x = sign * v - out["velocity"], sign * x - out["position"]
    e_loop = e_v + design.position_gain * e_x
    return {"rms_velocity_error_mm_s": 1e3 * float(np.sqrt(np.mean(e_v ** 2))),
            "max_velocity_error_mm_s": 1e3 * float(np.max(np.abs(e_v))),
            "rms_position_error_mm": 1e3 * float(np.sqrt(np.mean(e_x ** 2))),
            "rms_velocity_loop_input_mm_s": 1e3 * float(np.sqrt(np.mean(e_loop ** 2)))}


def _print_design_figures(figures: dict[str, DesignFigures], title: str) -> None:
    print(title)
    print(f"{'set':<27} {'loop':<9} {'figure':<21} {'ours':>8} {'thesis':>8} {'dev':>8}  band  source")
    for name, loop, attr, published, kind, source in PUBLISHED_DESIGN_FIGURES:
        value = getattr(getattr(figures[name], loop), attr)
        dev = design_deviation(value, published, kind)
        dev_s = f"{100 * dev:+7.1f}%" if kind == "bw" else f"{dev:+8.2f}"
        mark = "pass" if abs(dev) <= DESIGN_TOLERANCES[kind] else "FAIL"
        print(f"{name:<27} {loop:<9} {attr:<21} {value:8.2f} {published:8.2f} {dev_s}  {mark}  {source}")
    print("Damped plant (active damping closed): natural frequency rad/s, damping ratio")
    for name, f in figures.items():
        print(f"{name:<27} {f.damped_natural_frequency_rad_s:8.2f} {f.damped_damping_ratio:8.3f}")


def main(argv: list[str] | None = None) -> int:
    """Print the design figures vs chapter 7, the Tustin error and the linear tracking errors."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m baselines.design", description=main.__doc__)
    parser.add_argument("--plant", action="store_true",
                        help="also compute the design figures on the plant module's own linearisation")
    args = parser.parse_args(argv)
    _print_design_figures({name: design_figures(name) for name in CONTROLLER_DESIGNS},
                          "Design figures on the thesis' plants (eq. 5.26, 5.27) vs chapter 7")
    if args.plant:
        plants = plant_linearisation()
        on_plant = {name: design_figures(name, plants[d.direction]) for name, d in CONTROLLER_DESIGNS.items()}
        _print_design_figures(on_plant, "\nDesign figures on the plant's linearisation (svdp_gym.plant.analysis)")
    print("\nTustin at 1 ms vs continuous C_v below 100 rad/s: max |magnitude error| %, max |phase error| deg")
    for name in CONTROLLER_DESIGNS:
        r = discrete_vs_continuous(name, w=np.logspace(-1, 2, 300))
        print(f"{name:<27} {100 * np.max(np.abs(r['magnitude_ratio_error'])):8.3f} "
              f"{np.max(np.abs(r['phase_error_deg'])):8.3f}")
    print(f"\nLinear closed loop, quintic stroke of {1e3 * (HIGH_M - LOW_M):.0f} mm + {MIDDLE_DWELL_S:.1f} s dwell: "
          "v rms / v max mm/s, x rms mm, x rms / v rms s")
    for blend_s in (0.5, BLEND_TIME_S, 1.0):
        for name, design in CONTROLLER_DESIGNS.items():
            m = linear_quintic_errors(design, blend_s)
            ratio = m["rms_position_error_mm"] / m["rms_velocity_error_mm_s"]
            print(f"T = {blend_s:.1f} s  {name:<27} {m['rms_velocity_error_mm_s']:7.2f} "
                  f"{m['max_velocity_error_mm_s']:6.1f} {m['rms_position_error_mm']:7.3f} {ratio:6.3f}")
    sweep = np.array([0.0, 5e-4, 1e-3, 2e-3, 3e-3, 4e-3])
    print("\nAnti-windup: rms velocity error mm/s over 1.5 s after the saturating ramp step, per K_t")
    print(f"{'set':<27} " + " ".join(f"{kt:>8g}" for kt in sweep) + "   default")
    for name, design in CONTROLLER_DESIGNS.items():
        _, rms = tune_anti_windup(design, sweep)
        print(f"{name:<27} " + " ".join(f"{1e3 * r:8.2f}" for r in rms) + f"   {design.anti_windup_gain:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
