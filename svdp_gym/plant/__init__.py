"""The plant wing: the SvDP's physics, and nothing of the task or the protocol.

``parameters`` (appendix A), ``tables`` and ``data/`` (the maps the thesis gives as figures),
``components`` (the component laws of chapter 2), ``model`` (the right-hand side),
``integrator`` (ROS34PW2 over one control period), ``simulation`` (the Python API re-exported
here: :func:`simulate`, :func:`rhs`, :func:`rest_state`, :data:`STATE_NAMES`,
:class:`SvdpPlant`) and ``analysis`` (reference solver, steady states, linearisation).
It imports only :mod:`svdp_gym.constants` from outside itself.
"""
from svdp_gym.plant.parameters import NOMINAL, SvdpParameters  # noqa: F401
from svdp_gym.plant.simulation import *  # noqa: F401,F403
from svdp_gym.plant.simulation import __all__ as _simulation_all

__all__ = ["NOMINAL", "SvdpParameters", *_simulation_all]
