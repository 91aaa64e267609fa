"""The 1 kHz integrator of the SvDP plant: adaptive ROS34PW2 steps on the model's right-hand side.

The small pump-side volumes V_pP, V_rP behind check valves make the system stiff (eigenvalues
near -1e6 1/s while the check valves conduct), so explicit schemes would need microsecond
steps. The integrator uses the Rosenbrock W-method ROS34PW2 (Rang and Angermann 2005): four
stages, third order for any Jacobian approximation W, L-stable, with an embedded second-order
solution for error control; one LU factorisation per step length.

- **What it integrates.** The servo (eq. 2.15) and the two spools (first-order lags) are linear
  and driven by the input alone, so they are advanced in closed form (:func:`exact_states`)
  and enter the other states as known functions of time: the W-method runs on the ten
  :data:`IMPLICIT_STATES`. Its Jacobian comes from forward differences of the model's
  right-hand side, 5 coloured evaluations for 10 states (:data:`JACOBIAN_SPARSITY`), and
  serves :data:`MAX_JACOBIAN_AGE` accepted steps, across control periods.
- **Step control.** Steps are at most ``duration / substeps``; each is accepted when its
  error estimate is within :data:`ABSOLUTE_TOLERANCE` + :data:`RELATIVE_TOLERANCE` |x| in
  every implicit state and no pressure falls below absolute vacuum, else it is redone
  shorter (elementary controller, exponent 1/3). Where nothing switches a control period is
  one step; a check valve opening inside a step, or the spring check valve's lagged flow
  overshooting it (eq. 2.14), is resolved with steps down to some 10 microseconds. The
  proposed step length carries over to the next period.
- **Energy.** The power flows of :func:`svdp_gym.plant.model.power_into` are quadrature states of the
  same W-method (their Jacobian rows left zero), so they are integrated to third order along
  the accepted steps; the stored energies are summed over the state changes the steps
  produce (:data:`ENERGY_NAMES`).

The kernels take the packed model (``pv``, ``tabs`` of :class:`svdp_gym.plant.model.PlantModel`) and
a :class:`Workspace` (Jacobian, factorisation, step length, and the right-hand side at the
last state); :mod:`svdp_gym.plant` wraps them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.model import (
    N_ALGEBRAIC, N_POWER, N_STATES, N_STORAGE, P_MDT, P_PATM, P_TPDV, P_WN, P_ZETA, STATE_SCALE, X_POS, X_PP,
    X_PPP, X_PR, X_PRP, X_QP1, X_QP4, X_QR1, X_QR4, X_SPP, X_SPR, X_VEL, X_W, X_WD, power_into, rhs_into,
    storage_into,
)

# --- the method ----------------------------------------------------------------------------------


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

IMPLICIT_STATES = np.array([X_POS, X_VEL, X_PP, X_PR, X_PPP, X_PRP, X_QP1, X_QR1, X_QP4, X_QR4], dtype=np.int64)
"""The states the W-method integrates; the rest (servo, spools) follow :func:`exact_states`."""
N_IMPLICIT = IMPLICIT_STATES.shape[0]

ABSOLUTE_TOLERANCE = np.array([3e-6, 3e-5, 7e2, 7e2, 7e2, 7e2, 1e-7, 1e-7, 1e-7, 1e-7])
"""Local error bound per implicit state, in its unit (m, m/s, Pa, Pa, Pa, Pa, m^3/s x 4).

