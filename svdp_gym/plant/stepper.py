"""One step of the Rosenbrock W-method ROS34PW2 over the implicit states, and its error estimate.

Four stages, third order for any Jacobian approximation W, L-stable, with an embedded
second-order solution (Rang and Angermann 2005). The servo and the spools are not stepped:
:func:`exact_states` solves them in closed form and the stages see them as known functions of
time. :data:`ABSOLUTE_TOLERANCE` and :data:`RELATIVE_TOLERANCE` scale the error estimate that
:func:`ros34pw2_step` returns; :mod:`svdp_gym.plant.integrator` accepts or redoes the step.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from svdp_gym.plant.jacobian import IMPLICIT_STATES, N_IMPLICIT, w_factor_inplace, w_solve_inplace
from svdp_gym.plant.model import (
    N_QUADRATURE, N_STATES, P_TPDV, P_WN, P_ZETA, X_SPP, X_SPR, X_W, X_WD, quadrature_into, rhs_into,
)

def _ros34pw2() -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ROS34PW2 (Rang and Angermann, BIT 45, 2005, table 4.2) in the form that needs no
    Jacobian-vector products: (I - gamma h J) U_i = gamma h f(x + sum_j a_ij U_j)
    + gamma sum_j c_ij U_j, x_new = x + sum_i m_i U_i, error estimate sum_i e_i U_i.
    Returns gamma, a, c, m, e and the stage times (fractions of h)."""
    gamma = 4.3586652150845900e-01
    alpha = np.zeros((4, 4))
    alpha[1, 0] = 8.7173304301691801e-01
    alpha[2, 0] = 8.4457060015369423e-01
    alpha[2, 1] = -1.1299064236484185e-01
    alpha[3, 2] = 1.0
    big_gamma = np.diag(np.full(4, gamma))
    big_gamma[1, 0] = -8.7173304301691801e-01
    big_gamma[2, 0] = -9.0338057013044082e-01
    big_gamma[2, 1] = 5.4180672388095326e-02
    big_gamma[3, 0] = 2.4212380706095346e-01
    big_gamma[3, 1] = -1.2232505839045147e+00
    big_gamma[3, 2] = 5.4526025533510214e-01
    b = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, gamma])
    b_embedded = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
    inverse = np.linalg.inv(big_gamma)
    a = np.ascontiguousarray(alpha @ inverse)
    c = np.ascontiguousarray(np.diag(np.full(4, 1.0 / gamma)) - inverse)
    m = b @ inverse
    e = m - b_embedded @ inverse
    return gamma, a, c, m, e, alpha.sum(axis=1)


_GAMMA, _A, _C, _M, _E, _NODES = _ros34pw2()
N_STAGES = _M.shape[0]
_EXACT = (X_W, X_WD, X_SPP, X_SPR)
"""The states :func:`exact_states` writes."""

ABSOLUTE_TOLERANCE = np.array([1.5e-6, 1.5e-5, 3.5e2, 3.5e2, 3.5e2, 3.5e2, 5e-8, 5e-8, 5e-8, 5e-8,
                               1e-6, 1e-6, 1e-6, 1e-6])
"""Local error bound per implicit state, in its unit (m, m/s, Pa, Pa, Pa, Pa, m^3/s x 4, and
the free air of the air-release option, 1 x 4: 0.1 ppm of air, exact 0 when it is off).

3.5 mbar on every pressure, the pump-side volumes included: their pressure hangs on the
balance of the pump flow and the spring check valve's lagged flow through a volume of 0.1 l,
so a flow error of 1e-5 m^3/s moves it by about 2 bar per millisecond near 1 bar, and the
chambers' pressure level integrates every flow error (its pole is at 0.03-0.2 rad/s, chapter
5). The lagged flows are held to 5e-8 m^3/s for that reason. Bounds twice as loose held the
seed-0 table but let bang-bang inputs from 100 mm end up to 0.238 bar rms off in the chambers,
beyond appendix B.4's 0.2 bar (docs/model.md, section 6.2)."""
RELATIVE_TOLERANCE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5e-4, 1.5e-4, 1.5e-4, 1.5e-4, 0.0, 0.0, 0.0, 0.0])
"""Relative part of the bound (of the larger of |x| before and after the step)."""


