"""The valve-cylinder's baseline: the controller a machine builder puts on a proportional valve.

Velocity feed-forward through the inverse of the valve's orifice law, plus a position P and a
velocity PI loop on the measured signals (the observation layout of ``svdp_gym.task.observation``):

    y = A_p / (K_A sqrt(dp_land)) (v_ff + k_x e_x + k_v (e_v + k_i int e_v dt)),  clipped to [-1, 1]

with v_ff the reference velocity ``preview`` ms ahead (the valve's and the pump's lag),
e_v, e_x the velocity and position errors, and dp_land the drop over one land that the supply
sets at steady motion: the LS margin minus half the regulator band in load sensing; in
constant-pressure mode, where both lands of the 2:1 spool drop the same dp, the one that
balances A_p (p_s - dp) - A_r dp against the gravity load's mean (both directions alike).
The gains act through the inverse valve gain, so that they are loop gains whatever the supply.
The integrator stops while the command saturates (conditional integration). One design
serves all three directions: a valve meters both ways. Gains tuned on the validation suite
only (docs/energy.md, "The valve-cylinder reference plant").
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S, DIRECTION_SIGNS
from svdp_gym.plant.parameters import NOMINAL, SvdpParameters
from svdp_gym.plant.valve_cylinder import ValveCylinderParameters, as_supply
from svdp_gym.task.observation import INDEX, PREVIEW_STEPS, SCALES, SIZE

_MEAN_GRAVITY_N = 1.3e3
"""F_g averaged over the stroke (table of figure 2.10's reconstruction: 3.7 kN to -1.1 kN)."""


@dataclass(frozen=True)
class ValveCylinderDesign:
    """Loop gains of :class:`ValveCylinderPolicy` (module docstring)."""

    velocity_gain: float = 0.11
    """k_v, dimensionless. Low: the valve-cylinder's lightly damped hydraulic resonance
    oscillates from k_v near 0.4 on (docs/energy.md)."""
    integral_gain_1_s: float = 10.0
    """k_i, 1/s: the PI's zero."""
    position_gain: float = 15.0
    """k_x, 1/s: the position loop's bandwidth."""
    preview_ms: int = 10
    """Feed-forward of the reference velocity this far ahead (one of the observation's previews, or 0)."""

    def __post_init__(self) -> None:
        for name in ("velocity_gain", "integral_gain_1_s", "position_gain"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1e4:
                raise ValueError(f"{name} must be a number in [0, 1e4), got {value!r}")
        if self.preview_ms not in (0, *PREVIEW_STEPS):
            raise ValueError(f"preview_ms must be one of {(0, *PREVIEW_STEPS)}, got {self.preview_ms!r}")


TUNED = ValveCylinderDesign()
"""The validation-tuned gains (docs/energy.md gives the sweep and its command)."""


def land_pressure_drop(supply: ValveCylinderParameters, params: SvdpParameters = NOMINAL) -> float:
    """The land drop dp_land (Pa) the feed-forward inverts (module docstring)."""
    if supply.supply_mode == "load_sensing":
        return supply.load_sensing_margin_pa - 0.5 * supply.pump_regulator_band_pa
    p_s = supply.pump_cutoff_pressure_pa - 0.5 * supply.pump_regulator_band_pa
    return (params.piston_area_m2 * p_s - _MEAN_GRAVITY_N) / (params.piston_area_m2 + params.rod_area_m2)


class ValveCylinderPolicy:
    """The controller as a policy with the stable-baselines3 ``predict`` signature.

    ``state`` is the velocity-error integral, shape (n_envs, 1); rows whose ``episode_start``
    is True restart at 0. ``action[1]`` is 0 (the valve-cylinder ids ignore it)."""

    def __init__(self, design: ValveCylinderDesign = TUNED, supply: ValveCylinderParameters | None = None,
                 params: SvdpParameters = NOMINAL, direction: str = "full") -> None:
        if direction not in DIRECTION_SIGNS:
            raise ValueError(f"direction must be one of {sorted(DIRECTION_SIGNS)}, got {direction!r}")
        self.design = design
        self.supply = as_supply(supply)
        self.direction = direction
        self.name = "valve_cylinder"
        self._feed_forward = params.piston_area_m2 / (self.supply.land_gain
                                                       * math.sqrt(land_pressure_drop(self.supply, params)))
        self._state: np.ndarray | None = None

    def __repr__(self) -> str:
        return f"ValveCylinderPolicy(direction={self.direction!r}, supply_mode={self.supply.supply_mode!r})"

    def reset(self) -> None:
        self._state = None

    def predict(self, observation: np.ndarray, state: np.ndarray | None = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
        if obs.ndim != 2 or obs.shape[1] != SIZE or not np.all(np.isfinite(obs)):
            raise ValueError(f"observation must be finite with shape ({SIZE},) or (n_envs, {SIZE}), "
                             f"got {np.shape(observation)}")
        n = obs.shape[0]
        if state is None:
            state = self._state
        integral = np.zeros((n, 1)) if state is None or np.shape(state) != (n, 1) else np.array(state, dtype=float)
        if episode_start is not None:
            starts = np.array(episode_start, dtype=bool).reshape(-1)
            integral[np.broadcast_to(starts, (n,)), 0] = 0.0
        phys = obs * SCALES
        d = self.design
        ahead = INDEX[f"reference_velocity_preview_{d.preview_ms}ms"] if d.preview_ms else INDEX["reference_velocity"]
        velocity_error = phys[:, INDEX["velocity_error"]]
        command = self._feed_forward * (phys[:, ahead] + d.position_gain * phys[:, INDEX["position_error"]]
                                        + d.velocity_gain * (velocity_error + d.integral_gain_1_s * integral[:, 0]))
        # conditional integration: not while the command saturates in the error's direction
        grow = ~(((command >= 1.0) & (velocity_error > 0.0)) | ((command <= -1.0) & (velocity_error < 0.0)))
        integral[grow, 0] += CONTROL_PERIOD_S * velocity_error[grow]
        action = np.zeros((n, 2), dtype=np.float32)
        action[:, 0] = np.clip(command, -1.0, 1.0)
        self._state = integral
        return (action[0] if single else action), integral


def make_valve_cylinder(direction: str = "full", supply: ValveCylinderParameters | dict | None = None,
                        design: ValveCylinderDesign = TUNED) -> ValveCylinderPolicy:
    """The tuned valve-cylinder baseline for ``direction`` and the supply of the env it drives."""
    return ValveCylinderPolicy(design, as_supply(supply), NOMINAL, direction)