7 mbar on every pressure, the pump-side volumes included: their pressure hangs on the balance
of the pump flow and the spring check valve's lagged flow through a volume of 0.1 l, so a flow
error of 1e-5 m^3/s moves it by about 2 bar per millisecond near 1 bar, and the chambers'
pressure level integrates every flow error (its pole is at 0.03-0.2 rad/s, chapter 5). The
lagged flows are held to 1e-7 m^3/s for that reason. With bounds three times as loose,
bang-bang inputs of some seeds ended 0.2 bar off in p_r (docs/model.md, section 6.2)."""
RELATIVE_TOLERANCE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3e-4, 3e-4, 3e-4, 3e-4])
"""Relative part of the bound (of the larger of |x| before and after the step)."""

MAX_JACOBIAN_AGE = 2
"""Accepted steps one Jacobian serves (a W-method keeps its order with any Jacobian)."""
MIN_STEP_FRACTION = 2.0 ** -14
"""Shortest step, as a fraction of the longest: a step this short is accepted as it is."""
_SAFETY = 0.9
_MAX_GROWTH = 3.0
_MIN_SHRINK = 0.2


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


# --- closed-form servo and spools ----------------------------------------------------------------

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


# --- Jacobian and linear algebra -----------------------------------------------------------------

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


@njit(cache=True)
def _factor_w(jac, h, lu, piv):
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
    return _lu_factor_inplace(lu, piv)


# --- one step ------------------------------------------------------------------------------------

@njit(cache=True)
def _step(x, u, pv, tabs, h, lu, piv, f0, power0, alg, stages, power_stages, xt, fj, power, x_new, step_energy):
    """One ROS34PW2 step of length ``h`` from ``x`` into ``x_new`` (``f0 = f(x)``,
    ``power0`` the power flows at ``x``); ``step_energy`` receives the integrated power flows.
    Returns the error estimate relative to the tolerance (accept if <= 1), or -1.0 if the step
    is not finite."""
    for i in range(N_STAGES):
        if i == 0:
            for k in range(N_STATES):
                fj[k] = f0[k]
            for q in range(N_POWER):
                power[q] = power0[q]
        else:
            for k in range(N_STATES):
                xt[k] = x[k]
            for j in range(i):
                weight = _A[i, j]
                if weight != 0.0:
                    for r in range(N_IMPLICIT):
                        xt[IMPLICIT_STATES[r]] += weight * stages[j, r]
            exact_states(x, u, pv, _NODES[i] * h, xt)
            rhs_into(xt, u, pv, tabs, alg, fj)
            power_into(xt, alg, pv, power)
        for r in range(N_IMPLICIT):
            value = _GAMMA * h * fj[IMPLICIT_STATES[r]]
            for j in range(i):
                value += _GAMMA * _C[i, j] * stages[j, r]
            stages[i, r] = value
        _lu_solve_inplace(lu, piv, stages[i])
        for q in range(N_POWER):
            value = _GAMMA * h * power[q]
            for j in range(i):
                value += _GAMMA * _C[i, j] * power_stages[j, q]
            power_stages[i, q] = value
    for k in range(N_STATES):
        x_new[k] = x[k]
    exact_states(x, u, pv, h, x_new)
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
        bound = ABSOLUTE_TOLERANCE[r] + RELATIVE_TOLERANCE[r] * max(abs(x[state]), abs(value))
        error = max(error, abs(estimate) / bound)
    for q in range(N_POWER):
        value = 0.0
        for i in range(N_STAGES):
            value += _M[i] * power_stages[i, q]
        step_energy[q] = value
    return error


# --- the workspace -------------------------------------------------------------------------------

class Workspace:
    """What the integrator keeps between control periods: the Jacobian and the factorised W,
    the proposed step length, and the algebraic variables and right-hand side at the state the
    last call ended at (reused when the next call starts from that state: the implicit rows do
    not depend on the input). :meth:`reset` forgets all of it, so a
    run from a reset workspace does not depend on what ran before."""

    __slots__ = ("arrays",)

    def __init__(self) -> None:
        self.arrays = (np.zeros((N_IMPLICIT, N_IMPLICIT)), np.zeros((N_IMPLICIT, N_IMPLICIT)),
                       np.zeros(N_IMPLICIT, dtype=np.int64), np.zeros(4), np.zeros(N_STATES),
                       np.zeros(N_ALGEBRAIC), np.zeros(N_STATES), np.zeros(4, dtype=np.int64))
        self.reset()

    def reset(self) -> None:
        control, counters = self.arrays[3], self.arrays[7]
        control[:] = (0.0, -1.0, 1e9, 0.0)  # proposed step (none), factorised step (none), age, cache valid
        counters[:] = 0

    @property
    def counters(self) -> dict[str, int]:
        """Accepted and rejected steps, Jacobians and factorisations since the last reset."""
        return dict(zip(("accepted_steps", "rejected_steps", "jacobians", "factorisations"),
                        self.arrays[7].tolist()))


ENERGY_NAMES = (
    "pump_hydraulic_energy_j", "valve_throttled_energy_j", "relief_throttled_energy_j",
    "spring_check_valve_energy_j", "check_valve_energy_j", "suction_valve_energy_j", "leakage_energy_j",
    "tank_return_energy_j", "piston_work_j", "friction_energy_j", "end_stop_energy_j",
    "compression_energy_j", "potential_energy_j", "kinetic_energy_j",
)
"""The energy ledger (J), running integrals since the plant's reset.

