"""Alias of :mod:`svdp_gym.plant.analysis` (the module's place before the plant wing), kept so that
``svdp_gym.analysis.reference_open_loop``, ``steady_state`` and ``linearize`` still import."""
from svdp_gym.plant.analysis import *  # noqa: F401,F403
