"""Linearisation of the plant at an operating point: the models of thesis chapter 5.

:func:`state_jacobian` and :func:`input_jacobian` differentiate the plant's right-hand side
by central differences, optionally with chosen algebraic variables held (a component treated
as inactive or constant). :func:`linearize` builds the state-space and transfer-function
models: ``assumptions="thesis"`` applies chapter 5's simplifications (check and relief valves
inactive, pump-side pressures constant, gravity and M_eq constant: the states of eq. 5.16),
``"full"`` keeps every component.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy import signal

from svdp_gym.plant import model as md
from svdp_gym.plant.parameters import SvdpParameters

if TYPE_CHECKING:
    from svdp_gym.plant.steady import OperatingPoint

FREE_STATES = np.array([i for i in range(md.N_STATES) if i not in (md.X_POS, md.X_EP, md.X_ER, md.X_EPP, md.X_ERP)])
"""Every state but the position, which an operating point holds frozen, and the air-release
option's free air, which changes over seconds and is held like it."""


def state_jacobian(x: np.ndarray, u: np.ndarray, model: md.PlantModel | SvdpParameters | None = None,
                   frozen_algebraic: tuple[int, ...] = ()) -> np.ndarray:
    """d f / d x by central differences; entries of ``frozen_algebraic`` are held at their
    value at ``x`` (a component treated as inactive or constant in the linear model)."""
    return _jacobian(x, u, md.as_model(model), frozen_algebraic, wrt="state")


def input_jacobian(x: np.ndarray, u: np.ndarray, model: md.PlantModel | SvdpParameters | None = None,
                   frozen_algebraic: tuple[int, ...] = ()) -> np.ndarray:
    """d f / d u by central differences."""
    return _jacobian(x, u, md.as_model(model), frozen_algebraic, wrt="input")


def _jacobian(x, u, m, frozen, wrt):
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    alg0 = np.empty(md.N_ALGEBRAIC)
    md.algebraic_into(x, u, m.vector, m.arrays, alg0)
    frozen = np.asarray(frozen, dtype=np.int64)

    def f(xv, uv):
        alg = np.empty(md.N_ALGEBRAIC)
        md.algebraic_into(xv, uv, m.vector, m.arrays, alg)
        alg[frozen] = alg0[frozen]
        dx = np.empty(md.N_STATES)
        md.derivative_into(xv, uv, m.vector, alg, dx)
        return dx

    base, scale = (x, md.STATE_SCALE) if wrt == "state" else (u, np.array([10.0, 1e-2, 1e-2]))
    out = np.empty((md.N_STATES, base.size))
    for j in range(base.size):
        step = 1e-6 * max(abs(base[j]), scale[j])
        hi, lo = base.copy(), base.copy()
        hi[j] += step
        lo[j] -= step
        if wrt == "state":
            out[:, j] = (f(hi, u) - f(lo, u)) / (2 * step)
        else:
            out[:, j] = (f(x, hi) - f(x, lo)) / (2 * step)
    return out



THESIS_STATES = (md.X_VEL, md.X_PP, md.X_PR, md.X_W, md.X_WD, md.X_SPP)
"""State vector of eq. (5.16): piston velocity, p_p, p_r, omega_m, d omega_m/dt, x_pV."""
THESIS_FROZEN = (md.A_QP1, md.A_QR1, md.A_QP2, md.A_QR2, md.A_QP3, md.A_QR3, md.A_QP4, md.A_QR4,
                 md.A_QP1S, md.A_QR1S, md.A_QP4S, md.A_QR4S, md.A_MEQ, md.A_DMEQ, md.A_FG)
"""Chapter 5's simplifications: relief and check valves inactive, M_eq (and its slope) and F_g constant."""


@dataclass(frozen=True)
class LinearModel:
    """dx = A dx + B du, dy = C dx about an operating point; inputs [omega_ref, x_pV,ref],
    outputs [piston velocity, p_p] (eq. 5.14-5.21)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    state_names: tuple[str, ...]

    def transfer_function(self, output: int, input: int) -> tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator) of output/input, eq. (5.15)."""
        num, den = signal.ss2tf(self.A, self.B, self.C, np.zeros((2, 2)), input=input)
        return np.trim_zeros(np.real_if_close(num[output]), "f"), np.real_if_close(den)

    def dc_gain(self) -> np.ndarray:
        return -self.C @ np.linalg.solve(self.A, self.B)

    def hydromechanical_mode(self) -> tuple[float, float]:
        """Natural frequency (rad/s) and damping of the lowest-frequency complex pole pair."""
        poles = np.linalg.eigvals(self.A)
        complex_poles = poles[poles.imag > 1e-6]
        pole = complex_poles[np.argmin(np.abs(complex_poles))]
        wn = abs(pole)
        return float(wn), float(-pole.real / wn)

    def zeros(self, output: int, input: int) -> np.ndarray:
        num, _ = self.transfer_function(output, input)
        return np.roots(num)

    def simplified(self) -> "LinearModel":
        """Servo and valve dynamics removed (eq. 5.22): omega_m and x_pV become the inputs."""
        keep = [self.state_names.index(n) for n in ("piston_velocity_m_s", "p_piston_pa", "p_rod_pa")]
        cols = [self.state_names.index(n) for n in ("servo_speed_rad_s", "spool_piston")]
        return LinearModel(A=self.A[np.ix_(keep, keep)], B=self.A[np.ix_(keep, cols)],
                           C=self.C[:, keep], state_names=tuple(self.state_names[i] for i in keep))


