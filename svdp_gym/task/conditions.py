"""The laboratory test setup (thesis chapter 8, appendix B) as an env preset.

The thesis' only measurements of the real machine are its chapter 8 tests of the
conservative controllers (table 9.3). ``LAB`` collects what chapter 8, section 2.2.1 and
appendix B say about that setup and that the nominal env leaves out, one field per choice:

* **loaded servo drive**, 80 Hz and zeta 0.65 instead of table 2.5's unloaded 100 Hz / 0.35:
  section 2.2.1 fitted table 2.5 on small steps with the PDVs open, and reports that "with the
  cylinder loaded and with a step of 1500 rpm" omega_n "may be as low as 80 Hz and zeta_m up
  to 0.65". The lab tests run the loaded cylinder with 2500 rpm commands (chapter 4).
* **noisy position sensor and the SA2 estimator** (section 8.2, eq. 8.5): only the position
  is measured (appendix B.1), its noise is white (figure 8.1), and the velocity fed back is
  SA2's, at the PLC's 1 kHz (section 8.1).
* **a second-order low-pass on the velocity estimate at 500 rad/s** (section 8.2: "a second
  order low pass filter is implemented. The cutoff frequency ... is placed at 500 rad/s";
  section 8.3.1 blames its phase shift for the slow oscillation in figures 8.3 and 8.4).
  Discretised with Tustin like every PLC filter (section 8.1). Its damping is not printed:
  1/sqrt(2) (Butterworth) makes the -3 dB point the stated cut-off.
* **the noise level**: section 8.2 gives the estimate's 5.8 mm/s rms error after choosing
  the filtered SA2, not the noise itself, so the std is backed out for SA2 *with* the filter
  (``LAB_NOISE_STD_M``, about 6x ``sensors.SA2_CALIBRATED_NOISE_STD_M``, which is
  calibrated on the unfiltered SA2). docs/lab.md shows what the other reading gives.

* **free air released and absorbed** (``SvdpParameters.air_release``, docs/lab.md "Fluid
  model"): section 8.3.1 blames the test from 100 mm on the oil's stiffness at low pressure;
  the option replaces eq. (2.19)'s constant epsilon_A0 by a free-air state per volume with the
  parameters fitted on section 2.1.6 / 2.2.3 / figure 2.7, not on the lab's errors.

Not modelled, because the text gives nothing to build it from: pressure sensor noise (none
described; section 8.3.1 reports a rod-side offset, which no conservative controller reads),
the Coulomb friction's position dependence (section 2.2.2) and the "nonlinear friction" at
positive velocity (appendix B.3), and the pump-map errors behind the model's pressure levels
(section 2.2.3). docs/lab.md compares the preset with table 9.3.

Use: ``gym.make(env_id, conditions="lab", ...)``: the env puts the loaded servo (and the fluid) on top of the
user's ``params`` and of every randomised draw (``svdp_gym.task.arguments``); an explicit
``sensor_noise`` replaces the preset's sensor. ``gym.make(env_id, **lab_env_kwargs())`` gives the
preset alone (there a user ``params`` would replace the preset's whole entry).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.plant.parameters import PARAMETER_RANGES, SvdpParameters
from svdp_gym.task.sensors import FILTER_CUTOFF_RANGE_RAD_S, SensorConfig

LAB_NOISE_STD_M = 5.9e-5
"""Position noise std that gives the filtered SA2 estimate 5.8 mm/s rms error on quintic(+1).

Reproduce with:
    python -c "from svdp_gym.task.conditions import LAB; from svdp_gym.task.sensors import calibrate_noise_std; print(calibrate_noise_std(config=LAB.sensor_config()))"
"""

LAB_FILTER_CUTOFF_RAD_S = 500.0
"""Cut-off of the rig's low-pass on the velocity estimate, section 8.2."""

_SERVO_HZ_RANGE = tuple(w / (2.0 * math.pi) for w in PARAMETER_RANGES["servo_natural_frequency_rad_s"])


