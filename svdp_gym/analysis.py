"""Reference solution, steady states and linearisation, all on the plant's one right-hand side.

- :func:`reference_open_loop`: scipy ``solve_ivp`` (Radau, rtol 1e-8) on :func:`svdp_gym.plant.rhs`.
- :func:`steady_state`: the operating points of thesis chapter 3 / table 5.1, with the piston
  position frozen (the thesis' "steady piston velocity"), optionally with the piston-side
  valve opening solved so that p_p holds a target (the 25 bar pressure control, table 5.1 +).
- :func:`linearize`: numeric Jacobian of the same right-hand side at an operating point, then
  the state-space and transfer-function models of chapter 5. ``assumptions="thesis"`` applies
  chapter 5's simplifications (check and relief valves inactive, pump-side pressures constant,
  gravity and M_eq constant: the states of eq. 5.16); ``"full"`` keeps every component.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal
from scipy.integrate import solve_ivp

from svdp_gym import model as md
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.parameters import SvdpParameters
from svdp_gym.plant import rest_state, simulate


def reference_open_loop(x0: np.ndarray, segments: list[tuple[float, np.ndarray]],
                        model: md.PlantModel | SvdpParameters | None = None, rtol: float = 1e-8,
                        method: str = "Radau") -> tuple[np.ndarray, np.ndarray]:
    """Integrate piecewise-constant inputs ``[(duration_s, u), ...]`` with a stiff scipy solver.

    Returns (time_s, states) sampled every 1 ms after t = 0 (row k is the state at (k+1) ms),
    aligned with :func:`svdp_gym.plant.simulate`.
    """
    m = md.as_model(model)
    alg = np.empty(md.N_ALGEBRAIC)

    def jac(u):
        def jacobian(t, x):
            return state_jacobian(x, u, m)
        return jacobian

    x = np.array(x0, dtype=np.float64)
    times, states = [], []
    t0 = 0.0
    for duration, u in segments:
        u = np.asarray(u, dtype=np.float64)
        n = int(round(duration / CONTROL_PERIOD_S))
        t_eval = t0 + CONTROL_PERIOD_S * np.arange(1, n + 1)

        def f(t, y, u=u):
            dx = np.empty(md.N_STATES)
            md.rhs_into(y, u, m.vector, m.arrays, alg, dx)
            return dx

        sol = solve_ivp(f, (t0, t_eval[-1]), x, method=method, t_eval=t_eval, rtol=rtol,
                        atol=md.STATE_SCALE * rtol, jac=jac(u))
        if not sol.success:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        times.append(sol.t)
        states.append(sol.y.T)
        x = sol.y[:, -1].copy()
        t0 = t_eval[-1]
    return np.concatenate(times), np.concatenate(states)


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


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state of the plant with the piston position frozen."""

    state: np.ndarray
    inputs: np.ndarray

    @property
    def p_piston_bar(self) -> float:
        return float(self.state[md.X_PP] / 1e5)

    @property
    def p_rod_bar(self) -> float:
        return float(self.state[md.X_PR] / 1e5)

    @property
    def piston_velocity_m_s(self) -> float:
        return float(self.state[md.X_VEL])

    @property
    def spool_piston(self) -> float:
        return float(self.state[md.X_SPP])


_FREE = np.array([i for i in range(md.N_STATES) if i != md.X_POS])


def _frozen_position_residual(free, position, u, m):
    x = np.empty(md.N_STATES)
    x[md.X_POS] = position
    x[_FREE] = free * md.STATE_SCALE[_FREE]
    dx = np.empty(md.N_STATES)
    md.rhs_into(x, u, m.vector, m.arrays, np.empty(md.N_ALGEBRAIC), dx)
    return dx[_FREE] / md.STATE_SCALE[_FREE]