PUMP_SLOPES = ("signed", "speed_magnitude")


def linearize(op: OperatingPoint, model: md.PlantModel | SvdpParameters | None = None,
              assumptions: str = "thesis", spool_for_gain: float | None = None,
              pump_slope: str = "signed") -> LinearModel:
    """Linear model of chapter 5 at ``op`` from the numeric Jacobian of the plant's rhs.

    ``spool_for_gain`` evaluates the valve at another opening (the thesis linearises the valve
    at 35 % instead of the 30.5 % of the operating point, section 5.4).

    ``pump_slope`` sets the pressure derivative of the pump flows, K_qpPp and K_qrPp of
    eq. (5.2)-(5.3): "signed" is the derivative of Q = D eta omega as it is, "speed_magnitude"
    evaluates it with |omega_m0|, which flips its sign at negative speed. The thesis' G_s-
    (eq. 5.27) is reproduced by the second reading only: G12's zero is at -K_rleak beta_r/V_r
    (cofactor of eq. 5.19), which lies in the right half plane (+0.43) only if K_rleak < 0.
    """
    if pump_slope not in PUMP_SLOPES:
        raise ValueError(f"pump_slope must be one of {PUMP_SLOPES}, got {pump_slope!r}")
    m = md.as_model(model)
    if assumptions == "thesis":
        states, frozen = THESIS_STATES, THESIS_FROZEN
    elif assumptions == "full":
        states, frozen = tuple(int(i) for i in FREE_STATES), ()
    else:
        raise ValueError(f"assumptions must be 'thesis' or 'full', got {assumptions!r}")
    x = op.state.copy()
    if spool_for_gain is not None:
        x[md.X_SPP] = spool_for_gain
    u = op.inputs.copy()
    u[1] = x[md.X_SPP]
    a_full = state_jacobian(x, u, m, frozen)
    b_full = input_jacobian(x, u, m, frozen)
    if pump_slope == "speed_magnitude" and x[md.X_W] < 0.0:
        _flip_pump_pressure_slopes(a_full, x, u, m)
    idx = list(states)
    a = a_full[np.ix_(idx, idx)]
    b = b_full[np.ix_(idx, [0, 1])]
    c = np.zeros((2, len(idx)))
    c[0, idx.index(md.X_VEL)] = 1.0
    c[1, idx.index(md.X_PP)] = 1.0
    return LinearModel(A=a, B=b, C=c, state_names=tuple(md.STATE_NAMES[i] for i in idx))


def _flip_pump_pressure_slopes(jac: np.ndarray, x: np.ndarray, u: np.ndarray, m: md.PlantModel) -> None:
    """Reverse the sign of d(pump flow)/d(chamber pressure) in the chamber rows of ``jac``."""
    alg = np.empty(md.N_ALGEBRAIC)
    md.algebraic_into(x, u, m.vector, m.arrays, alg)
    p = m.params
    position = min(max(x[md.X_POS], 0.0), p.stroke_m)
    volume_p = p.piston_area_m2 * position + p.line_volume_piston_m3
    volume_r = p.rod_area_m2 * (p.stroke_m - position) + p.line_volume_rod_m3
    for state, flow, sign, beta, volume in ((md.X_PP, md.A_QPP, 1.0, alg[md.A_BP], volume_p),
                                           (md.X_PR, md.A_QRP, -1.0, alg[md.A_BR], volume_r)):
        step = 1e-6 * max(abs(x[state]), 1e5)
        hi, lo = x.copy(), x.copy()
        hi[state] += step
        lo[state] -= step
        alg_hi, alg_lo = np.empty(md.N_ALGEBRAIC), np.empty(md.N_ALGEBRAIC)
        md.algebraic_into(hi, u, m.vector, m.arrays, alg_hi)
        md.algebraic_into(lo, u, m.vector, m.arrays, alg_lo)
        slope = (alg_hi[flow] - alg_lo[flow]) / (2 * step)
        jac[state, state] -= 2.0 * sign * beta / volume * slope


def relative_gain_array(gain: np.ndarray) -> np.ndarray:
    """RGA = G .* inv(G)^T (section 7.2.1)."""
    return gain * np.linalg.inv(gain).T
