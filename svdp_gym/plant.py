"""The nonlinear SvDP plant: one pure right-hand side and its 1 kHz integrator.

The dynamics are ``f(t, x, u, model) -> dx/dt`` (:func:`rhs`), the form scipy's ``solve_ivp``
and python-control's ``nlsys`` take. The same numba kernel drives the fast fixed-step
integrator (:class:`SvdpPlant`), the reference solver, the steady-state solver and the
linearisation (:mod:`svdp_gym.analysis`).

State vector (SI units), see :data:`STATE_NAMES`; inputs ``u = [servo speed reference (rad/s),
piston-side spool reference (0..1), rod-side spool reference (0..1)]``.

Integrator: the small pump-side volumes V_pP, V_rP behind check valves make the system stiff
(eigenvalues near -1e6 1/s while the check valves conduct), so explicit schemes would need
microsecond steps. Each 1 ms control period is split into ``substeps`` (default 2) steps of the
two-stage Rosenbrock method ROS2 (Verwer et al. 1999, gamma = 1 + 1/sqrt(2)): L-stable,
second order for any matrix W = I - gamma h J (a W-method), one LU factorisation per Jacobian.
The Jacobian comes from forward differences of the same right-hand side, 7 coloured
evaluations for 14 states (:data:`JACOBIAN_SPARSITY`), and serves at most two consecutive
steps. A step whose embedded error estimate on the pressures exceeds
:data:`PRESSURE_ERROR_TOLERANCE_PA` (a check valve opening inside the step, which the
Jacobian at its start cannot see) is first retried with a fresh Jacobian, then halved.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from svdp_gym.model import (
    A_BP, A_BPP, A_BR, A_BRP, A_EP, A_ER, A_FF, A_FG, A_FS, A_MEQ, A_QP1, A_QP1S, A_QP2, A_QP3, A_QP4,
    A_QP4S, A_QPL, A_QPP, A_QPV, A_QR1, A_QR1S, A_QR2, A_QR3, A_QR4, A_QR4S, A_QRL, A_QRP, A_QRV,
    ALGEBRAIC_NAMES, N_ALGEBRAIC, N_INPUTS, N_STATES, POWER_NAMES, STATE_NAMES, STATE_SCALE, X_POS, X_PP,
    X_PPP, X_PR, X_PRP, X_QP1, X_QP4, X_QR1, X_QR4, X_SPP, X_SPR, X_VEL, X_W, X_WD, PlantModel,
    algebraic_into, as_model, compile_model, derivative_into, power_into, rhs_into,
)
from svdp_gym.parameters import SvdpParameters
from svdp_gym.tables import LookupTables

CONTROL_PERIOD_S = 1e-3

_JACOBIAN_SCALE = STATE_SCALE
_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def _sparsity() -> np.ndarray:
    """Which state derivatives (rows) each state (column) can change: the couplings of the
    balance equations (2.1), (2.5)-(2.8), (2.10), (2.14), (2.15) and the component laws."""
    depends = {
        X_POS: (X_VEL,),
        X_VEL: (X_POS, X_VEL, X_PP, X_PR),
        X_PP: (X_POS, X_VEL, X_PP, X_PPP, X_W, X_SPP, X_QP1),
        X_PR: (X_POS, X_VEL, X_PR, X_PRP, X_W, X_SPR, X_QR1),
        X_PPP: (X_PP, X_PPP, X_W, X_QP4),
        X_PRP: (X_PR, X_PRP, X_W, X_QR4),
        X_W: (X_WD,),
        X_WD: (X_W, X_WD),
        X_SPP: (X_SPP,),
        X_SPR: (X_SPR,),
        X_QP1: (X_PP, X_QP1),
        X_QR1: (X_PR, X_QR1),
        X_QP4: (X_PPP, X_QP4),
        X_QR4: (X_PRP, X_QR4),
    }
    pattern = np.zeros((N_STATES, N_STATES), dtype=np.bool_)
    for row, columns in depends.items():
        pattern[row, list(columns)] = True
    return pattern


def _colour(pattern: np.ndarray) -> np.ndarray:
    """Greedy column colouring (Curtis-Powell-Reid): columns of one colour share no row, so one
    perturbed right-hand side gives all their Jacobian columns at once."""
    colours = -np.ones(pattern.shape[1], dtype=np.int64)
    for j in range(pattern.shape[1]):
        used = {colours[k] for k in range(j) if np.any(pattern[:, j] & pattern[:, k])}
        colours[j] = next(c for c in range(pattern.shape[1]) if c not in used)
    return colours


JACOBIAN_SPARSITY = _sparsity()
JACOBIAN_COLOURS = _colour(JACOBIAN_SPARSITY)
"""7 colours for 14 states: 8 right-hand-side evaluations per Jacobian instead of 15."""


@njit(cache=True)
def jacobian_into(x, u, pv, tabs, f0, jac_scale, sparsity, colours, n_colours, alg, xt, fj, jac):
    """Forward-difference Jacobian of the rhs at ``x`` (``f0 = f(x)``) by coloured columns."""
    n = x.shape[0]
    steps = np.empty(n)
    for j in range(n):
        steps[j] = 1e-7 * max(abs(x[j]), jac_scale[j])
    for colour in range(n_colours):
        for i in range(n):
            xt[i] = x[i]
        for j in range(n):
            if colours[j] == colour:
                xt[j] += steps[j]
        rhs_into(xt, u, pv, tabs, alg, fj)
        for j in range(n):
            if colours[j] == colour:
                for i in range(n):
                    jac[i, j] = (fj[i] - f0[i]) / steps[j] if sparsity[i, j] else 0.0


@njit(cache=True)
def _lu_solve_inplace(lu, piv, b):
    n = b.shape[0]
    for i in range(n):
        k = piv[i]
        tmp = b[i]
        b[i] = b[k]
        b[k] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= lu[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * b[j]
        b[i] = s / lu[i, i]


@njit(cache=True)
def _lu_factor_inplace(a, piv):
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
        pivot = a[k, k]
        if pivot == 0.0:
            return False
        for i in range(k + 1, n):
            a[i, k] /= pivot
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
    return True


ENERGY_NAMES = ("pump_hydraulic_energy_j", "valve_throttled_energy_j", "relief_throttled_energy_j")


@njit(cache=True)
def _accumulate_energy(x, alg, pv, h, energy, power):
    power_into(x, alg, pv, power)
    energy[0] += h * (power[0] + power[1])
    energy[1] += h * (power[2] + power[3])
    energy[2] += h * power[4]


PRESSURE_ERROR_TOLERANCE_PA = 3e4
"""Local error bound of one ROS2 step on the four pressures (embedded first-order estimate).

