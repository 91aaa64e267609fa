"""The Jacobian of the integrator's implicit states, and the dense LU of its 14 x 14 systems.

:data:`IMPLICIT_STATES` are the states the W-method of :mod:`svdp_gym.plant.stepper` integrates;
:func:`jacobian_into` differentiates the model's right-hand side over them by forward
differences, one evaluation per colour of :data:`JACOBIAN_COLOURS` (columns that share no row
of :data:`JACOBIAN_SPARSITY` are perturbed together).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from svdp_gym.plant.model import (
    N_STATES, STATE_SCALE, X_EP, X_EPP, X_ER, X_ERP, X_POS, X_PP, X_PPP, X_PR, X_PRP, X_QP1, X_QP4, X_QR1,
    X_QR4, X_VEL, rhs_into,
)

IMPLICIT_STATES = np.array([X_POS, X_VEL, X_PP, X_PR, X_PPP, X_PRP, X_QP1, X_QR1, X_QP4, X_QR4,
                            X_EP, X_ER, X_EPP, X_ERP], dtype=np.int64)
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
        # the air-release option's free air (zero rows when it is off); its columns are left
        # out: the free air changes over 0.1-10 s, so W treats it explicitly (a W-method keeps
        # its order with any W), and no sixth right-hand side is spent per Jacobian
        X_EP: (X_PP,),
        X_ER: (X_PR,),
        X_EPP: (X_PPP,),
        X_ERP: (X_PRP,),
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
        if not np.any(pattern[:, j]):
            continue  # a column no row reads is not perturbed (colour -1)
        used = {colours[k] for k in range(j) if np.any(pattern[:, j] & pattern[:, k])}
        colours[j] = next(c for c in range(pattern.shape[1]) if c not in used)
    return colours


_AT = {int(state): k for k, state in enumerate(IMPLICIT_STATES)}
I_POS, I_VEL, I_PP, I_PR, I_PPP, I_PRP, I_QP1, I_QR1, I_QP4, I_QR4 = (
    _AT[X_POS], _AT[X_VEL], _AT[X_PP], _AT[X_PR], _AT[X_PPP], _AT[X_PRP], _AT[X_QP1], _AT[X_QR1], _AT[X_QP4],
    _AT[X_QR4])
I_EP, I_ER, I_EPP, I_ERP = _AT[X_EP], _AT[X_ER], _AT[X_EPP], _AT[X_ERP]
"""Where each state sits among :data:`IMPLICIT_STATES` (the rows and columns of W)."""

JACOBIAN_SPARSITY = _sparsity()
"""Structural non-zeros of d f / d x over :data:`IMPLICIT_STATES` (rows, columns in that order)."""
JACOBIAN_COLOURS = _colour(JACOBIAN_SPARSITY)
"""5 colours for the 10 states with columns (the free air's are -1): 5 right-hand-side
evaluations per Jacobian."""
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


STRUCTURED = -1
"""``piv[0]`` after :func:`w_factor_inplace` took the structured elimination."""
_SMALLEST_PIVOT = 0.1
"""A structured pivot below this (they are >= 1 where the check valves and pumps act as
conductances) falls back to the pivoted dense LU."""


@njit(cache=True)
def w_factor_inplace(a, piv):
    """Factorise W = I - gamma h J (pattern :data:`JACOBIAN_SPARSITY` plus the diagonal) in place.

    The pattern is a tree with the piston at its root: each lagged flow and free air hangs on its volume,
    each pump-side volume on its chamber, both chambers on the piston. Eliminating from the
    leaves to the root (Schur complements on the diagonal, no fill) costs some 30 operations
    instead of the dense LU's 400; the pivots are >= 1 where the valves and pumps act as
    conductances (an M-matrix). If a pivot comes out small, the dense LU with partial
    pivoting takes over. False if W is singular. :func:`w_solve_inplace` solves with it."""
    d_qp4 = a[I_QP4, I_QP4]
    d_qr4 = a[I_QR4, I_QR4]
    d_qp1 = a[I_QP1, I_QP1]
    d_qr1 = a[I_QR1, I_QR1]
    d_ppp = a[I_PPP, I_PPP] - a[I_PPP, I_QP4] * a[I_QP4, I_PPP] / d_qp4
    d_prp = a[I_PRP, I_PRP] - a[I_PRP, I_QR4] * a[I_QR4, I_PRP] / d_qr4
    d_pp = a[I_PP, I_PP] - a[I_PP, I_PPP] * a[I_PPP, I_PP] / d_ppp - a[I_PP, I_QP1] * a[I_QP1, I_PP] / d_qp1
    d_pr = a[I_PR, I_PR] - a[I_PR, I_PRP] * a[I_PRP, I_PR] / d_prp - a[I_PR, I_QR1] * a[I_QR1, I_PR] / d_qr1
    a10 = a[I_VEL, I_POS] - a[I_VEL, I_PP] * a[I_PP, I_POS] / d_pp - a[I_VEL, I_PR] * a[I_PR, I_POS] / d_pr
    a11 = a[I_VEL, I_VEL] - a[I_VEL, I_PP] * a[I_PP, I_VEL] / d_pp - a[I_VEL, I_PR] * a[I_PR, I_VEL] / d_pr
    a00 = a[I_POS, I_POS]
    a01 = a[I_POS, I_VEL]
    det = a00 * a11 - a01 * a10
    smallest = min(d_qp4, d_qr4, d_qp1, d_qr1, d_ppp, d_prp, d_pp, d_pr)
    if not (smallest > _SMALLEST_PIVOT and abs(det) > 1e-6 * (abs(a00 * a11) + abs(a01 * a10))):
        return lu_factor_inplace(a, piv)
    a[I_QP4, I_QP4] = d_qp4
    a[I_QR4, I_QR4] = d_qr4
    a[I_QP1, I_QP1] = d_qp1
    a[I_QR1, I_QR1] = d_qr1
    a[I_PPP, I_PPP] = d_ppp
    a[I_PRP, I_PRP] = d_prp
    a[I_PP, I_PP] = d_pp
    a[I_PR, I_PR] = d_pr
    a[I_VEL, I_POS] = a10
    a[I_VEL, I_VEL] = a11
    piv[0] = STRUCTURED
    return True


@njit(cache=True)
def w_solve_inplace(a, piv, b):
    """Solve W z = b in place with the factors of :func:`w_factor_inplace`."""
    if piv[0] != STRUCTURED:
        lu_solve_inplace(a, piv, b)
        return
    b_ppp = b[I_PPP] - a[I_PPP, I_QP4] * b[I_QP4] / a[I_QP4, I_QP4]
    b_prp = b[I_PRP] - a[I_PRP, I_QR4] * b[I_QR4] / a[I_QR4, I_QR4]
    b_pp = b[I_PP] - a[I_PP, I_PPP] * b_ppp / a[I_PPP, I_PPP] - a[I_PP, I_QP1] * b[I_QP1] / a[I_QP1, I_QP1]
    b_pr = b[I_PR] - a[I_PR, I_PRP] * b_prp / a[I_PRP, I_PRP] - a[I_PR, I_QR1] * b[I_QR1] / a[I_QR1, I_QR1]
    b_vel = b[I_VEL] - a[I_VEL, I_PP] * b_pp / a[I_PP, I_PP] - a[I_VEL, I_PR] * b_pr / a[I_PR, I_PR]
    a00 = a[I_POS, I_POS]
    a01 = a[I_POS, I_VEL]
    a10 = a[I_VEL, I_POS]
    a11 = a[I_VEL, I_VEL]
    det = a00 * a11 - a01 * a10
    position = (b[I_POS] * a11 - a01 * b_vel) / det
    velocity = (a00 * b_vel - a10 * b[I_POS]) / det
    p_p = (b_pp - a[I_PP, I_POS] * position - a[I_PP, I_VEL] * velocity) / a[I_PP, I_PP]
    p_r = (b_pr - a[I_PR, I_POS] * position - a[I_PR, I_VEL] * velocity) / a[I_PR, I_PR]
    p_pp = (b_ppp - a[I_PPP, I_PP] * p_p) / a[I_PPP, I_PPP]
    p_rp = (b_prp - a[I_PRP, I_PR] * p_r) / a[I_PRP, I_PRP]
    b[I_QP1] = (b[I_QP1] - a[I_QP1, I_PP] * p_p) / a[I_QP1, I_QP1]
    b[I_QR1] = (b[I_QR1] - a[I_QR1, I_PR] * p_r) / a[I_QR1, I_QR1]
    b[I_QP4] = (b[I_QP4] - a[I_QP4, I_PPP] * p_pp) / a[I_QP4, I_QP4]
    b[I_QR4] = (b[I_QR4] - a[I_QR4, I_PRP] * p_rp) / a[I_QR4, I_QR4]
    b[I_EP] -= a[I_EP, I_PP] * p_p  # the free air hangs on its pressure (W's diagonal is 1 there)
    b[I_ER] -= a[I_ER, I_PR] * p_r
    b[I_EPP] -= a[I_EPP, I_PPP] * p_pp
    b[I_ERP] -= a[I_ERP, I_PRP] * p_rp
    b[I_POS] = position
    b[I_VEL] = velocity
    b[I_PP] = p_p
    b[I_PR] = p_r
    b[I_PPP] = p_pp
    b[I_PRP] = p_rp
