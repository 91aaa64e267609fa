"""Observation layout shared by the environment, the baselines and the agents.

The observation is a flat float32 vector of normalised entries. Each entry is a physical
signal divided by a fixed scale, so ``physical = observation[i] * SCALES[i]`` (SI units).
Baselines decode the vector with :func:`decode`; nothing else about the env is private to them.
"""
from __future__ import annotations

import numpy as np

from svdp_gym.plant.parameters import NOMINAL

POSITION_SCALE_M = NOMINAL.stroke_m
VELOCITY_SCALE_M_S = 0.25
PRESSURE_SCALE_PA = 100e5
SERVO_SCALE_RAD_S = NOMINAL.servo_speed_limit_rad_s
"""Fixed normalisation of the measured servo speed (the nominal limit). The action is scaled by the
episode's own limit, ``SvdpEnv.servo_speed_limit_rad_s``, which randomisation may change."""
ACCELERATION_SCALE_M_S2 = 1.0
POSITION_ERROR_SCALE_M = 0.01
PREVIEW_STEPS = (10, 25, 50, 100)
"""Reference-velocity preview horizons, in 1 ms control periods."""

# (name, scale in SI, unit, description)
ENTRIES: tuple[tuple[str, float, str, str], ...] = (
    ("position", POSITION_SCALE_M, "m", "measured piston position"),
    ("velocity", VELOCITY_SCALE_M_S, "m/s", "piston velocity as the sensors give it"),
    ("p_piston", PRESSURE_SCALE_PA, "Pa", "piston-side chamber pressure (gauge)"),
    ("p_rod", PRESSURE_SCALE_PA, "Pa", "rod-side chamber pressure (gauge)"),
    ("servo_speed", SERVO_SCALE_RAD_S, "rad/s", "measured servo shaft speed"),
    ("reference_position", POSITION_SCALE_M, "m", "reference piston position now"),
    ("reference_velocity", VELOCITY_SCALE_M_S, "m/s", "reference piston velocity now"),
    ("reference_acceleration", ACCELERATION_SCALE_M_S2, "m/s^2", "reference piston acceleration now"),
    *(
        (f"reference_velocity_preview_{k}ms", VELOCITY_SCALE_M_S, "m/s", f"reference velocity {k} ms ahead")
        for k in PREVIEW_STEPS
    ),
    ("velocity_error", VELOCITY_SCALE_M_S, "m/s", "reference velocity minus measured velocity"),
    ("position_error", POSITION_ERROR_SCALE_M, "m", "reference position minus measured position"),
    ("previous_servo_action", 1.0, "-", "previous action[0] (servo reference / the servo speed limit)"),
    ("previous_valve_action", 1.0, "-", "previous action[1] (spool command mapped to [-1, 1])"),
)

NAMES: tuple[str, ...] = tuple(e[0] for e in ENTRIES)
SCALES: np.ndarray = np.array([e[1] for e in ENTRIES], dtype=np.float64)
INDEX: dict[str, int] = {name: i for i, name in enumerate(NAMES)}
SIZE = len(ENTRIES)


def decode(observation: np.ndarray) -> dict[str, float]:
    """Physical values (SI units) of one observation vector, keyed by entry name."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape != (SIZE,):
        raise ValueError(f"observation must have shape ({SIZE},), got {obs.shape}")
    physical = obs * SCALES
    return {name: float(physical[i]) for i, name in enumerate(NAMES)}