def steady_state(position_m: float, servo_speed_rad_s: float, spool_piston: float = 0.0,
                 spool_rod: float = 0.0, model: md.PlantModel | SvdpParameters | None = None,
                 settle_s: float = 60.0, initial: np.ndarray | None = None) -> OperatingPoint:
    """Steady state at a frozen piston position for constant inputs.

    Marches the plant in time with the position held (``settle_s`` seconds: the flow-balance
    pole of the pressures is slow, about 0.03-0.2 rad/s, chapter 5), then polishes with a
    Newton-type root finder on the same right-hand side.
    """
    m = md.as_model(model)
    u = np.array([servo_speed_rad_s, spool_piston, spool_rod], dtype=np.float64)
    x = rest_state(position_m, m) if initial is None else np.array(initial, dtype=np.float64)
    x[md.X_POS] = position_m
    x[md.X_W] = servo_speed_rad_s
    x[md.X_WD] = 0.0
    x[md.X_SPP] = spool_piston
    x[md.X_SPR] = spool_rod
    chunk = np.tile(u, (100, 1))
    for _ in range(int(math.ceil(settle_s / (len(chunk) * CONTROL_PERIOD_S)))):
        x = simulate(x, chunk, m)[-1]
        if not np.all(np.isfinite(x)):
            raise RuntimeError("plant state stopped being finite while settling")
        x[md.X_POS] = position_m
    sol = optimize.root(_frozen_position_residual, x[_FREE] / md.STATE_SCALE[_FREE],
                        args=(position_m, u, m), method="hybr", tol=1e-12)
    if sol.success and np.all(np.isfinite(sol.x)):
        x[_FREE] = sol.x * md.STATE_SCALE[_FREE]
    return OperatingPoint(state=x, inputs=u)


def pressure_controlled_steady_state(position_m: float, servo_speed_rad_s: float, p_piston_pa: float = 25e5,
                                     model: md.PlantModel | SvdpParameters | None = None) -> OperatingPoint:
    """Steady state with the piston-side valve opening that holds ``p_piston_pa`` (table 5.1 +).

    Raises ValueError if even the closed valve leaves p_p below the target (omega > 0:
    the pressure cannot be raised by the valve, section 3.2).
    """
    m = md.as_model(model)
    closed = steady_state(position_m, servo_speed_rad_s, 0.0, model=m)
    if closed.state[md.X_PP] < p_piston_pa:
        raise ValueError(f"p_piston_pa={p_piston_pa} is out of reach: with the valve closed p_p settles at "
                         f"{closed.p_piston_bar:.2f} bar")
    cache = {}

    def error(spool):
        op = steady_state(position_m, servo_speed_rad_s, spool, model=m, settle_s=20.0, initial=closed.state)
        cache[spool] = op
        return op.state[md.X_PP] - p_piston_pa

    spool = optimize.brentq(error, 0.0, 1.0, xtol=1e-5)
    return cache.get(spool) or steady_state(position_m, servo_speed_rad_s, spool, model=m, initial=closed.state)


def steady_state_at_velocity(position_m: float, velocity_m_s: float,
                             model: md.PlantModel | SvdpParameters | None = None,
                             settle_s: float = 20.0) -> OperatingPoint:
    """Steady state with the servo speed solved so the piston moves at ``velocity_m_s``
    (valves closed). A tiny velocity in the direction the load pushes gives the "0 mm/s"
    holding state of table 5.1: the pumps just replace the leakage of the loaded chamber."""
    m = md.as_model(model)
    limit = m.params.servo_speed_limit_rad_s
    cache = {}

    def error(speed):
        op = steady_state(position_m, speed, model=m, settle_s=settle_s)
        cache[speed] = op
        return op.piston_velocity_m_s - velocity_m_s

    speed = optimize.brentq(error, -limit, limit, xtol=1e-6)
    return cache.get(speed) or steady_state(position_m, speed, model=m, settle_s=settle_s)


THESIS_STATES = (md.X_VEL, md.X_PP, md.X_PR, md.X_W, md.X_WD, md.X_SPP)
"""State vector of eq. (5.16): piston velocity, p_p, p_r, omega_m, d omega_m/dt, x_pV."""
THESIS_FROZEN = (md.A_QP1, md.A_QR1, md.A_QP2, md.A_QR2, md.A_QP3, md.A_QR3, md.A_QP4, md.A_QR4,
                 md.A_QP1S, md.A_QR1S, md.A_QP4S, md.A_QR4S, md.A_MEQ, md.A_FG)
"""Chapter 5's simplifications: relief and check valves inactive, M_eq and F_g constant."""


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
        states, frozen = tuple(int(i) for i in _FREE), ()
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
