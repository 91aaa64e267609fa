"""Shaft power of the valve-cylinder's variable pump: Wilson's loss model on the plant's states.

The plant's pump delivers eps Q_max into the supply line (``model.rates_into``): that is the
hydraulic power of the ledger. The shaft must also make up the pump's own losses, which do
not change the circuit (a compensated pump sets its displacement for the flow the supply
needs), so they are computed from the recorded states instead of integrated by the plant:

    P_shaft = Q_pump dp + C_s dp^2 + omega / (2 pi) (C_f D_g dp + D_max p_drag)

with dp = p_s - p_T over the pump, Q_pump dp the hydraulic power, C_s dp the slip (laminar
leakage) that the swash plate displaces on top of the delivered flow, D_g = (Q_pump + C_s dp)
/ omega 2 pi the displacement actually set, C_f the Coulomb friction coefficient (friction
torque proportional to the pressure and the set displacement) and p_drag the viscous drag
torque at constant speed as a pressure on the full displacement. The structure is Wilson's
(slip, viscous drag, Coulomb friction coefficients; Ivantysyn and Ivantysynova, *Hydrostatic
Pumps and Motors*, 2001, the chapter on losses); the values are a swash-plate open-circuit
pump class at 1500 rpm (docs/energy.md, "Shaft energy").
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import BAR_TO_PA
from svdp_gym.plant.valve_cylinder.model import Y_EPS, Y_PS
from svdp_gym.plant.valve_cylinder.parameters import ValveCylinderParameters

__all__ = ["AXIAL_PISTON_PUMP", "PumpLosses", "check_real_fields", "shaft_power_w"]


def check_real_fields(config: Any, ranges: Mapping[str, tuple[float, float]]) -> None:
    """Every field of the frozen dataclass ``config`` as a float inside its ``ranges`` entry (in place).

    Raises TypeError / ValueError naming the field and its accepted range."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise TypeError(f"{field.name} must be a real number, got {type(value).__name__}")
        low, high = ranges[field.name]
        if not low <= float(value) <= high:  # False for NaN
            raise ValueError(f"{field.name} must be in [{low:g}, {high:g}], got {value!r}")
        object.__setattr__(config, field.name, float(value))


@dataclass(frozen=True)
class PumpLosses:
    """Wilson's loss coefficients of a pump (module docstring); ranges refuse unit slips."""

    slip_at_rated: float = 0.03
    """C_s as the slip over Q_max at ``rated_pressure_pa``: eta_v = 0.97 at full stroke there."""
    rated_pressure_pa: float = 150.0 * BAR_TO_PA
    """The pressure the slip is rated at (the plant's cut-off)."""
    friction_coefficient: float = 0.04
    """C_f: Coulomb friction torque over the ideal torque D_g dp / 2 pi."""
    drag_pressure_pa: float = 1.5 * BAR_TO_PA
    """p_drag: the no-load drag torque at the pump's constant speed, as D_max p_drag / 2 pi."""

    def __post_init__(self) -> None:
        check_real_fields(self, {"slip_at_rated": (0.0, 0.5), "rated_pressure_pa": (1e5, 1e8),
                                 "friction_coefficient": (0.0, 1.0), "drag_pressure_pa": (0.0, 1e7)})

    def slip_coefficient_m3_s_pa(self, supply: ValveCylinderParameters) -> float:
        """C_s in m^3/(s Pa) for ``supply``'s pump."""
        return self.slip_at_rated * supply.pump_max_flow_m3_s / self.rated_pressure_pa


AXIAL_PISTON_PUMP = PumpLosses()
"""The swash-plate pump class the valve-cylinder uses (docs/energy.md gives the efficiencies)."""


def shaft_power_w(states: np.ndarray, supply: ValveCylinderParameters, tank_pressure_pa: float,
                  losses: PumpLosses = AXIAL_PISTON_PUMP) -> dict[str, np.ndarray]:
    """Per state row of ``states`` (n, 8): the pump's hydraulic power and its loss terms (W):
    ``hydraulic``, ``volumetric`` (slip), ``friction``, ``drag`` and ``shaft``, their sum."""
    if not isinstance(supply, ValveCylinderParameters):
        raise TypeError(f"supply must be ValveCylinderParameters, got {type(supply).__name__}")
    if not isinstance(losses, PumpLosses):
        raise TypeError(f"losses must be PumpLosses, got {type(losses).__name__}")
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] <= max(Y_PS, Y_EPS):
        raise ValueError(f"states must be an (n, 8) array of valve-cylinder states, got shape {x.shape}")
    dp = x[:, Y_PS] - tank_pressure_pa
    q_pump = supply.pump_max_flow_m3_s * x[:, Y_EPS]
    slip = losses.slip_coefficient_m3_s_pa(supply) * dp
    speed = supply.pump_speed_rad_s
    displacement_set = (q_pump + slip) / speed  # m^3/rad
    hydraulic = q_pump * dp
    volumetric = slip * dp
    friction = losses.friction_coefficient * np.abs(displacement_set * dp) * speed
    drag = np.full_like(dp, supply.pump_displacement_m3_rev / (2.0 * math.pi) * losses.drag_pressure_pa * speed)
    return {"hydraulic": hydraulic, "volumetric": volumetric, "friction": friction, "drag": drag,
            "shaft": hydraulic + volumetric + friction + drag}