Entries 0-10 integrate :data:`svdp_gym.plant.model.POWER_NAMES` over time (see there for the sign of
each); 11-13 are summed over the state changes of the accepted steps (trapezoids in the state):

- ``compression_energy_j``: sum over the four volumes of int p V / beta(p) dp, the pressure
  energy stored in the fluid (> 0 while the pressures rise);
- ``potential_energy_j``: int F_g dx, the load's potential energy (F_g > 0 against extension);
- ``kinetic_energy_j``: int M_eq(x) v dv, the work spent accelerating the equivalent mass (eq.
  2.1 leaves out the term of a position-dependent mass, section 2.1.7), plus int 1/2 v^2 dM_eq
  weighted by ``mass_derivative_term``: with that option on it is the change of 1/2 M_eq v^2.

The ledger closes: pump hydraulic = valve + relief + spring check + check + suction + leakage
+ tank return + compression + piston work, and piston work = friction + end stop + potential
+ kinetic; the residual is the integrator's error (tests/test_plant.py bounds it)."""
N_ENERGY = len(ENERGY_NAMES)
_COMPRESSION = ENERGY_NAMES.index("compression_energy_j")
_POTENTIAL = ENERGY_NAMES.index("potential_energy_j")
_KINETIC = ENERGY_NAMES.index("kinetic_energy_j")


@njit(cache=True)
def _add_stored_energy(x0, x1, storage0, storage1, mass_derivative_term, energy):
    """Trapezoids in the state of the stored energies between ``x0`` and ``x1`` (the kinetic one
    exact for ``mass_derivative_term`` = 1)."""
    compression = 0.0
    for k in range(4):
        compression += 0.5 * (storage0[k] + storage1[k]) * (x1[X_PP + k] - x0[X_PP + k])
    energy[_COMPRESSION] += compression
    energy[_POTENTIAL] += 0.5 * (storage0[5] + storage1[5]) * (x1[X_POS] - x0[X_POS])
    v0 = x0[X_VEL]
    v1 = x1[X_VEL]
    energy[_KINETIC] += (0.25 * (storage0[4] + storage1[4]) * (v0 + v1) * (v1 - v0)
                         + mass_derivative_term * 0.25 * (v0 * v0 + v1 * v1) * (storage1[4] - storage0[4]))


