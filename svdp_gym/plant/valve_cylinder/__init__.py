"""The valve-cylinder reference plant: the SvDP's cylinder and load behind a 4/3 proportional
valve and a pressure-compensated variable-displacement pump (issue 21; docs/energy.md).

``parameters`` (the valve and the pump, :class:`ValveCylinderParameters`), ``model`` (the
right-hand side and the ledger's rates, numba), ``integrator`` (its stiff integrator over one
control period), ``plant`` (the Python API re-exported here), ``efficiency`` (the pump's
shaft power from the states: Wilson's slip, friction and drag, for the shaft-energy
comparison). It imports the SvDP plant's parameters and component laws, and nothing above
the plant wing.
"""
from svdp_gym.plant.valve_cylinder.parameters import SUPPLY_MODES, ValveCylinderParameters, as_supply  # noqa: F401
from svdp_gym.plant.valve_cylinder.plant import *  # noqa: F401,F403
from svdp_gym.plant.valve_cylinder.plant import __all__ as _plant_all

__all__ = ["SUPPLY_MODES", "ValveCylinderParameters", "as_supply", *_plant_all]
