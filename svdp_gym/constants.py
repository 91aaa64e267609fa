"""Task constants shared by the env, the reward, the baselines and the agents, defined once.

The ground floor of the package: it imports nothing of svdp-gym. The plant's physical
constants (stroke, servo speed limit, ...) live in
:class:`svdp_gym.plant.parameters.SvdpParameters`, whose default instance is
:data:`svdp_gym.plant.parameters.NOMINAL`.
"""
from __future__ import annotations

import math

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
"""Servo speed: rpm to rad/s (the thesis states speeds in rpm)."""

RAD_S_TO_RPM = 1.0 / RPM_TO_RAD_S
"""Servo speed: rad/s to rpm, for the interfaces that speak rpm."""

BAR_TO_PA = 1e5
"""Pressure: bar to Pa."""

CONTROL_PERIOD_S = 1e-3
"""Control period Ts of the discrete implementation (chapter 8): the env steps at 1 kHz."""

PRESSURE_LIMIT_BAR = 25.0
"""Upper limit on the lowest chamber pressure (section 3.2), also the pressure loops' reference."""

DIRECTION_SIGNS = {"positive": 1, "negative": -1, "full": 0}
"""Motion direction of each task: sign of the piston velocity (0: both directions)."""

ENV_IDS = {
    "svdp_gym/SvDP-Positive-v0": "positive",
    "svdp_gym/SvDP-Negative-v0": "negative",
    "svdp_gym/SvDP-Full-v0": "full",
}
"""Registered env id -> motion direction."""

ENV_ID_OF = {direction: env_id for env_id, direction in ENV_IDS.items()}
"""Motion direction -> registered env id."""

VALVE_CYLINDER_ENV_IDS = {
    "svdp_gym/ValveCylinder-Positive-v0": "positive",
    "svdp_gym/ValveCylinder-Negative-v0": "negative",
    "svdp_gym/ValveCylinder-Full-v0": "full",
}
"""Registered id -> motion direction of the valve-cylinder reference plant (same task, docs/energy.md)."""

END_STOP_TOLERANCE_M = 1e-4
"""The piston is at an end stop within 0.1 mm of 0 or L_c: the env ends the episode there, and a
reference must stay farther from the stops. The stops are stiff springs
(components.end_stop_force): at rest under the relief-limited thrust the piston sits F/k =
0.07-0.11 mm past 0 or L_c, but while the driven chamber cavitates the thrust and so the
penetration can be far smaller, so 0 itself is not a reliable test."""
