"""Steady states of the plant: equilibria with the piston position frozen (thesis chapter 3, table 5.1).

:func:`steady_state` finds the one the plant settles in by pseudo-transient continuation and
Newton, checked on the returned state (:data:`STEADY_STATE_TOLERANCE`);
:func:`pressure_controlled_steady_state` solves the piston-side valve opening that holds a
target p_p (the 25 bar pressure control, table 5.1 +), :func:`steady_state_at_velocity` the
servo speed for a piston velocity.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

from svdp_gym.plant import model as md
from svdp_gym.plant.linearisation import FREE_STATES, state_jacobian
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.simulation import rest_state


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


_SETTLING = np.array([i for i in FREE_STATES if i not in (md.X_W, md.X_WD, md.X_SPP, md.X_SPR)])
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
