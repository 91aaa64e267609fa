"""The SvDP plant's Python API: the right-hand side as a function, open-loop runs, the 1 kHz plant.

The dynamics are ``f(t, x, u, model) -> dx/dt`` (:func:`rhs`), the form scipy's ``solve_ivp``
and python-control's ``nlsys`` take. The same numba kernel (:mod:`svdp_gym.plant.model`) drives the
fast integrator (:mod:`svdp_gym.plant.integrator`; :func:`simulate`, :class:`SvdpPlant`), the
reference solver, the steady-state solver and the linearisation (:mod:`svdp_gym.plant.analysis`).

State vector (SI units), see :data:`STATE_NAMES`; inputs ``u = [servo speed reference (rad/s),
piston-side spool reference (0..1), rod-side spool reference (0..1)]``. The index constants,
names and kernels of the model and the integrator are re-exported here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.integrator import (  # noqa: F401 (re-exported)
    ABSOLUTE_TOLERANCE, ENERGY_NAMES, IMPLICIT_STATES, JACOBIAN_COLOURS, JACOBIAN_SPARSITY, N_ENERGY,
    RELATIVE_TOLERANCE, Workspace, advance, advance_within, exact_states, jacobian_into, run_open_loop,
)
from svdp_gym.plant.model import (  # noqa: F401 (re-exported)
    A_BP, A_BPP, A_BR, A_BRP, A_DMEQ, A_EP, A_ER, A_FF, A_FG, A_FS, A_MEQ, A_QP1, A_QP1S, A_QP2, A_QP3, A_QP4,
    A_QP4S, A_QPL, A_QPP, A_QPV, A_QR1, A_QR1S, A_QR2, A_QR3, A_QR4, A_QR4S, A_QRL, A_QRP, A_QRV, A_RP, A_RPP,
    A_RR, A_RRP, A_VP, A_VPP, A_VR, A_VRP, ALGEBRAIC_NAMES, N_ALGEBRAIC, N_INPUTS, N_POWER, N_STATES, N_STORAGE,
    POWER_NAMES, STATE_NAMES, STATE_SCALE, STORAGE_NAMES, X_EP, X_EPP, X_ER, X_ERP, X_POS, X_PP, X_PPP, X_PR, X_PRP,
    X_QP1, X_QP4, X_QR1, X_QR4, X_SPP, X_SPR, X_VEL, X_W, X_WD, PlantModel, algebraic_into, as_model, chamber_volumes,
    compile_model, derivative_into, power_into, rhs_into, storage_into,
)
from svdp_gym.plant.components import equilibrium_free_air
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.tables import LookupTables

__all__ = [
    'ABSOLUTE_TOLERANCE', 'ENERGY_NAMES', 'IMPLICIT_STATES', 'JACOBIAN_COLOURS', 'JACOBIAN_SPARSITY',
    'N_ENERGY', 'RELATIVE_TOLERANCE', 'Workspace', 'advance', 'advance_within', 'exact_states', 'jacobian_into',
    'run_open_loop', 'A_BP', 'A_BPP', 'A_BR', 'A_BRP', 'A_DMEQ', 'A_EP', 'A_ER', 'A_FF', 'A_FG', 'A_FS',
    'A_MEQ', 'A_QP1', 'A_QP1S', 'A_QP2', 'A_QP3', 'A_QP4', 'A_QP4S', 'A_QPL', 'A_QPP', 'A_QPV', 'A_QR1',
    'A_QR1S', 'A_QR2', 'A_QR3', 'A_QR4', 'A_QR4S', 'A_QRL', 'A_QRP', 'A_QRV', 'A_RP', 'A_RPP', 'A_RR', 'A_RRP',
    'A_VP', 'A_VPP', 'A_VR', 'A_VRP', 'ALGEBRAIC_NAMES',
    'N_ALGEBRAIC', 'N_INPUTS', 'N_POWER', 'N_STATES', 'N_STORAGE', 'POWER_NAMES', 'STATE_NAMES',
    'STATE_SCALE', 'STORAGE_NAMES', 'X_EP', 'X_EPP', 'X_ER', 'X_ERP', 'X_POS', 'X_PP', 'X_PPP', 'X_PR', 'X_PRP',
    'X_QP1', 'X_QP4', 'X_QR1', 'X_QR4', 'X_SPP', 'X_SPR', 'X_VEL', 'X_W', 'X_WD', 'PlantModel', 'algebraic_into', 'as_model',
    'chamber_volumes', 'compile_model', 'derivative_into', 'power_into', 'rhs_into', 'storage_into',
    'DEFAULT_SUBSTEPS', 'END_STOP_MARGIN_M', 'simulate', 'rhs', 'algebraic', 'rest_state', 'StepClipping', 'SvdpPlant'
]

DEFAULT_SUBSTEPS = 1
"""Default ``substeps``: steps of at most one control period, shortened by the error control."""


END_STOP_MARGIN_M = 1e-3
"""How far past either end of the stroke a given state's piston may start: the end stops let
it in by about 0.1 mm at the relief-limited thrust (:func:`components.end_stop_force`), so a
state recorded at a stop is accepted, a piston metres outside the stroke is not."""


def _as_vector(value, name: str, size: int) -> np.ndarray:
    """``value`` as a float64 array of shape (size,), or TypeError / ValueError naming ``name``."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of {size} real numbers, got {type(value).__name__}")
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be an array of {size} real numbers, got {type(value).__name__}") from error
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    return array


