"""The valve-cylinder reference task: :class:`SvdpEnv`'s task on the valve-cylinder plant.

``svdp_gym/ValveCylinder-Positive-v0``, ``-Negative-v0`` and ``-Full-v0`` are the SvDP ids'
task (references, observation layout, reward, cost, ``episode_metrics`` with the same energy
ledger, termination) on :class:`svdp_gym.plant.valve_cylinder.ValveCylinderPlant`, so that the
protocol's runner, ``train.py`` and the baselines' interface work on them unchanged. What
differs, and only here:

- ``action[0]`` is the 4/3 valve's spool command (-1 .. 1: full opening A-side .. B-side,
  positive extends); ``action[1]`` has no counterpart (the valve-cylinder has no bleed valve)
  and is ignored, but stays in the action space and the observation's previous action;
- observation entry 4 is the spool position (scale 1) instead of the servo speed;
  ``info["servo_speed_rpm"]`` is 0 (no servo), ``info["valve_spool"]`` the 4/3 spool position;
- ``supply``: a :class:`ValveCylinderParameters` (or a dict of its fields), e.g.
  ``{"supply_mode": "constant_pressure"}``; the default is load sensing.

``params`` are the SvDP's :class:`SvdpParameters`: the shared cylinder, load, hoses and fluid
(``randomize`` draws them as for the SvDP ids). The batched env (``svdp_gym.vector``) covers
the SvDP ids only: ``gymnasium.make_vec`` gives a ``SyncVectorEnv`` for these ids.
"""
from __future__ import annotations

from typing import Any

from svdp_gym.env import SvdpEnv
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.plant.valve_cylinder import Y_SPOOL, ValveCylinderParameters, ValveCylinderPlant, as_supply

__all__ = ["ValveCylinderEnv"]


class ValveCylinderEnv(SvdpEnv):
    """The SvDP task on the valve-cylinder reference plant (module docstring; docs/energy.md)."""

    _drive_entry, _drive_scale, _drive_to_rpm, _spool_entry = Y_SPOOL, 1.0, 0.0, Y_SPOOL

    def __init__(self, direction: str = "positive", supply: ValveCylinderParameters | dict | None = None,
                 **kwargs: Any) -> None:
        self.supply = as_supply(supply, "supply")
        super().__init__(direction, **kwargs)

    def _make_plant(self, params: SvdpParameters, substeps: int) -> ValveCylinderPlant:
        return ValveCylinderPlant(params, self.supply, substeps)

    def _plant_inputs(self, c0: float, c1: float) -> tuple[float, float]:
        return c0, 0.0
