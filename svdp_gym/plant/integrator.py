"""The 1 kHz integrator of the SvDP plant: adaptive ROS34PW2 steps on the model's right-hand side.

The small pump-side volumes V_pP, V_rP behind check valves make the system stiff (eigenvalues
near -1e6 1/s while the check valves conduct), so explicit schemes would need microsecond
steps. The integrator uses the Rosenbrock W-method ROS34PW2 (Rang and Angermann 2005): four
stages, third order for any Jacobian approximation W, L-stable, with an embedded second-order
solution for error control; one LU factorisation per step length.

- **What it integrates.** The servo (eq. 2.15) and the two spools (first-order lags) are linear
  and driven by the input alone, so they are advanced in closed form (:func:`exact_states`)
  and enter the other states as known functions of time: the W-method runs on the fourteen
  :data:`IMPLICIT_STATES` (the last four the air-release option's free air). Its Jacobian
  comes from forward differences of the model's right-hand side, 5 coloured evaluations for
  the 10 states with columns (:data:`JACOBIAN_SPARSITY`; the free air is explicit), and
  serves :data:`MAX_JACOBIAN_AGE` accepted steps, across control periods.
- **Step control.** Steps are at most ``duration / substeps``; each is accepted when its
  error estimate is within :data:`ABSOLUTE_TOLERANCE` + :data:`RELATIVE_TOLERANCE` |x| in
  every implicit state and no pressure falls below absolute vacuum, else it is redone
  shorter (elementary controller, exponent 1/3). Where nothing switches a control period is
  one step; a check valve opening inside a step, or the spring check valve's lagged flow
  overshooting it (eq. 2.14), is resolved with steps down to some 10 microseconds. The
  proposed step length carries over to the next period.
- **Energy.** The power flows and the compression power of
  :func:`svdp_gym.plant.model.quadrature_into` are quadrature states of the same W-method (their
  Jacobian rows left zero), so they are integrated to third order along the accepted steps and
  the hydraulic balance, which holds at every stage, closes to rounding; the potential and
  kinetic energies are summed over the state changes the steps produce (:data:`ENERGY_NAMES`).

The kernels take the packed model (``pv``, ``tabs`` of :class:`svdp_gym.plant.model.PlantModel`) and
a :class:`Workspace` (Jacobian, factorisation, step length, and the right-hand side at the
last state); :mod:`svdp_gym.plant` wraps them. This module holds the step control, the
workspace and the ledger; one step is in :mod:`svdp_gym.plant.stepper`, the Jacobian and the LU
in :mod:`svdp_gym.plant.jacobian`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.model import (
    N_ALGEBRAIC, N_POWER, N_QUADRATURE, N_STATES, N_STORAGE, P_ARM, P_MDT, P_PATM, X_POS, X_PP, X_PRP, X_VEL,
    quadrature_into, rhs_into, storage_into,
)
from svdp_gym.plant.jacobian import (  # noqa: F401 (re-exported)
    IMPLICIT_STATES, JACOBIAN_COLOURS, JACOBIAN_SPARSITY, N_IMPLICIT, jacobian_into,
)
from svdp_gym.plant.stepper import (  # noqa: F401 (re-exported)
    ABSOLUTE_TOLERANCE, N_STAGES, RELATIVE_TOLERANCE, exact_states, factor_w, ros34pw2_step,
)

MAX_JACOBIAN_AGE = 2
"""Accepted steps one Jacobian serves (a W-method keeps its order with any Jacobian)."""
AIR_RELEASE_TOLERANCE_SCALE = 0.7
"""Factor on the error bounds while the air-release option is on: its softer fluid took one run
of the switching sweep from 100 mm to 0.212 bar rms in p_p against Radau at the plant's bounds
(0.096 bar at 0.7; docs/lab.md, "Fluid model")."""
MIN_STEP_FRACTION = 2.0 ** -14
"""Shortest step, as a fraction of the longest: a step this short is accepted as it is."""
_SAFETY = 0.9
_MAX_GROWTH = 3.0
_MIN_SHRINK = 0.2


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
each), 11 the compression power by the same quadrature; 12-13 are summed over the state
changes of the accepted steps (trapezoids in the state):

- ``compression_energy_j``: sum over the four volumes of int p V / beta(p) dp, the pressure
  energy stored in the fluid (> 0 while the pressures rise), integrated as int p V / beta
  dp/dt dt at the stages, so that the hydraulic balance closes to rounding;
- ``potential_energy_j``: int F_g dx, the load's potential energy (F_g > 0 against extension);
- ``kinetic_energy_j``: int M_eq(x) v dv, the work spent accelerating the equivalent mass (eq.
  2.1 leaves out the term of a position-dependent mass, section 2.1.7), plus int 1/2 v^2 dM_eq
  weighted by ``mass_derivative_term``: with that option on it is the change of 1/2 M_eq v^2.

The ledger closes: pump hydraulic = valve + relief + spring check + check + suction + leakage
+ tank return + compression + piston work, and piston work = friction + end stop + potential
+ kinetic; the second's residual is the integrator's error (tests/test_energy.py bounds both)."""
N_ENERGY = len(ENERGY_NAMES)
_COMPRESSION = ENERGY_NAMES.index("compression_energy_j")
_POTENTIAL = ENERGY_NAMES.index("potential_energy_j")
_KINETIC = ENERGY_NAMES.index("kinetic_energy_j")


