"""The thesis' cascade controllers (chapter 7) as baseline policies for the SvDP env.

    import baselines
    policy = baselines.make("conservative", "positive")
    policy.set_servo_limit(env.unwrapped.servo_speed_limit_rad_s)   # after each env.reset
    action, state = policy.predict(obs, episode_start=[True])       # obs from an SvDP env

Controllers, discretisation and the figures against the thesis: docs/baselines.md.
"""
from .controllers import BlendedController, CascadeController, SwitchedController
from .designs import CONTROLLER_DESIGNS, ControllerDesign
from .policy import BaselinePolicy, available
from .policy import make as _make_svdp
from .valve_cylinder import ValveCylinderPolicy, make_valve_cylinder


def make(name: str, direction: str = "full", **kwargs):
    """:func:`baselines.policy.make` for the SvDP ids' controllers (:func:`available`), and
    ``"valve_cylinder"``: the ValveCylinder ids' baseline (:mod:`baselines.valve_cylinder`)."""
    return make_valve_cylinder(direction, **kwargs) if name == "valve_cylinder" else _make_svdp(name, direction, **kwargs)


__all__ = [
    "CONTROLLER_DESIGNS",
    "BaselinePolicy",
    "BlendedController",
    "CascadeController",
    "ControllerDesign",
    "SwitchedController",
    "ValveCylinderPolicy",
    "available",
    "make",
]
