"""Reference solution, steady states and linearisation, all on the plant's one right-hand side.

- :func:`reference_open_loop`: scipy ``solve_ivp`` (Radau, rtol 1e-8) on :func:`svdp_gym.plant.rhs`.
- :func:`steady_state`: the operating points of thesis chapter 3 / table 5.1, equilibria with
  the piston position frozen (the thesis' "steady piston velocity"), found by pseudo-transient
  continuation and Newton and checked on the returned state (:data:`STEADY_STATE_TOLERANCE`);
  :func:`pressure_controlled_steady_state` solves the piston-side valve opening that holds a
  target p_p (the 25 bar pressure control, table 5.1 +), :func:`steady_state_at_velocity` the
  servo speed for a piston velocity.
- :func:`linearize`: numeric Jacobian of the same right-hand side at an operating point, then
  the state-space and transfer-function models of chapter 5. ``assumptions="thesis"`` applies
  chapter 5's simplifications (check and relief valves inactive, pump-side pressures constant,
  gravity and M_eq constant: the states of eq. 5.16); ``"full"`` keeps every component.

The code is in three modules, gathered here: :mod:`svdp_gym.plant.reference`,
:mod:`svdp_gym.plant.steady` and :mod:`svdp_gym.plant.linearisation`.
"""
from svdp_gym.plant.linearisation import (
    FREE_STATES, PUMP_SLOPES, THESIS_FROZEN, THESIS_STATES, LinearModel, input_jacobian, linearize,
    relative_gain_array, state_jacobian,
)
from svdp_gym.plant.reference import bang_bang_segments, reference_open_loop, segment_inputs
from svdp_gym.plant.steady import (
    STEADY_STATE_TOLERANCE, OperatingPoint, SteadyStateError, pressure_controlled_steady_state, steady_state,
    steady_state_at_velocity, steady_state_residual,
)

__all__ = [
    "FREE_STATES", "PUMP_SLOPES", "THESIS_FROZEN", "THESIS_STATES", "LinearModel", "input_jacobian", "linearize",
    "relative_gain_array", "state_jacobian", "bang_bang_segments", "reference_open_loop", "segment_inputs",
    "STEADY_STATE_TOLERANCE", "OperatingPoint", "SteadyStateError", "pressure_controlled_steady_state",
    "steady_state", "steady_state_at_velocity", "steady_state_residual",
]
