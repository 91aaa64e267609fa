"""Reference solution, steady states and linearisation, all on the plant's one right-hand side.

- :func:`reference_open_loop`: scipy ``solve_ivp`` (Radau, rtol 1e-8) on :func:`svdp_gym.plant.rhs`.
- :func:`steady_state`: the operating points of thesis chapter 3 / table 5.1, equilibria with
  the piston position frozen (the thesis' "steady piston velocity"), found by pseudo-transient
  continuation and Newton and checked on the returned state (:data:`STEADY_STATE_TOLERANCE`);
  :func:`pressure_controlled_steady_state` solves the piston-side valve opening that holds a
  target p_p (the 25 bar pressure control, table 5.1 +), :func:`steady_state_at_velocity` the
  servo speed for a piston velocity.
- :func:`linearize`: numeric Jacobian of the same right-hand side at an operating point, then
  the state-space and transfer-function models of chapter 5. ``assumptions="thesis"`` applies
  chapter 5's simplifications (check and relief valves inactive, pump-side pressures constant,
  gravity and M_eq constant: the states of eq. 5.16); ``"full"`` keeps every component.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize, signal
from scipy.integrate import solve_ivp

from svdp_gym.plant import model as md
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant import rest_state


def segment_inputs(segments: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """One input row per control period of piecewise-constant ``[(duration_s, u), ...]``
    (the input format of :func:`svdp_gym.plant.simulate`)."""
    return np.concatenate([np.tile(u, (int(round(d / CONTROL_PERIOD_S)), 1)) for d, u in segments])


def bang_bang_segments(period_ms: int, valve: bool, seed: int, servo_limit_rad_s: float,
                       duration_s: float = 1.0) -> list[tuple[float, np.ndarray]]:
    """The inputs an untrained RL agent gives: the servo at +-``servo_limit_rad_s`` with a random
    sign every ``period_ms``, the piston-side valve shut or (``valve``) shut / fully open at
    random at each switch; piecewise constant, for :func:`reference_open_loop`."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / CONTROL_PERIOD_S))
    segments, k = [], 0
    while k < n:
        periods = min(period_ms, n - k)
        sign = rng.choice([-1.0, 1.0])
        spool = float(rng.choice([0.0, 1.0])) if valve else 0.0
        segments.append((periods * CONTROL_PERIOD_S, np.array([sign * servo_limit_rad_s, spool, 0.0])))
        k += periods
    return segments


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
    """An equilibrium of the plant with the piston position frozen (the thesis' "steady piston
    velocity", chapter 3), as the solvers below return it."""

    state: np.ndarray
    inputs: np.ndarray
    residual: float
    """Largest |dx/dt| / STATE_SCALE (1/s) at ``state``, checked on the returned state."""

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


STEADY_STATE_TOLERANCE = 1e-6
"""Largest |dx/dt| / STATE_SCALE (1/s) accepted at a returned equilibrium, the position's
derivative (the velocity) left out: 1e-6 bar/s on the chamber pressures, 1e-8 m/s^2 on the
piston. The solver usually ends near 1e-10."""


class SteadyStateError(RuntimeError):
    """The solver found no equilibrium; ``state`` is where it stopped, ``residual`` the largest
    scaled derivative there (see :data:`STEADY_STATE_TOLERANCE`)."""

    def __init__(self, message: str, state: np.ndarray, residual: float) -> None:
        super().__init__(message)
        self.state = state
        self.residual = residual


_FREE = np.array([i for i in range(md.N_STATES) if i != md.X_POS])
_SETTLING = np.array([i for i in _FREE if i not in (md.X_W, md.X_WD, md.X_SPP, md.X_SPR)])
"""The states the equilibrium solver moves: the servo and the spools sit at their inputs."""