@njit(cache=True)
def advance(x, u, pv, tabs, duration, substeps, energy, work):
    """Advance ``x`` in place by ``duration`` seconds, in steps of at most ``duration /
    substeps``, and add to ``energy`` (see :data:`ENERGY_NAMES`) what they moved.

    ``work`` is :attr:`Workspace.arrays`. Returns False if the state stopped being finite
    (``x`` then holds the last finite step, partly advanced)."""
    jac, lu, piv, control, x_cache, alg_cache, f_cache, counters = work
    alg = np.empty(N_ALGEBRAIC)
    f0 = np.empty(N_STATES)
    fj = np.empty(N_STATES)
    xt = np.empty(N_STATES)
    x_new = np.empty(N_STATES)
    x_old = np.empty(N_STATES)
    stages = np.empty((N_STAGES, N_IMPLICIT))
    power_stages = np.empty((N_STAGES, N_POWER))
    power0 = np.empty(N_POWER)
    power = np.empty(N_POWER)
    step_energy = np.empty(N_POWER)
    storage0 = np.empty(N_STORAGE)
    storage1 = np.empty(N_STORAGE)
    vacuum = -pv[P_PATM]

    max_step = duration / substeps
    min_step = max_step * MIN_STEP_FRACTION
    proposed = control[0] if 0.0 < control[0] < max_step else max_step
    factored_h = control[1]
    age = control[2]
    cached = control[3] > 0.0
    if cached:
        for k in range(N_STATES):
            if x[k] != x_cache[k]:
                cached = False
                break
    if cached:  # the algebraic variables and the implicit rows of f do not depend on the input
        for k in range(N_ALGEBRAIC):
            alg[k] = alg_cache[k]
        for k in range(N_STATES):
            f0[k] = f_cache[k]
    else:
        rhs_into(x, u, pv, tabs, alg, f0)
    power_into(x, alg, pv, power0)
    storage_into(x, alg, pv, storage0)

    t = 0.0
    while duration - t > 1e-9 * duration:
        remaining = duration - t
        h = proposed
        if h >= remaining * (1.0 - 1e-9):
            h = remaining
        elif h > 0.5 * remaining:  # two even steps rather than a sliver at the period's end
            h = 0.5 * remaining
        if age >= MAX_JACOBIAN_AGE:
            jacobian_into(x, u, pv, tabs, f0, alg, xt, fj, jac)
            age = 0.0
            factored_h = -1.0
            counters[2] += 1
        if h != factored_h:
            if not _factor_w(jac, h, lu, piv):
                return False
            factored_h = h
            counters[3] += 1
        error = _step(x, u, pv, tabs, h, lu, piv, f0, power0, alg, stages, power_stages, xt, fj, power,
                      x_new, step_energy)
        if error >= 0.0:
            for k in range(X_PP, X_PRP + 1):
                if x_new[k] < vacuum:  # below absolute vacuum: not a solution of the model
                    error = 1e3
        if (error < 0.0 or error > 1.0) and h > min_step:
            counters[1] += 1
            shrink = _SAFETY * error ** (-1.0 / 3.0) if error > 0.0 else _MIN_SHRINK
            proposed = max(h * max(_MIN_SHRINK, min(0.5, shrink)), min_step)
            continue
        if error < 0.0:
            return False
        counters[0] += 1
        for k in range(N_STATES):
            x_old[k] = x[k]
            x[k] = x_new[k]
        for q in range(N_POWER):
            energy[q] += step_energy[q]
        t += h
        age += 1.0
        rhs_into(x, u, pv, tabs, alg, f0)
        power_into(x, alg, pv, power0)
        storage_into(x, alg, pv, storage1)
        _add_stored_energy(x_old, x, storage0, storage1, pv[P_MDT], energy)
        for k in range(N_STORAGE):
            storage0[k] = storage1[k]
        growth = _SAFETY * error ** (-1.0 / 3.0) if error > 0.0 else _MAX_GROWTH
        growth = min(_MAX_GROWTH, growth)
        if growth < 1.2:  # keep the factorisation rather than grow by little (or shrink)
            growth = 1.0
        proposed = min(max_step, max(proposed if h < proposed else 0.0, h * growth))
    control[0] = proposed
    control[1] = factored_h
    control[2] = age
    control[3] = 1.0
    for k in range(N_STATES):
        x_cache[k] = x[k]
    for k in range(N_ALGEBRAIC):
        alg_cache[k] = alg[k]
    for k in range(N_STATES):
        f_cache[k] = f0[k]
    return True


@njit(cache=True)
def run_open_loop(x, inputs, pv, tabs, substeps, energy, work, record):
    """Apply one row of ``inputs`` per 1 ms period; write the state after each into ``record``.
    Returns the number of finite periods."""
    for k in range(inputs.shape[0]):
        if not advance(x, inputs[k], pv, tabs, CONTROL_PERIOD_S, substeps, energy, work):
            return k
        record[k, :] = x
    return inputs.shape[0]
