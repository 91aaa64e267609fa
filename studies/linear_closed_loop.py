"""Linear closed loop of a controller set on a thesis plant (tuning K_t, the thesis' linear
quintic and ramp errors; docs/baselines.md).
"""
from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
from scipy import signal

from baselines.controllers import CascadeController, Signals
from baselines.designs import ControllerDesign
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.task.trajectories import BLEND_TIME_S, CRUISE_SPEED_M_S, HIGH_M, LOW_M, MIDDLE_DWELL_S

from .linear_plants import THESIS_PLANTS, LinearPlant
from .transfer_functions import num_den


def _plant_ss(plant: LinearPlant, sample_time_s: float):
    """ZOH discretisation of v/omega with outputs [v, p_L, x] (p_L from eq. 7.15)."""
    num, den = num_den(plant.g11)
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


def linear_quintic_errors(design: ControllerDesign, blend_s: float = BLEND_TIME_S,
                          dwell_s: float = MIDDLE_DWELL_S, smoothstep: str = "quintic") -> dict[str, float]:
    """Tracking errors of ``design`` on the thesis' linear plant of its direction, one stroke
    (see :func:`quintic_stroke`) plus ``dwell_s`` at rest.

    rms / max velocity error v_ref - v (mm/s), rms position error (mm), and the rms of the
    velocity loop's input v_ref + K_pos (x_ref - x) - v (mm/s), an alternative error definition.
    """
    sign = 1.0 if design.direction == "positive" else -1.0
    x, v = quintic_stroke(blend_s=blend_s, dwell_s=dwell_s, smoothstep=smoothstep)
    out = simulate_linear(CascadeController(design), THESIS_PLANTS[design.direction], sign * x, sign * v)
    e_v, e_x = sign * v - out["velocity"], sign * x - out["position"]
    e_loop = e_v + design.position_gain * e_x
    return {"rms_velocity_error_mm_s": 1e3 * float(np.sqrt(np.mean(e_v ** 2))),
            "max_velocity_error_mm_s": 1e3 * float(np.max(np.abs(e_v))),
            "rms_position_error_mm": 1e3 * float(np.sqrt(np.mean(e_x ** 2))),
            "rms_velocity_loop_input_mm_s": 1e3 * float(np.sqrt(np.mean(e_loop ** 2)))}
