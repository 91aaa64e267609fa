"""The thesis' cascade controllers (chapter 7) as baseline policies for the SvDP env.

    import baselines
    policy = baselines.make("conservative", "positive")
    action, state = policy.predict(obs, episode_start=[True])   # obs from an SvDP env
"""
from .controllers import (
    CONTROLLER_DESIGNS,
    BlendedController,
    CascadeController,
    ControllerDesign,
    SwitchedController,
)
from .policy import BaselinePolicy, available, make

__all__ = [
    "CONTROLLER_DESIGNS",
    "BaselinePolicy",
    "BlendedController",
    "CascadeController",
    "ControllerDesign",
    "SwitchedController",
    "available",
    "make",
]
