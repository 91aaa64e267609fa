"""The Jacobian of the integrator's implicit states, and the dense LU of its 10 x 10 systems.

:data:`IMPLICIT_STATES` are the states the W-method of :mod:`svdp_gym.plant.stepper` integrates;
:func:`jacobian_into` differentiates the model's right-hand side over them by forward
differences, one evaluation per colour of :data:`JACOBIAN_COLOURS` (columns that share no row
of :data:`JACOBIAN_SPARSITY` are perturbed together).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from svdp_gym.plant.model import (
    N_STATES, STATE_SCALE, X_POS, X_PP, X_PPP, X_PR, X_PRP, X_QP1, X_QP4, X_QR1, X_QR4, X_VEL, rhs_into,
)

IMPLICIT_STATES = np.array([X_POS, X_VEL, X_PP, X_PR, X_PPP, X_PRP, X_QP1, X_QR1, X_QP4, X_QR4], dtype=np.int64)
"""The states the W-method integrates; the rest (servo, spools) follow :func:`svdp_gym.plant.stepper.exact_states`."""
N_IMPLICIT = IMPLICIT_STATES.shape[0]


def _sparsity() -> np.ndarray:
    """Which implicit-state derivatives (rows) each implicit state (column) can change: the
    couplings of the balance equations (2.1), (2.5)-(2.8), (2.10), (2.14) and the component laws."""
    depends = {
        X_POS: (X_VEL,),
        X_VEL: (X_POS, X_VEL, X_PP, X_PR),
        X_PP: (X_POS, X_VEL, X_PP, X_PPP, X_QP1),
        X_PR: (X_POS, X_VEL, X_PR, X_PRP, X_QR1),
        X_PPP: (X_PP, X_PPP, X_QP4),
        X_PRP: (X_PR, X_PRP, X_QR4),
        X_QP1: (X_PP, X_QP1),
        X_QR1: (X_PR, X_QR1),
        X_QP4: (X_PPP, X_QP4),
        X_QR4: (X_PRP, X_QR4),
    }
    position = {int(state): k for k, state in enumerate(IMPLICIT_STATES)}
    pattern = np.zeros((N_IMPLICIT, N_IMPLICIT), dtype=np.bool_)
    for row, columns in depends.items():
        pattern[position[row], [position[c] for c in columns]] = True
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
"""Structural non-zeros of d f / d x over :data:`IMPLICIT_STATES` (rows, columns in that order)."""
JACOBIAN_COLOURS = _colour(JACOBIAN_SPARSITY)
"""5 colours for 10 states: 5 right-hand-side evaluations per Jacobian."""
N_COLOURS = int(JACOBIAN_COLOURS.max()) + 1


@njit(cache=True)
def jacobian_into(x, u, pv, tabs, f0, alg, xt, fj, jac):
    """Forward-difference Jacobian over :data:`IMPLICIT_STATES` at ``x`` (``f0 = f(x)``) by
    coloured columns. ``alg``, ``xt`` and ``fj`` are scratch."""
    for r in range(N_IMPLICIT):
        for col in range(N_IMPLICIT):
            jac[r, col] = 0.0
    for colour in range(N_COLOURS):
        for i in range(N_STATES):
            xt[i] = x[i]
        for col in range(N_IMPLICIT):
            if JACOBIAN_COLOURS[col] == colour:
                state = IMPLICIT_STATES[col]
                xt[state] += 1e-7 * max(abs(x[state]), STATE_SCALE[state])
        rhs_into(xt, u, pv, tabs, alg, fj)
        for col in range(N_IMPLICIT):
            if JACOBIAN_COLOURS[col] == colour:
                state = IMPLICIT_STATES[col]
                step = xt[state] - x[state]
                for r in range(N_IMPLICIT):
                    if JACOBIAN_SPARSITY[r, col]:
                        row = IMPLICIT_STATES[r]
                        jac[r, col] = (fj[row] - f0[row]) / step


@njit(cache=True)
def lu_solve_inplace(lu, piv, b):
    """Solve in place with the factors of :func:`lu_factor_inplace`."""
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
def lu_factor_inplace(a, piv):
    """LU with partial pivoting, in place; False if a pivot is 0."""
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
