"""The valve-cylinder plant's Python API: the right-hand side, the rest state, the 1 kHz plant.

:class:`ValveCylinderPlant` offers what the env composes (``params``, ``set_params``, ``reset``,
``state``, ``energy_j``, ``advance_period``), like :class:`svdp_gym.plant.SvdpPlant`: the
state's first four entries are the SvDP's (position, velocity, p_piston, p_rod, SI) and the
ledger has the SvDP's :data:`~svdp_gym.plant.integrator.ENERGY_NAMES`. Inputs:
``advance_period(spool_command, ...)`` with the spool command in [-1, 1] (positive: P-A, B-T).
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.integrate import solve_ivp

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.plant.integrator import ENERGY_NAMES
from svdp_gym.plant.model import PlantModel, compile_model
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.valve_cylinder import integrator
from svdp_gym.plant.valve_cylinder.model import (
    N_RATES, N_STATES, STATE_NAMES, STATE_SCALE, Y_EPS, Y_PA, Y_PB, Y_POS, Y_PS, Y_SPOOL, Y_SPOOL_RATE, Y_VEL, pack_supply,
    rates_into,
)
from svdp_gym.plant.valve_cylinder.parameters import ValveCylinderParameters


def _cylinder(params: SvdpParameters) -> PlantModel:
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    if params.mass_derivative_term != 0.0:
        raise ValueError("params.mass_derivative_term must be 0 for the valve-cylinder plant (it implements "
                         f"eq. (2.1) as printed), got {params.mass_derivative_term}")
    return compile_model(params)


def rates(x: np.ndarray, spool_command: float, params: SvdpParameters = SvdpParameters(),
          supply: ValveCylinderParameters = ValveCylinderParameters()) -> tuple[np.ndarray, np.ndarray]:
    """(dx/dt, ledger rates in W) at state ``x`` (8,) under ``spool_command``."""
    model = _cylinder(params)
    dx = np.empty(N_STATES)
    rate = np.empty(N_RATES)
    rates_into(np.asarray(x, dtype=np.float64), np.array([float(spool_command)]), model.vector, model.arrays,
               pack_supply(supply), dx, rate)
    return dx, rate


@functools.lru_cache(maxsize=256)
def _rest(position_m: float, params: SvdpParameters, supply: ValveCylinderParameters) -> tuple[float, ...]:
    model = _cylinder(params)
    p_set = supply.load_sensing_margin_pa if supply.supply_mode == "load_sensing" else supply.pump_cutoff_pressure_pa
    p_tank = params.tank_pressure_pa
    gravity = float(np.interp(position_m, model.tables.position_grid_m, model.tables.gravity_force_n))
    p_rod = 0.5 * (p_set + p_tank)
    p_piston = max((gravity + params.rod_area_m2 * p_rod) / params.piston_area_m2, p_tank)
    leakage = supply.valve_land_leakage_m3_s_pa * (2.0 * p_set - p_piston - p_rod)
    displacement = leakage / supply.pump_max_flow_m3_s
    x = np.zeros(N_STATES)
    x[Y_POS] = position_m
    x[Y_PA], x[Y_PB] = p_piston, p_rod
    x[Y_PS] = p_set - supply.pump_regulator_band_pa * displacement
    x[Y_EPS] = displacement
    return tuple(x.tolist())


def rest_state(position_m: float, params: SvdpParameters = SvdpParameters(),
               supply: ValveCylinderParameters = ValveCylinderParameters()) -> np.ndarray:
    """The piston at rest at ``position_m``, spool centred: the rod chamber halfway between
    supply and tank (where the lands' leakage holds it), the piston chamber carrying the
    gravity load with it, the pump at its set point delivering the lands' leakage. The
    leakage imbalance lets the piston creep (below 0.1 mm/s) until a controller holds it."""
    if isinstance(position_m, (bool, np.bool_)) or not isinstance(position_m, (int, float, np.integer, np.floating)):
        raise TypeError(f"position_m must be a real number, got {type(position_m).__name__}")
    if not 0.0 <= position_m <= params.stroke_m:
        raise ValueError(f"position_m must be within [0, {params.stroke_m}] m, got {position_m}")
    return np.array(_rest(float(position_m), params, supply))


class ValveCylinderPlant:
    """Stateful 1 kHz valve-cylinder plant: :meth:`advance_period` integrates exactly 1 ms."""

    def __init__(self, params: SvdpParameters = SvdpParameters(),
                 supply: ValveCylinderParameters = ValveCylinderParameters(), substeps: int = 1) -> None:
        if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or not 1 <= substeps <= 1000:
            raise ValueError(f"substeps must be an integer in [1, 1000], got {substeps!r}")
        if not isinstance(supply, ValveCylinderParameters):
            raise TypeError(f"supply must be ValveCylinderParameters, got {type(supply).__name__}")
        self.substeps = int(substeps)
        self.supply = supply
        self._supply_vector = pack_supply(supply)
        self.model = _cylinder(params)
        self._u = np.zeros(1)
        self.energy_j = np.zeros(N_RATES)
        """The energy ledger since reset, :data:`svdp_gym.plant.integrator.ENERGY_NAMES`."""
        self.workspace = integrator.Workspace()
        self.state = rest_state(0.1, params, supply)
        self.time_s = 0.0

    @property
    def params(self) -> SvdpParameters:
        """The cylinder, load, hoses and fluid (the SvDP's parameters)."""
        return self.model.params

    def set_params(self, params: SvdpParameters) -> None:
        """Swap the cylinder's parameters (randomisation); the state is kept."""
        self.model = _cylinder(params)
        self.workspace.reset()

    def reset(self, state: np.ndarray | None = None, position_m: float = 0.1) -> np.ndarray:
        """Restart from ``state`` (copied, finite, shape (8,)) or from rest at ``position_m``."""
        if state is None:
            new_state = rest_state(position_m, self.params, self.supply)
        else:
            new_state = np.array(state, dtype=np.float64)
            if new_state.shape != (N_STATES,) or not np.all(np.isfinite(new_state)):
                raise ValueError(f"state must be a finite array of shape ({N_STATES},), got {state!r}")
        self.state = new_state
        self.time_s = 0.0
        self._u[:] = 0.0
        self.energy_j[:] = 0.0
        self.workspace.reset()
        return self.state.copy()

    def advance_period(self, spool_command: float, unused_1: float = 0.0, unused_2: float = 0.0) -> bool:
        """Advance 1 ms under ``spool_command`` (already limited to [-1, 1]); the SvDP plant's
        other two inputs have no counterpart here. Returns whether the state is finite."""
        self._u[0] = spool_command
        self.time_s += CONTROL_PERIOD_S
        return integrator.advance(self.state, self._u, self.model.vector, self.model.arrays, self._supply_vector,
                                  CONTROL_PERIOD_S, self.substeps, self.energy_j, self.workspace.control,
                                  self.workspace.counters)

    def outputs(self) -> dict[str, float]:
        """The states and the ledger's rates (W) at the current state, by name."""
        dx, rate = rates(self.state, self._u[0], self.params, self.supply)
        out = dict(zip(STATE_NAMES, self.state.tolist()))
        out.update({name.replace("_energy_j", "_power_w").replace("_work_j", "_power_w"): value
                    for name, value in zip(ENERGY_NAMES, rate.tolist())})
        return out


def simulate(x0: np.ndarray, spool_commands: np.ndarray, params: SvdpParameters = SvdpParameters(),
             supply: ValveCylinderParameters = ValveCylinderParameters(), substeps: int = 1
             ) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop run, one spool command per 1 ms period: (states (N, 8), ledger (N, 14)) after each."""
    plant = ValveCylinderPlant(params, supply, substeps)
    plant.reset(state=x0)
    commands = np.asarray(spool_commands, dtype=np.float64).reshape(-1)
    states = np.full((commands.size, N_STATES), np.nan)
    ledger = np.full((commands.size, N_RATES), np.nan)
    for k, command in enumerate(commands.tolist()):
        if not plant.advance_period(command):
            break
        states[k] = plant.state
        ledger[k] = plant.energy_j
    return states, ledger


def reference_solution(x0: np.ndarray, spool_commands: np.ndarray, params: SvdpParameters = SvdpParameters(),
                       supply: ValveCylinderParameters = ValveCylinderParameters(),
                       rtol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """The same open-loop run with scipy's Radau (states and ledger integrated together, one
    solve per period, tight tolerances): the cross-check of :func:`simulate`."""
    model = _cylinder(params)
    sv = pack_supply(supply)
    scale = np.concatenate([STATE_SCALE, np.full(N_RATES, 1.0)])
    y = np.concatenate([np.asarray(x0, dtype=np.float64), np.zeros(N_RATES)])
    commands = np.asarray(spool_commands, dtype=np.float64).reshape(-1)
    out = np.empty((commands.size, N_STATES + N_RATES))
    u = np.zeros(1)
    dx = np.empty(N_STATES)
    rate = np.empty(N_RATES)

    def f(t, z):
        rates_into(z[:N_STATES], u, model.vector, model.arrays, sv, dx, rate)
        return np.concatenate([dx, rate])

    for k, command in enumerate(commands.tolist()):
        u[0] = command
        solution = solve_ivp(f, (0.0, CONTROL_PERIOD_S), y, method="Radau", rtol=rtol, atol=rtol * scale)
        y = solution.y[:, -1]
        out[k] = y
    return out[:, :N_STATES], out[:, N_STATES:]


__all__ = ["ValveCylinderPlant", "rates", "reference_solution", "rest_state", "simulate", "STATE_NAMES",
           "Y_POS", "Y_VEL", "Y_PA", "Y_PB", "Y_PS", "Y_EPS", "Y_SPOOL", "Y_SPOOL_RATE"]
