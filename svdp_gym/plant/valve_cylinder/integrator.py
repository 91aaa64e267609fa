"""The valve-cylinder's integrator: adaptive linearly implicit steps over one control period.

The project's ROS34PW2 kernels (:mod:`svdp_gym.plant.integrator`) are compiled against the
SvDP's right-hand side and state layout, so this plant has a stiff integrator of its own, the
L-stable Rosenbrock pair of Shampine and Reichelt (1997, "The MATLAB ODE suite", the
``ode23s`` scheme): second order, with a third-order error estimate from one more
evaluation, one LU factorisation of W = I - h d J per step, d = 1 / (2 + sqrt 2). The
Jacobian J comes from forward differences of :func:`model.rates_into` at the start of each
step (eight states). Stiffness comes from the chamber and supply volumes behind the lands
(eigenvalues near -1e4 1/s in the laminar band), the reliefs and the spool.

- **Step control.** Steps are at most ``duration / substeps``; a step is accepted when its
  error estimate is within :data:`ABSOLUTE_TOLERANCE` (times the state scale) plus
  :data:`RELATIVE_TOLERANCE` |x| in every state, else redone shorter (exponent 1/3). The
  proposed length carries over to the next period.
- **Energy.** The ledger's rates are quadrature states whose Jacobian rows are left zero, for
  which the scheme reduces to the midpoint rule: E += h * rate(x + h/2 k1). Every rate is
  taken at the same stage state, so the ledger's balances (exact at every state,
  :func:`model.rates_into`) close to rounding, and the Radau cross-check
  (:func:`svdp_gym.plant.valve_cylinder.plant.reference_solution`) bounds their accuracy.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from svdp_gym.plant.valve_cylinder.model import N_RATES, N_STATES, STATE_SCALE, rates_into

ABSOLUTE_TOLERANCE = 1e-3
"""Per state, as a fraction of :data:`model.STATE_SCALE` (1 mbar, 10 micrometres, ...)."""
RELATIVE_TOLERANCE = 1e-4
MIN_STEP_S = 1e-8
"""Shortest step: one this short is accepted as it is."""
_D = 1.0 / (2.0 + math.sqrt(2.0))
_E32 = 6.0 + math.sqrt(2.0)


class Workspace:
    """The proposed step length (s, 0: none yet) and the counters (accepted, rejected steps)."""

    __slots__ = ("control", "counters")

    def __init__(self) -> None:
        self.control = np.zeros(1)
        self.counters = np.zeros(2, dtype=np.int64)

    def reset(self) -> None:
        self.control[:] = 0.0
        self.counters[:] = 0


@njit(cache=True)
def _lu_factor(a, piv):
    """In-place LU with partial pivoting of the small dense matrix ``a``."""
    n = a.shape[0]
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(a[i, k]) > abs(a[p, k]):
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        for i in range(k + 1, n):
            a[i, k] /= a[k, k]
            for j in range(k + 1, n):
                a[i, j] -= a[i, k] * a[k, j]


@njit(cache=True)
def _lu_solve(a, piv, b):
    """Solve in place a x = b with the factors of :func:`_lu_factor`."""
    n = a.shape[0]
    for k in range(n):  # the row swaps first: _lu_factor swaps whole rows, L's included
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for k in range(n):
        for i in range(k + 1, n):
            b[i] -= a[i, k] * b[k]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            b[i] -= a[i, j] * b[j]
        b[i] /= a[i, i]


@njit(cache=True)
def _step_error(x, x_new, err):
    worst = 0.0
    for i in range(N_STATES):
        tolerance = ABSOLUTE_TOLERANCE * STATE_SCALE[i] + RELATIVE_TOLERANCE * max(abs(x[i]), abs(x_new[i]))
        ratio = abs(err[i]) / tolerance
        if not ratio <= worst:  # also catches NaN
            worst = ratio if ratio == ratio else np.inf
    return worst


@njit(cache=True)
def advance(x, u, pv, tabs, sv, duration, substeps, energy, control, counters):
    """Advance ``x`` (in place) by ``duration`` under input ``u``; add the ledger to ``energy``.

    Returns False, with ``x`` and ``energy`` at the last accepted step, if the state stops being
    finite (or the step control fails below :data:`MIN_STEP_S`)."""
    n = N_STATES
    h_max = duration / substeps
    h = control[0] if control[0] > 0.0 else h_max
    f0 = np.empty(n)
    r0 = np.empty(N_RATES)
    rates_into(x, u, pv, tabs, sv, f0, r0)
    jac = np.empty((n, n))
    w = np.empty((n, n))
    piv = np.zeros(n, dtype=np.int64)
    fp = np.empty(n)
    xp = np.empty(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    x1 = np.empty(n)
    f1 = np.empty(n)
    r1 = np.empty(N_RATES)
    xn = np.empty(n)
    f2 = np.empty(n)
    r2 = np.empty(N_RATES)
    err = np.empty(n)
    t = 0.0
    fresh_jacobian = False
    while t < duration * (1.0 - 1e-12):
        if not fresh_jacobian:
            for j in range(n):
                delta = 1.5e-8 * max(abs(x[j]), STATE_SCALE[j])
                xp[:] = x
                xp[j] += delta
                rates_into(xp, u, pv, tabs, sv, fp, r2)
                for i in range(n):
                    jac[i, j] = (fp[i] - f0[i]) / delta
            fresh_jacobian = True
        h = min(h, h_max, duration - t)
        for i in range(n):
            for j in range(n):
                w[i, j] = -h * _D * jac[i, j]
            w[i, i] += 1.0
        _lu_factor(w, piv)
        k1[:] = f0
        _lu_solve(w, piv, k1)
        for i in range(n):
            x1[i] = x[i] + 0.5 * h * k1[i]
        rates_into(x1, u, pv, tabs, sv, f1, r1)
        for i in range(n):
            k2[i] = f1[i] - k1[i]
        _lu_solve(w, piv, k2)
        for i in range(n):
            k2[i] += k1[i]
            xn[i] = x[i] + h * k2[i]
        rates_into(xn, u, pv, tabs, sv, f2, r2)
        for i in range(n):
            k3[i] = f2[i] - _E32 * (k2[i] - f1[i]) - 2.0 * (k1[i] - f0[i])
        _lu_solve(w, piv, k3)
        for i in range(n):
            err[i] = h / 6.0 * (k1[i] - 2.0 * k2[i] + k3[i])
        worst = _step_error(x, xn, err)
        finite = True
        for i in range(n):
            if not math.isfinite(xn[i]):
                finite = False
        if (worst <= 1.0 and finite) or h <= MIN_STEP_S:
            if not finite:
                return False
            for i in range(N_RATES):
                energy[i] += h * r1[i]
            x[:] = xn
            f0[:] = f2
            t += h
            counters[0] += 1
            fresh_jacobian = False
            factor = 5.0 if worst == 0.0 else min(5.0, max(0.2, 0.9 * worst ** (-1.0 / 3.0)))
        else:
            counters[1] += 1
            factor = 0.2 if not finite or worst == np.inf else max(0.2, 0.9 * worst ** (-1.0 / 3.0))
        h = max(h * factor, MIN_STEP_S)
        control[0] = h
    return True