def steady_state_residual(state: np.ndarray, inputs: np.ndarray,
                          model: md.PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """dx/dt / STATE_SCALE (1/s) at ``state`` with the position held, so zero at an
    equilibrium; the position's entry (its derivative is the velocity) is set to 0."""
    m = md.as_model(model)
    dx = np.empty(md.N_STATES)
    md.rhs_into(np.asarray(state, dtype=np.float64), np.asarray(inputs, dtype=np.float64), m.vector, m.arrays,
                np.empty(md.N_ALGEBRAIC), dx)
    scaled = dx / md.STATE_SCALE
    scaled[md.X_POS] = 0.0
    return scaled


class _FrozenPosition:
    """The plant with the position (and the states not in ``free``) held, in the scaled free
    states z = x[free] / scale, about the full state ``x``."""

    def __init__(self, x: np.ndarray, u: np.ndarray, m: md.PlantModel, free: np.ndarray = _SETTLING) -> None:
        self.x = np.array(x, dtype=np.float64)
        self.u = u
        self.m = m
        self.free = free
        self.scale = md.STATE_SCALE[free]
        self._alg = np.empty(md.N_ALGEBRAIC)
        self._dx = np.empty(md.N_STATES)

    def state(self, z: np.ndarray) -> np.ndarray:
        x = self.x.copy()
        x[self.free] = z * self.scale
        return x

    def residual(self, z: np.ndarray) -> np.ndarray:
        md.rhs_into(self.state(z), self.u, self.m.vector, self.m.arrays, self._alg, self._dx)
        return self._dx[self.free] / self.scale

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        jac = state_jacobian(self.state(z), self.u, self.m)[np.ix_(self.free, self.free)]
        return jac * (self.scale[None, :] / self.scale[:, None])


def _settle(plant: _FrozenPosition, tol: float, max_steps: int) -> tuple[np.ndarray, float]:
    """Pseudo-transient continuation from ``plant.x``: implicit Euler steps whose length grows
    while Newton converges fast (so the iterate follows the plant's own settling and lands on
    the equilibrium it settles in, not on another root), then a Newton polish.

    Returns the full state and the pseudo-time covered."""
    z = plant.x[plant.free] / plant.scale
    identity = np.eye(z.size)
    f = plant.residual(z)
    dt, elapsed = 1e-3, 0.0
    for _ in range(max_steps):
        if np.max(np.abs(f)) < tol:
            break
        z_new = z.copy()
        converged = False
        for iteration in range(10):
            if iteration % 3 == 0:
                lu = linalg.lu_factor(identity - dt * plant.jacobian(z_new))
            step = linalg.lu_solve(lu, z + dt * plant.residual(z_new) - z_new)
            z_new += step
            if not np.all(np.isfinite(z_new)):
                break
            if np.max(np.abs(step)) < 1e-10 * max(1.0, np.max(np.abs(z_new))):
                converged = True
                break
        if converged:
            z, f, elapsed = z_new, plant.residual(z_new), elapsed + dt
            dt = min(dt * (4.0 if iteration < 3 else 1.5), 1e7)
        else:
            dt /= 8.0
    if np.max(np.abs(f)) > 1e-3 * tol:
        polished = optimize.root(plant.residual, z, jac=plant.jacobian, method="hybr", tol=1e-14)
        if np.all(np.isfinite(polished.x)):
            f_polished = plant.residual(polished.x)
            if np.max(np.abs(f_polished)) < np.max(np.abs(f)):
                z = polished.x
    return plant.state(z), elapsed


def _checked(x: np.ndarray, u: np.ndarray, m: md.PlantModel, tol: float, progress: str) -> OperatingPoint:
    """``x`` as an OperatingPoint if every scaled derivative is below ``tol``, else
    :class:`SteadyStateError` saying where the solver stopped."""
    check = steady_state_residual(x, u, m)
    worst = int(np.argmax(np.abs(check)))
    residual = float(np.abs(check[worst]))
    if not residual < tol:
        raise SteadyStateError(
            f"no equilibrium at {x[md.X_POS]} m, inputs {u.tolist()}: {progress} d({md.STATE_NAMES[worst]})/dt is "
            f"still {residual:.3g} of its scale per second (tolerance {tol:.3g}); p_p {x[md.X_PP] / 1e5:.2f} bar, "
            f"p_r {x[md.X_PR] / 1e5:.2f} bar, v {x[md.X_VEL]:.4g} m/s", x, residual)
    return OperatingPoint(state=x, inputs=u, residual=residual)


def _start(position_m: float, u: np.ndarray, m: md.PlantModel, initial: np.ndarray | None) -> np.ndarray:
    """Checked inputs; ``initial`` (default: at rest at ``position_m``) with the servo at speed
    and the spools at their inputs."""
    if not 0.0 <= position_m <= m.params.stroke_m:
        raise ValueError(f"position_m must be within [0, {m.params.stroke_m}] m, got {position_m}")
    limit = m.params.servo_speed_limit_rad_s
    if not -limit <= u[0] <= limit:
        raise ValueError(f"servo_speed_rad_s must be within [-{limit:.6g}, {limit:.6g}] rad/s, got {u[0]}")
    for name, value in (("spool_piston", u[1]), ("spool_rod", u[2])):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be within [0, 1], got {value}")
    x = rest_state(position_m, m) if initial is None else np.array(initial, dtype=np.float64)
    x[md.X_POS] = position_m
    x[md.X_W] = u[0]
    x[md.X_WD] = 0.0
    x[md.X_SPP] = u[1]
    x[md.X_SPR] = u[2]
    return x


def steady_state(position_m: float, servo_speed_rad_s: float, spool_piston: float = 0.0,
                 spool_rod: float = 0.0, model: md.PlantModel | SvdpParameters | None = None,
                 initial: np.ndarray | None = None, tol: float = STEADY_STATE_TOLERANCE,
                 max_steps: int = 400) -> OperatingPoint:
    """The equilibrium the plant settles in at a frozen piston position for constant inputs.

    Starts from ``initial`` (default: at rest at ``position_m``, the servo at speed) and takes
    implicit Euler steps of growing length (the flow-balance pole of the pressures is slow,
    about 0.03-0.2 rad/s, chapter 5, and with the valve shut at negative speed the pressures
    may climb to a relief setting, figure 3.8), then polishes with Newton. Raises
    :class:`SteadyStateError` unless every derivative of the returned state (scaled by
    STATE_SCALE, the position's left out) is below ``tol``.
    """
    m = md.as_model(model)
    u = np.array([servo_speed_rad_s, spool_piston, spool_rod], dtype=np.float64)
    x, elapsed = _settle(_FrozenPosition(_start(position_m, u, m, initial), u, m), tol, max_steps)
    return _checked(x, u, m, tol, f"after up to {max_steps} implicit steps ({elapsed:.3g} s of pseudo-time)")


_HELD_P_PISTON = np.array([i for i in _SETTLING if i != md.X_PP])


def pressure_controlled_steady_state(position_m: float, servo_speed_rad_s: float, p_piston_pa: float = 25e5,
                                     model: md.PlantModel | SvdpParameters | None = None,
                                     tol: float = STEADY_STATE_TOLERANCE, max_steps: int = 400) -> OperatingPoint:
    """Equilibrium with the piston-side valve opening that holds ``p_piston_pa`` (table 5.1 +).

    Solved with p_p held at the target: the other states settle (the valve flow enters the
    piston-chamber balance only), then the opening is the root of d p_p/dt in [0, 1]. The
    equilibrium need not be stable with the valve frozen (at 750 mm, -250 rpm it is not: the
    open-loop plant runs to the relief setting or to the floor), which is why p_p is held rather
    than the opening swept. Raises ValueError if no opening in [0, 1] holds the target: with
    the valve closed p_p still falls (omega > 0, the valve cannot raise the pressure, section
    3.2), or even the fully open valve cannot drain the pumps' flow imbalance.
    """
    m = md.as_model(model)
    u = np.array([servo_speed_rad_s, 0.0, 0.0])
    x = _start(position_m, u, m, None)
    x[md.X_PP] = p_piston_pa
    x, elapsed = _settle(_FrozenPosition(x, u, m, _HELD_P_PISTON), tol, max_steps)

    def rise(spool):
        x[md.X_SPP] = u[1] = spool
        return steady_state_residual(x, u, m)[md.X_PP]

    closed, opened = rise(0.0), rise(1.0)
    if not closed > 0.0 > opened:
        reason = ("with the valve closed p_p still falls" if closed <= 0.0
                  else "even the fully open valve cannot drain the pumps' flow imbalance")
        raise ValueError(f"p_piston_pa={p_piston_pa} is out of reach: {reason} (d p_p/dt {closed * 1e5:.4g} Pa/s "
                         f"closed, {opened * 1e5:.4g} Pa/s fully open)")
    rise(optimize.brentq(rise, 0.0, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps))
    return _checked(x, u.copy(), m, tol, f"with p_p held, after up to {max_steps} implicit steps "
                                         f"({elapsed:.3g} s of pseudo-time),")


def steady_state_at_velocity(position_m: float, velocity_m_s: float,
                             model: md.PlantModel | SvdpParameters | None = None,
                             tol: float = STEADY_STATE_TOLERANCE) -> OperatingPoint:
    """Equilibrium with the servo speed solved so the piston moves at ``velocity_m_s``
    (valves closed). A tiny velocity in the direction the load pushes gives the "0 mm/s"
    holding state of table 5.1: the pumps just replace the leakage of the loaded chamber.

    Brent's method on the servo speed, each equilibrium continued from the nearest one found.
    Raises ValueError if no servo speed within the limit gives ``velocity_m_s``."""
    m = md.as_model(model)
    limit = m.params.servo_speed_limit_rad_s
    found = {}

    def error(speed):
        nearest = min(found, key=lambda k: abs(k - speed)) if found else None
        found[speed] = steady_state(position_m, speed, model=m, tol=tol,
                                    initial=None if nearest is None else found[nearest].state)
        return found[speed].piston_velocity_m_s - velocity_m_s

    if error(-limit) * error(limit) > 0.0:
        low, high = found[-limit].piston_velocity_m_s, found[limit].piston_velocity_m_s
        raise ValueError(f"velocity_m_s={velocity_m_s} is out of reach: within the servo limit the piston settles "
                         f"between {low:.4g} and {high:.4g} m/s")
    speed = optimize.brentq(error, -limit, limit, xtol=1e-9, rtol=4 * np.finfo(float).eps)
    if speed not in found:
        error(speed)
    op = found[speed]
    if abs(op.piston_velocity_m_s - velocity_m_s) > 1e-6 * max(abs(velocity_m_s), 1e-3):
        raise SteadyStateError(f"the settled velocity jumps at {speed:.6g} rad/s: {op.piston_velocity_m_s:.6g} m/s "
                               f"instead of {velocity_m_s} m/s", op.state, op.residual)
    return op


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
