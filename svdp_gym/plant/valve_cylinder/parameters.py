"""Valve and pump of the valve-cylinder reference plant, sized for the SvDP's cylinder and speeds.

The cylinder, load, friction, stroke, end stops, hoses, port reliefs, anti-cavitation check
valves and fluid are the SvDP's own (:class:`svdp_gym.plant.parameters.SvdpParameters`);
this dataclass holds only what the valve-cylinder adds: a 4/3 proportional directional valve
and a variable-displacement pump with a pressure compensator. Each field's source and the
sizing are in docs/energy.md ("The valve-cylinder reference plant").
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from svdp_gym.constants import BAR_TO_PA, RPM_TO_RAD_S
from svdp_gym.plain import from_plain

SUPPLY_MODES = ("load_sensing", "constant_pressure")
"""Pump compensator modes: a margin over the load pressure, or a fixed cut-off pressure."""

VALVE_CYLINDER_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType({
    "valve_rated_flow_m3_s": (1e-5, 1e-2),  # 0.6 - 600 l/min
    "valve_rated_land_drop_pa": (1e4, 1e7),
    "valve_b_land_ratio": (0.1, 1.0),
    "valve_natural_frequency_rad_s": (2.0 * math.pi * 1.0, 2.0 * math.pi * 1000.0),
    "valve_damping": (0.05, 5.0),
    "valve_land_leakage_m3_s_pa": (0.0, 1e-10),
    "valve_laminar_transition_pa": (1.0, 1e6),
    "pump_displacement_m3_rev": (1e-6, 1e-3),
    "pump_speed_rad_s": (100.0 * RPM_TO_RAD_S, 5000.0 * RPM_TO_RAD_S),
    "pump_time_constant_s": (1e-4, 1.0),
    "pump_regulator_band_pa": (1e4, 1e7),
    "pump_cutoff_pressure_pa": (10e5, 400e5),
    "load_sensing_margin_pa": (1e5, 100e5),
    "load_sensing_spool_band": (1e-4, 0.5),
    "supply_relief_pa": (10e5, 400e5),
    "supply_volume_m3": (1e-5, 0.1),
})
"""Accepted closed range of every numeric :class:`ValveCylinderParameters` field (SI units):
physical bounds that refuse unit slips (bar for Pa, l/min for m^3/s, rpm for rad/s)."""


@dataclass(frozen=True)
class ValveCylinderParameters:
    """The 4/3 valve and the pressure-compensated pump (docs/energy.md gives each source)."""

    supply_mode: str = "load_sensing"
    """One of :data:`SUPPLY_MODES`."""
    # --- 4/3 proportional directional valve (NG10 class, critically centred, 2:1 spool) --------
    valve_rated_flow_m3_s: float = 75.0 / 60000.0
    """Q_N: 75 l/min through one A-side land at the rated drop (NG10 catalogue class)."""
    valve_rated_land_drop_pa: float = 5.0 * BAR_TO_PA
    """Delta p_N per land: catalogues rate Q_N at 10 bar over the valve, 5 bar per control edge."""
    valve_b_land_ratio: float = 0.5
    """Opening of the B-side lands (P-B, B-T) over the A-side ones: the 2:1 spool matched to
    alpha = A_r / A_p = 0.5, so both lands of a flow path drop the same pressure."""
    valve_natural_frequency_rad_s: float = 2.0 * math.pi * 40.0
    """omega_v of the spool (second order): a 40 Hz -90 degree point, NG10 class with on-board
    electronics."""
    valve_damping: float = 0.8
    """zeta_v of the spool."""
    valve_land_leakage_m3_s_pa: float = 0.5 / 60000.0 / 100e5
    """Laminar leakage per land: P to T at null, both ports blocked, 0.5 l/min at 100 bar."""
    valve_laminar_transition_pa: float = 0.1 * BAR_TO_PA
    """Below this drop a land's orifice law is laminar (regularisation of the root's infinite
    slope at 0, components.check_valve_flow's argument)."""
    # --- variable-displacement pump with pressure compensator ---------------------------------
    pump_displacement_m3_rev: float = 71e-6
    """D_max: 71 cm^3/rev, the swash-plate size class that gives the 79 l/min of the fastest
    test stroke (213 mm/s into A_p) at 1500 rpm with 25 % reserve."""
    pump_speed_rad_s: float = 1500.0 * RPM_TO_RAD_S
    """Constant shaft speed of the four-pole electric motor at 50 Hz."""
    pump_time_constant_s: float = 10e-3
    """tau_p of the swash plate's first-order response to its regulator."""
    pump_regulator_band_pa: float = 5.0 * BAR_TO_PA
    """Pressure below the set point at which the regulator commands full displacement."""
    pump_cutoff_pressure_pa: float = 150.0 * BAR_TO_PA
    """Constant-pressure set point, and the load-sensing mode's pressure cut-off."""
    load_sensing_margin_pa: float = 20.0 * BAR_TO_PA
    """Delta p_LS: the set point over the load pressure in load-sensing mode (also the stand-by
    pressure at neutral, when the LS line is vented to tank)."""
    load_sensing_spool_band: float = 0.02
    """Spool travel over which the LS shuttle switches from tank to the fed work port."""
    supply_relief_pa: float = 170.0 * BAR_TO_PA
    """Main relief on the pump line (the SvDP's piston-side setting, same valve law)."""
    supply_volume_m3: float = 1.11e-3
    """Hose from pump to valve, as long as the SvDP's chamber lines (V_pline, table A.1)."""

    def __post_init__(self) -> None:
        if not isinstance(self.supply_mode, str) or self.supply_mode not in SUPPLY_MODES:
            raise ValueError(f"supply_mode must be one of {SUPPLY_MODES}, got {self.supply_mode!r}")
        for field in dataclasses.fields(self):
            if field.name == "supply_mode":
                continue
            value = getattr(self, field.name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{field.name} must be a real number, got {type(value).__name__}")
            low, high = VALVE_CYLINDER_RANGES[field.name]
            if not low <= float(value) <= high:
                raise ValueError(f"{field.name} must be a finite number in [{low:.6g}, {high:.6g}], got {value!r}")
            object.__setattr__(self, field.name, float(value))
        if not self.supply_relief_pa > self.pump_cutoff_pressure_pa:
            raise ValueError(f"supply_relief_pa must exceed pump_cutoff_pressure_pa = {self.pump_cutoff_pressure_pa}, "
                             f"got {self.supply_relief_pa}")

    @property
    def land_gain(self) -> float:
        """K_A of the A-side lands, Q = K_A y sqrt(dp): Q_N / sqrt(dp_N)."""
        return self.valve_rated_flow_m3_s / math.sqrt(self.valve_rated_land_drop_pa)

    @property
    def pump_max_flow_m3_s(self) -> float:
        return self.pump_displacement_m3_rev / (2.0 * math.pi) * self.pump_speed_rad_s


def as_supply(value: Any, name: str = "supply") -> ValveCylinderParameters:
    """``value`` (None, the dataclass or a dict of its fields) as :class:`ValveCylinderParameters`."""
    return ValveCylinderParameters() if value is None else from_plain(ValveCylinderParameters, value, name)