@dataclass(frozen=True)
class LabConditions:
    """What the test setup adds to the nominal model; each field cites its source above.

    servo_natural_frequency_hz, servo_damping: the loaded servo of section 2.2.1.
    position_noise_std_m: white noise on the measured position (section 8.2, calibrated).
    sa2_delta_m_s2: SA2's delta (not printed; the env's default, see ``svdp_gym.task.sensors``).
    velocity_filter_cutoff_rad_s, velocity_filter_damping: the second-order low-pass on the
    SA2 estimate (section 8.2; damping not printed).
    air_release: the fluid option with free air released and absorbed (section 8.3.1).
    """

    servo_natural_frequency_hz: float = 80.0
    servo_damping: float = 0.65
    position_noise_std_m: float = LAB_NOISE_STD_M
    sa2_delta_m_s2: float = SensorConfig().delta_m_s2
    velocity_filter_cutoff_rad_s: float = LAB_FILTER_CUTOFF_RAD_S
    velocity_filter_damping: float = 1.0 / math.sqrt(2.0)
    air_release: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.air_release, (bool, np.bool_)):
            raise TypeError(f"air_release must be a bool, got {type(self.air_release).__name__}")
        object.__setattr__(self, "air_release", bool(self.air_release))
        accepted = {
            "servo_natural_frequency_hz": _SERVO_HZ_RANGE,
            "servo_damping": PARAMETER_RANGES["servo_damping"],
            "position_noise_std_m": (0.0, 1e-2),
            "sa2_delta_m_s2": (1e-3, 1e4),
            "velocity_filter_cutoff_rad_s": (0.0, FILTER_CUTOFF_RANGE_RAD_S[1]),
            "velocity_filter_damping": (0.1, 5.0),
        }
        for name, (low, high) in accepted.items():
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
            if not low <= float(value) <= high:
                raise ValueError(f"{name} must be a finite number in [{low:.6g}, {high:.6g}], got {value!r}")
            object.__setattr__(self, name, float(value))
        self.sensor_config()  # the sensor's own checks (the filter cut-off's gap below 1 rad/s)

    def params(self, base: SvdpParameters = NOMINAL) -> SvdpParameters:
        """``base`` with the loaded servo and, if ``air_release``, the air-release fluid option on."""
        if not isinstance(base, SvdpParameters):
            raise TypeError(f"base must be SvdpParameters, got {type(base).__name__}")
        fluid = {"air_release": 1.0} if self.air_release else {}
        return dataclasses.replace(base, servo_natural_frequency_rad_s=2.0 * math.pi * self.servo_natural_frequency_hz,
                                   servo_damping=self.servo_damping, **fluid)

    def sensor_config(self) -> SensorConfig:
        """Noisy position, SA2, and the low-pass on its estimate."""
        return SensorConfig(position_noise_std_m=self.position_noise_std_m, delta_m_s2=self.sa2_delta_m_s2,
                            velocity_source="sa2", velocity_filter_cutoff_rad_s=self.velocity_filter_cutoff_rad_s,
                            velocity_filter_damping=self.velocity_filter_damping)

    def env_kwargs(self) -> dict[str, Any]:
        """SvdpEnv keyword arguments of these conditions (a new dict each call)."""
        return {"params": self.params(), "sensor_noise": self.sensor_config()}


LAB = LabConditions()
"""The test setup of chapter 8 / appendix B."""


def lab_env_kwargs() -> dict[str, Any]:
    """``LAB.env_kwargs()``: ``params`` (loaded servo) and ``sensor_noise`` (noise, SA2, filter).

    Merged as ``{**lab_env_kwargs(), **user_kwargs}``, a user ``params`` or ``sensor_noise``
    replaces the lab's whole entry; ``conditions="lab"`` composes instead (``LAB.params(base)``
    puts the loaded servo and the air-release fluid on other parameters).
    """
    return LAB.env_kwargs()