@njit(cache=True)
def _add_stored_energy(x0, x1, storage0, storage1, mass_derivative_term, energy):
    """Trapezoids in the state of the potential and kinetic energies between ``x0`` and ``x1``
    (the kinetic one exact for ``mass_derivative_term`` = 1)."""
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
    return advance_within(x, u, pv, tabs, duration, substeps, energy, work, 1.0)


@njit(cache=True)
def advance_within(x, u, pv, tabs, duration, substeps, energy, work, tolerance_scale):
    """:func:`advance` with the error bounds scaled by ``tolerance_scale`` (1: the plant's;
    0.02 makes the reference runs of benchmarks/switching_accuracy.py)."""
    jac, lu, piv, control, x_cache, alg_cache, f_cache, counters = work
    if pv[P_ARM] != 0.0:
        tolerance_scale = tolerance_scale * AIR_RELEASE_TOLERANCE_SCALE
    alg = np.empty(N_ALGEBRAIC)
    f0 = np.empty(N_STATES)
    fj = np.empty(N_STATES)
    xt = np.empty(N_STATES)
    x_new = np.empty(N_STATES)
    x_old = np.empty(N_STATES)
    stages = np.empty((N_STAGES, N_IMPLICIT))
    power_stages = np.empty((N_STAGES, N_QUADRATURE))
    power0 = np.empty(N_QUADRATURE)
    power = np.empty(N_QUADRATURE)
    step_energy = np.empty(N_QUADRATURE)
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
    quadrature_into(x, alg, f0, pv, power0)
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
            if not factor_w(jac, h, lu, piv):
                return False
            factored_h = h
            counters[3] += 1
        error = ros34pw2_step(x, u, pv, tabs, h, lu, piv, f0, power0, alg, stages, power_stages, xt, fj, power,
                              x_new, step_energy, tolerance_scale)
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
        energy[_COMPRESSION] += step_energy[N_POWER]
        t += h
        age += 1.0
        rhs_into(x, u, pv, tabs, alg, f0)
        quadrature_into(x, alg, f0, pv, power0)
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
def run_open_loop(x, inputs, pv, tabs, substeps, energy, work, record, tolerance_scale=1.0):
    """Apply one row of ``inputs`` per 1 ms period; write the state after each into ``record``.
    Returns the number of finite periods."""
    for k in range(inputs.shape[0]):
        if not advance_within(x, inputs[k], pv, tabs, CONTROL_PERIOD_S, substeps, energy, work, tolerance_scale):
            return k
        record[k, :] = x
    return inputs.shape[0]