A check valve that opens inside a step is invisible to the Jacobian taken at its start (zero
conductance while closed): when the spring check valve of a pump volume closes with its lagged
flow still draining V_pP, the step overshoots far past the suction valve's opening, to -50 bar
and below at 2 sub-steps, and the floored bulk modulus (0.1 bar) then keeps it there for tens
of milliseconds. A step whose estimate exceeds this bound (0.3 bar) is retried with a fresh
Jacobian, then redone as two halves (down to 1/64 of the sub-step). Smooth runs are nearly
untouched (the step tests of appendix B.4); uniformly random actions split several per cent of
the sub-steps. 0.2 bar cost 20 % of the env's speed under random actions; 0.5 bar let the
results of the V_pP = 0.05 l and 0.2 l variants differ by numerical noise alone."""
_MAX_HALVINGS = 6


@njit(cache=True)
def _ros2_step(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, k1, k2, xt, w, piv,
               x_new, fresh):
    """One ROS2 step of length ``h`` from ``x`` into ``x_new``. Returns the largest pressure
    error estimate |x_new - (x + h k1)| (Pa), or -1.0 if the step failed (singular, not finite).

    ``fresh`` False reuses the factorised ``w`` of the previous step of the same ``h`` (a W-method
    stays second order with any W; the error estimate still guards the step)."""
    n = x.shape[0]
    if fresh:
        if not _factor_w(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, xt, w, piv):
            return -1.0
    for i in range(n):
        k1[i] = f0[i]
    _lu_solve_inplace(w, piv, k1)
    for i in range(n):
        xt[i] = x[i] + h * k1[i]
    rhs_into(xt, u, pv, tabs, alg, fj)
    for i in range(n):
        k2[i] = fj[i] - 2.0 * k1[i]
    _lu_solve_inplace(w, piv, k2)
    for i in range(n):
        x_new[i] = x[i] + h * (1.5 * k1[i] + 0.5 * k2[i])
        if not math.isfinite(x_new[i]):
            return -1.0
    error = 0.0
    for i in range(X_PP, X_PRP + 1):
        error = max(error, abs(0.5 * h * (k1[i] + k2[i])))
    return error


@njit(cache=True)
def _factor_w(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, xt, w, piv):
    """W = I - gamma h J at ``x`` (``f0 = f(x)``), LU-factorised in place. False if singular."""
    n = x.shape[0]
    jacobian_into(x, u, pv, tabs, f0, jac_scale, sparsity, colours, n_colours, alg, xt, fj, w)
    for i in range(n):
        # A positive diagonal entry is the d(beta)/dp term of a chamber being compressed at
        # low pressure (appendix C.1's K_beta, growth rates of ~1e3-1e4 1/s below 1 bar).
        # With gamma h J_ii > 1 it would flip the sign of the step and create spurious fixed
        # points; ROS2 is a W-method (order 2 for any W), so that entry is left explicit.
        if w[i, i] > 0.0:
            w[i, i] = 0.0
        for j in range(n):
            w[i, j] *= -_GAMMA * h
        w[i, i] += 1.0
    return _lu_factor_inplace(w, piv)


@njit(cache=True)
def advance(x, u, pv, tabs, duration, substeps, jac_scale, sparsity, colours, energy):
    """Advance ``x`` in place by ``duration`` seconds with ``substeps`` ROS2 steps.

    A sub-step whose pressure error estimate exceeds :data:`PRESSURE_ERROR_TOLERANCE_PA` is
    redone in halves (see there). Adds to ``energy`` (see :data:`ENERGY_NAMES`) the pump
    hydraulic energy and the energy throttled in the proportional and relief valves, sampled
    at each step's start. Returns False if a step stopped being finite (``x`` then holds the
    last finite step, partly advanced).
    """
    n = x.shape[0]
    big_h = duration / substeps
    alg = np.empty(N_ALGEBRAIC)
    f0 = np.empty(n)
    fj = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    xt = np.empty(n)
    x_new = np.empty(n)
    step_energy = np.empty(3)
    power = np.empty(len(POWER_NAMES))
    w = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    n_colours = int(colours.max()) + 1
    factored_h = -1.0
    reused = False
    for _ in range(substeps):
        # Steps of big_h / 2**level; done counts the finished ones at the current level.
        level = 0
        done = 0
        while done < (1 << level):
            h = big_h / (1 << level)
            rhs_into(x, u, pv, tabs, alg, f0)
            for i in range(3):
                step_energy[i] = 0.0
            _accumulate_energy(x, alg, pv, h, step_energy, power)  # before the Jacobian reuses alg
            # a Jacobian serves at most one following step of the same length (age <= h)
            fresh = h != factored_h or reused
            error = _ros2_step(x, u, pv, tabs, h, jac_scale, sparsity, colours, n_colours, alg, f0, fj, k1,
                               k2, xt, w, piv, x_new, fresh)
            factored_h = h
            reused = not fresh
            rejected = error < 0.0 or error > PRESSURE_ERROR_TOLERANCE_PA
            if rejected and not fresh:  # retry with a Jacobian of this state before halving
                factored_h = -1.0
                continue
            if rejected and level < _MAX_HALVINGS:
                factored_h = -1.0
                level += 1
                done *= 2
                continue
            if error < 0.0:
                return False
            for i in range(3):
                energy[i] += step_energy[i]
            for i in range(n):
                x[i] = x_new[i]
            done += 1
    return True


@njit(cache=True)
def run_open_loop(x, inputs, pv, tabs, substeps, jac_scale, sparsity, colours, record):
    """Apply one row of ``inputs`` per 1 ms period; write the state after each into ``record``."""
    energy = np.zeros(3)
    for k in range(inputs.shape[0]):
        if not advance(x, inputs[k], pv, tabs, CONTROL_PERIOD_S, substeps, jac_scale, sparsity, colours, energy):
            return k
        record[k, :] = x
    return inputs.shape[0]


def simulate(x0: np.ndarray, inputs: np.ndarray, model: PlantModel | SvdpParameters | None = None,
             substeps: int = 2) -> np.ndarray:
    """Open-loop run with the fast integrator: one row of ``inputs`` (N, 3) per 1 ms period.

    Returns the states after each period, shape (N, 14); rows after a non-finite state are NaN.
    Inputs are used as given (no clipping).
    """
    m = _model(model)
    x = np.array(x0, dtype=np.float64)
    u = np.ascontiguousarray(inputs, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must have shape (N, {N_INPUTS}), got {u.shape}")
    record = np.full((u.shape[0], N_STATES), np.nan)
    run_open_loop(x, u, m.vector, m.arrays, substeps, _JACOBIAN_SCALE, JACOBIAN_SPARSITY, JACOBIAN_COLOURS, record)
    return record


_model = as_model


def rhs(t: float, x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """dx/dt of the full nonlinear model (t is unused: the plant is time invariant)."""
    m = _model(model)
    dx = np.empty(N_STATES)
    rhs_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), m.vector, m.arrays,
             np.empty(N_ALGEBRAIC), dx)
    return dx


def algebraic(x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> dict[str, float]:
    """Named flows, bulk moduli and forces at state ``x`` (SI units)."""
    m = _model(model)
    alg = np.empty(N_ALGEBRAIC)
    algebraic_into(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64), m.vector, m.arrays, alg)
    return dict(zip(ALGEBRAIC_NAMES, alg.tolist()))


def rest_state(position_m: float, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """The piston at rest at ``position_m``: the low chamber at the 2.5 bar anti-cavitation
    floor, the other holding the gravity load (table 5.1's 0 mm/s rows), pump volumes at the
    spring check-valve cracking pressure."""
    m = _model(model)
    p = m.params
    if not 0.0 <= position_m <= p.stroke_m:
        raise ValueError(f"position_m must be within [0, {p.stroke_m}] m, got {position_m}")
    floor = p.spring_check_valve_crack_pa + p.tank_pressure_pa
    gravity = float(np.interp(position_m, m.tables.position_grid_m, m.tables.gravity_force_n))
    if gravity >= 0.0:
        p_rod = floor
        p_piston = (gravity + p.rod_area_m2 * p_rod) / p.piston_area_m2
    else:
        p_piston = floor
        p_rod = (p.piston_area_m2 * p_piston - gravity) / p.rod_area_m2
    x = np.zeros(N_STATES)
    x[X_POS] = position_m
    x[X_PP] = p_piston
    x[X_PR] = p_rod
    x[X_PPP] = floor
    x[X_PRP] = floor
    return x


@dataclass(frozen=True)
class StepClipping:
    """Which inputs of the last :meth:`SvdpPlant.step` were outside their physical range."""

    servo_speed: bool
    spool_piston: bool
    spool_rod: bool

    @property
    def any(self) -> bool:
        return self.servo_speed or self.spool_piston or self.spool_rod


class SvdpPlant:
    """Stateful 1 kHz wrapper: ``step`` advances exactly one control period (1 ms).

    Inputs beyond the physical range are clipped (servo +-3000 rpm, spools 0..1) and the
    clipping is returned; NaN or infinite inputs raise ValueError and leave the state as it was.
    """

    def __init__(self, params: SvdpParameters = SvdpParameters(), tables: LookupTables | None = None,
                 substeps: int = 2) -> None:
        if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or not 1 <= substeps <= 1000:
            raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
        self._tables = tables
        self.model = compile_model(params, tables)
        self.substeps = int(substeps)
        self._u = np.zeros(N_INPUTS)
        self.energy_j = np.zeros(3)
        """Running integrals since reset, see :data:`ENERGY_NAMES`."""
        self.state = rest_state(0.1, self.model)
        self.time_s = 0.0

    @property
    def params(self) -> SvdpParameters:
        return self.model.params

    def set_params(self, params: SvdpParameters) -> None:
        """Swap the parameters (randomisation); the state is kept."""
        self.model = compile_model(params, self._tables)

    def reset(self, state: np.ndarray | None = None, position_m: float = 0.1) -> np.ndarray:
        """Restart from ``state`` (copied) or from rest at ``position_m``."""
        if state is None:
            new_state = rest_state(position_m, self.model)
        else:
            new_state = np.array(state, dtype=np.float64)
            if new_state.shape != (N_STATES,) or not np.all(np.isfinite(new_state)):
                raise ValueError(f"state must be a finite array of shape ({N_STATES},)")
        self.state = new_state
        self.time_s = 0.0
        self._u[:] = 0.0
        self.energy_j[:] = 0.0
        return self.state.copy()

    def step(self, servo_speed_ref_rad_s: float, spool_piston: float, spool_rod: float = 0.0) -> tuple[bool, StepClipping]:
        """Advance 1 ms. Returns (state finite, clipping). The state is updated in place."""
        limit = self.model.params.servo_speed_limit_rad_s
        for name, value in (("servo_speed_ref_rad_s", servo_speed_ref_rad_s), ("spool_piston", spool_piston),
                            ("spool_rod", spool_rod)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        servo = min(max(servo_speed_ref_rad_s, -limit), limit)
        spool_p = min(max(spool_piston, 0.0), 1.0)
        spool_r = min(max(spool_rod, 0.0), 1.0)
        clipping = StepClipping(servo != servo_speed_ref_rad_s, spool_p != spool_piston, spool_r != spool_rod)
        return self.advance_period(servo, spool_p, spool_r), clipping

    def advance_period(self, servo_speed_ref_rad_s: float, spool_piston: float, spool_rod: float) -> bool:
        """The hot path of :meth:`step` for callers that already validated and limited the
        inputs (the env): no checks, no clipping report. Returns whether the state is finite."""
        u = self._u
        u[0] = servo_speed_ref_rad_s
        u[1] = spool_piston
        u[2] = spool_rod
        self.time_s += CONTROL_PERIOD_S
        return advance(self.state, u, self.model.vector, self.model.arrays, CONTROL_PERIOD_S,
                       self.substeps, _JACOBIAN_SCALE, JACOBIAN_SPARSITY, JACOBIAN_COLOURS, self.energy_j)

    def outputs(self) -> dict[str, float]:
        """Every state and derived quantity (flows, pump hydraulic power, throttled power)."""
        alg = np.empty(N_ALGEBRAIC)
        algebraic_into(self.state, self._u, self.model.vector, self.model.arrays, alg)
        power = np.empty(len(POWER_NAMES))
        power_into(self.state, alg, self.model.vector, power)
        out = dict(zip(STATE_NAMES, self.state.tolist()))
        out.update(zip(ALGEBRAIC_NAMES, alg.tolist()))
        out.update(zip(POWER_NAMES, power.tolist()))
        return out