def _checked_state(state, name: str, model: PlantModel) -> np.ndarray:
    """A copy of ``state`` if it is a finite (18,) vector with the piston inside the stroke."""
    x = _as_vector(state, name, N_STATES)
    if not np.all(np.isfinite(x)):
        bad = [STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(x))]
        raise ValueError(f"{name} must be finite, got non-finite {', '.join(bad)}")
    low, high = -END_STOP_MARGIN_M, model.params.stroke_m + END_STOP_MARGIN_M
    if not low <= x[X_POS] <= high:
        raise ValueError(f"{name}[{X_POS}] ({STATE_NAMES[X_POS]}) must be within [{low:g}, {high:g}] m "
                         f"(the stroke and {1e3 * END_STOP_MARGIN_M:g} mm into an end stop), got {x[X_POS]:g}")
    return x


def _real(value, name: str) -> float:
    """``value`` as a finite float, or TypeError / ValueError naming ``name``."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    try:
        number = float(value)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}") from error
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite, got {value}")
    return number


def _check_substeps(substeps: int) -> int:
    if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or not 1 <= substeps <= 1000:
        raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
    return int(substeps)


def simulate(x0: np.ndarray, inputs: np.ndarray, model: PlantModel | SvdpParameters | None = None,
             substeps: int = DEFAULT_SUBSTEPS, tolerance_scale: float = 1.0) -> np.ndarray:
    """Open-loop run with the fast integrator: one row of ``inputs`` (N, 3) per 1 ms period,
    steps of at most 1 ms / ``substeps``, error bounds :data:`ABSOLUTE_TOLERANCE` and
    :data:`RELATIVE_TOLERANCE` times ``tolerance_scale`` (in [1e-4, 1]; 0.02 agrees with Radau at
    rtol 1e-8 to some 1e-3 bar, benchmarks/switching_accuracy.py ``--reference tight``).

    Returns the states after each period, shape (N, 18); rows after a non-finite state are NaN.
    Inputs are used as given (no clipping), but must be finite; ``x0`` must be finite with the
    piston inside the stroke. The same steps as :class:`SvdpPlant` from a reset.
    """
    m = as_model(model)
    x = _checked_state(x0, "x0", m)
    if isinstance(inputs, (str, bytes)):
        raise TypeError(f"inputs must be an array of shape (N, {N_INPUTS}), got {type(inputs).__name__}")
    try:
        u = np.ascontiguousarray(inputs, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise TypeError(f"inputs must be an array of shape (N, {N_INPUTS}) of real numbers") from error
    if u.ndim != 2 or u.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must have shape (N, {N_INPUTS}), got {u.shape}")
    finite = np.isfinite(u).all(axis=1)
    if not finite.all():
        row = int(np.argmin(finite))
        raise ValueError(f"inputs must be finite, row {row} is {u[row].tolist()}")
    scale = _real(tolerance_scale, "tolerance_scale")
    if not 1e-4 <= scale <= 1.0:
        raise ValueError(f"tolerance_scale must be within [1e-4, 1], got {tolerance_scale}")
    record = np.full((u.shape[0], N_STATES), np.nan)
    run_open_loop(x, u, m.vector, m.arrays, _check_substeps(substeps), np.zeros(N_ENERGY), Workspace().arrays,
                  record, scale)
    return record


def rhs(t: float, x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """dx/dt of the full nonlinear model (t is unused: the plant is time invariant).

    ``x`` of shape (18,) and ``u`` of shape (3,), else TypeError / ValueError naming them."""
    m = as_model(model)
    dx = np.empty(N_STATES)
    rhs_into(_as_vector(x, "x", N_STATES), _as_vector(u, "u", N_INPUTS), m.vector, m.arrays, np.empty(N_ALGEBRAIC),
             dx)
    return dx


def algebraic(x: np.ndarray, u: np.ndarray, model: PlantModel | SvdpParameters | None = None) -> dict[str, float]:
    """Named flows, bulk moduli and forces at state ``x`` (SI units)."""
    m = as_model(model)
    alg = np.empty(N_ALGEBRAIC)
    algebraic_into(_as_vector(x, "x", N_STATES), _as_vector(u, "u", N_INPUTS), m.vector, m.arrays, alg)
    return dict(zip(ALGEBRAIC_NAMES, alg.tolist()))


def rest_state(position_m: float, model: PlantModel | SvdpParameters | None = None) -> np.ndarray:
    """The piston at rest at ``position_m``: the low chamber at the 2.5 bar anti-cavitation
    floor, the other holding the gravity load (table 5.1's 0 mm/s rows), pump volumes at the
    spring check-valve cracking pressure."""
    m = as_model(model)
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
    if p.air_release:  # the free air at its equilibrium with each volume's pressure
        for air, pressure in zip((X_EP, X_ER, X_EPP, X_ERP), (X_PP, X_PR, X_PPP, X_PRP)):
            x[air] = equilibrium_free_air(x[pressure], p.air_content_atm, p.air_content_low_atm,
                                          p.air_release_pressure_pa, p.air_dissolution_pressure_pa)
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
                 substeps: int = DEFAULT_SUBSTEPS) -> None:
        self.substeps = _check_substeps(substeps)
        self._tables = tables
        self.model = compile_model(params, tables)
        self._u = np.zeros(N_INPUTS)
        self.energy_j = np.zeros(N_ENERGY)
        """The energy ledger since reset, see :data:`ENERGY_NAMES`."""
        self.workspace = Workspace()
        """The integrator's state between periods; its ``counters`` report the steps taken."""
        self.state = rest_state(0.1, self.model)
        self.time_s = 0.0

    @property
    def params(self) -> SvdpParameters:
        return self.model.params

    def set_params(self, params: SvdpParameters) -> None:
        """Swap the parameters (randomisation); the state is kept."""
        self.model = compile_model(params, self._tables)
        self.workspace.reset()

    def reset(self, state: np.ndarray | None = None, position_m: float = 0.1) -> np.ndarray:
        """Restart from ``state`` (copied; finite, the piston inside the stroke) or from rest at ``position_m``."""
        if state is None:
            new_state = rest_state(position_m, self.model)
        else:
            new_state = _checked_state(state, "state", self.model)
        self.state = new_state
        self.time_s = 0.0
        self._u[:] = 0.0
        self.energy_j[:] = 0.0
        self.workspace.reset()
        return self.state.copy()

    def step(self, servo_speed_ref_rad_s: float, spool_piston: float,
             spool_rod: float = 0.0) -> tuple[bool, StepClipping]:
        """Advance 1 ms. Returns (state finite, clipping). The state is updated in place."""
        limit = self.model.params.servo_speed_limit_rad_s
        servo_speed_ref_rad_s = _real(servo_speed_ref_rad_s, "servo_speed_ref_rad_s")
        spool_piston = _real(spool_piston, "spool_piston")
        spool_rod = _real(spool_rod, "spool_rod")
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
        return advance(self.state, u, self.model.vector, self.model.arrays, CONTROL_PERIOD_S, self.substeps,
                       self.energy_j, self.workspace.arrays)

    def outputs(self) -> dict[str, float]:
        """Every state and derived quantity (flows, forces, the power flows of :data:`POWER_NAMES`)."""
        alg = np.empty(N_ALGEBRAIC)
        algebraic_into(self.state, self._u, self.model.vector, self.model.arrays, alg)
        power = np.empty(N_POWER)
        power_into(self.state, alg, self.model.vector, power)
        out = dict(zip(STATE_NAMES, self.state.tolist()))
        out.update(zip(ALGEBRAIC_NAMES, alg.tolist()))
        out.update(zip(POWER_NAMES, power.tolist()))
        return out