@njit(cache=True)
def exact_states(x0, u, pv, tau, out):
    """Servo speed, acceleration and both spools ``tau`` seconds after ``x0`` for constant ``u``
    (into the same entries of ``out``): eq. (2.15) and the spool lags solved in closed form."""
    wn = pv[P_WN]
    s = -pv[P_ZETA] * wn  # the eigenvalues are s +- q
    q_squared = s * s - wn * wn
    e0 = x0[X_W] - u[0]
    de0 = x0[X_WD]
    arg_squared = q_squared * tau * tau
    if abs(arg_squared) < 1e-8:  # near critical damping: the series of cosh and sinh / q
        cosine = 1.0 + 0.5 * arg_squared
        sine = tau * (1.0 + arg_squared / 6.0)
        decay = math.exp(s * tau)
        cosine *= decay
        sine *= decay
    elif q_squared < 0.0:
        q = math.sqrt(-q_squared)
        decay = math.exp(s * tau)
        cosine = decay * math.cos(q * tau)
        sine = decay * math.sin(q * tau) / q
    else:  # overdamped; e^(s tau) cosh(q tau) without overflow
        q = math.sqrt(q_squared)
        fast = math.exp((s - q) * tau)
        slow = math.exp((s + q) * tau)
        cosine = 0.5 * (slow + fast)
        sine = 0.5 * (slow - fast) / q
    # expm(A tau) with A = [[0, 1], [-wn^2, 2 s]] is cosine I + sine (A - s I)
    out[X_W] = u[0] + cosine * e0 + sine * (de0 - s * e0)
    out[X_WD] = cosine * de0 + sine * (-wn * wn * e0 + s * de0)
    lag = math.exp(-tau / pv[P_TPDV])
    out[X_SPP] = u[1] + (x0[X_SPP] - u[1]) * lag
    out[X_SPR] = u[2] + (x0[X_SPR] - u[2]) * lag



@njit(cache=True)
def factor_w(jac, h, lu, piv):
    """W = I - gamma h J, LU-factorised into ``lu``. False if singular.

    A positive diagonal entry of J is the d(beta)/dp term of a chamber being compressed at low
    pressure (appendix C.1's K_beta, growth rates of ~1e3-1e4 1/s below 1 bar). With
    gamma h J_ii > 1 it would flip the sign of the step and create spurious fixed points; the
    method is a W-method (order 3 for any W), so that entry is left explicit."""
    for i in range(N_IMPLICIT):
        for j in range(N_IMPLICIT):
            value = jac[i, j]
            if i == j and value > 0.0:
                value = 0.0
            lu[i, j] = -_GAMMA * h * value
        lu[i, i] += 1.0
    return w_factor_inplace(lu, piv)


# --- one step ------------------------------------------------------------------------------------

@njit(cache=True)
def ros34pw2_step(x, u, pv, tabs, h, lu, piv, f0, power0, alg, stages, power_stages, xt, fj, power, x_new, step_energy,
                  tolerance_scale):
    """One ROS34PW2 step of length ``h`` from ``x`` into ``x_new`` (``f0 = f(x)``,
    ``power0`` the quadrature integrands of :func:`svdp_gym.plant.model.quadrature_into` at ``x``);
    ``step_energy`` receives their integrals over the step.
    Returns the error estimate relative to the tolerance times ``tolerance_scale`` (accept if
    <= 1), or -1.0 if the step is not finite."""
    exact_states(x, u, pv, h, x_new)  # the servo and spools at the step's end (and at a node at h)
    for i in range(N_STAGES):
        if i == 0:
            for k in range(N_STATES):
                fj[k] = f0[k]
            for q in range(N_QUADRATURE):
                power[q] = power0[q]
        else:
            for k in range(N_STATES):
                xt[k] = x[k]
            for j in range(i):
                weight = _A[i, j]
                if weight != 0.0:
                    for r in range(N_IMPLICIT):
                        xt[IMPLICIT_STATES[r]] += weight * stages[j, r]
            if _NODES[i] == 1.0:
                for k in _EXACT:
                    xt[k] = x_new[k]
            else:
                exact_states(x, u, pv, _NODES[i] * h, xt)
            rhs_into(xt, u, pv, tabs, alg, fj)
            quadrature_into(xt, alg, fj, pv, power)
        for r in range(N_IMPLICIT):
            value = _GAMMA * h * fj[IMPLICIT_STATES[r]]
            for j in range(i):
                value += _GAMMA * _C[i, j] * stages[j, r]
            stages[i, r] = value
        w_solve_inplace(lu, piv, stages[i])
        for q in range(N_QUADRATURE):
            value = _GAMMA * h * power[q]
            for j in range(i):
                value += _GAMMA * _C[i, j] * power_stages[j, q]
            power_stages[i, q] = value
    error = 0.0
    for r in range(N_IMPLICIT):
        state = IMPLICIT_STATES[r]
        value = x[state]
        estimate = 0.0
        for i in range(N_STAGES):
            value += _M[i] * stages[i, r]
            estimate += _E[i] * stages[i, r]
        if not math.isfinite(value):
            return -1.0
        x_new[state] = value
        bound = tolerance_scale * (ABSOLUTE_TOLERANCE[r] + RELATIVE_TOLERANCE[r] * max(abs(x[state]), abs(value)))
        error = max(error, abs(estimate) / bound)
    for q in range(N_QUADRATURE):
        value = 0.0
        for i in range(N_STAGES):
            value += _M[i] * power_stages[i, q]
        step_energy[q] = value
    return error
