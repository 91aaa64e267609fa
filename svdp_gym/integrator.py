"""The 1 kHz integrator of the SvDP plant: ROS2 steps on the model's right-hand side.

The small pump-side volumes V_pP, V_rP behind check valves make the system stiff (eigenvalues
near -1e6 1/s while the check valves conduct), so explicit schemes would need microsecond
steps. Each 1 ms control period is split into ``substeps`` (default 2) steps of the two-stage
Rosenbrock method ROS2 (Verwer et al. 1999, gamma = 1 + 1/sqrt(2)): L-stable, second order
for any matrix W = I - gamma h J (a W-method), one LU factorisation per Jacobian. The
Jacobian comes from forward differences of the same right-hand side, 7 coloured evaluations
for 14 states (:data:`JACOBIAN_SPARSITY`), and serves at most two consecutive steps. A step
whose embedded error estimate on the pressures exceeds :data:`PRESSURE_ERROR_TOLERANCE_PA` (a
check valve opening inside the step, which the Jacobian at its start cannot see) is first
retried with a fresh Jacobian, then halved. The pump and valve energies are integrated along
the accepted steps (:data:`ENERGY_NAMES`).

The kernels take the packed model (``pv``, ``tabs`` of :class:`svdp_gym.model.PlantModel`)
and the Jacobian structure (:data:`svdp_gym.model.STATE_SCALE`, :data:`JACOBIAN_SPARSITY`,
:data:`JACOBIAN_COLOURS`) as arguments; :mod:`svdp_gym.plant` wraps them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.model import (
    N_ALGEBRAIC, N_STATES, POWER_NAMES, X_POS, X_PP, X_PPP, X_PR, X_PRP, X_QP1, X_QP4, X_QR1, X_QR4, X_SPP,
    X_SPR, X_VEL, X_W, X_WD, power_into, rhs_into,
)

_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)  # the L-stable choice of ROS2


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
