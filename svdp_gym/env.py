"""Gymnasium environment: SvDP velocity tracking at 1 kHz under a 25 bar pressure limit."""
from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from svdp_gym import plant as pl
from svdp_gym.constants import CONTROL_PERIOD_S, DIRECTION_SIGNS, END_STOP_TOLERANCE_M, RAD_S_TO_RPM
from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters
from svdp_gym.plant.parameters import randomize as randomize_params
from svdp_gym.task import observation as obs_layout
from svdp_gym.task.actions import validate_action
from svdp_gym.task.arguments import (
    CONDITION_PRESETS, KWARGS, RANDOM_TRAJECTORY, RENDER_MODES, TRAJECTORY_NAMES, check_arguments)
from svdp_gym.task.episode import NEUTRAL_STEP_INFO, REWARD_TERM_KEYS, EpisodeScore
from svdp_gym.task.references import draw as draw_reference
from svdp_gym.task.reward import RewardConfig
from svdp_gym.task.sensors import PositionSensor, SensorConfig
from svdp_gym.task.trajectories import Trajectory
from svdp_gym.task.window import HUMAN_FRAME_PERIODS, HumanWindow

_OBS_BOUND = 100.0
_float = np.float64  # info values: numbers that are also numpy scalars (TorchRL reads their dtype)
_int = np.int64
_NEUTRAL_STEP_INFO = {**NEUTRAL_STEP_INFO, "action_clipped": _int(0), "clipped_actions_total": _int(0)}
"""Per-step info keys at their neutral values, in the reset info too: vector-env infos always hold every key."""
REFERENCE_FAMILIES = ("stroke", "multi_segment", "sinusoid")
"""``info["reference_family"]`` indexes this tuple (-1: a user trajectory of another family)."""
__all__ = ["SvdpEnv", "CONDITION_PRESETS", "END_STOP_TOLERANCE_M", "KWARGS", "RANDOM_TRAJECTORY", "REFERENCE_FAMILIES",
           "REWARD_TERM_KEYS", "TRAJECTORY_NAMES"]
assert obs_layout.SIZE == 16 and len(obs_layout.PREVIEW_STEPS) == 4, "SvdpEnv._observation assumes this layout"


class SvdpEnv(gym.Env):
    """
    ## Description

    The Speed-variable Differential Pump (SvDP) of the thesis "Development of Control
    Strategies for the SvDP Concept": one servo motor drives two fixed gear pumps (28 and
    14.7 cm^3/rev) connected to the two chambers of an asymmetric cylinder that moves the
    outer link of a backhoe loader. There is no throttling main valve: the piston velocity
    is set by the motor speed, and a 2/2 proportional valve on the piston side bleeds oil to
    tank to hold the chamber pressures down. The plant is the thesis' full nonlinear model
    (chapter 2), integrated exactly 1 ms per control period.

    The task is to make the piston velocity track a reference trajectory (chapter 4) while
    keeping the lowest chamber pressure at or below 25 bar (section 3.2). With negative motion
    the flow imbalance of the pumps makes the pressures rise and the valve must bleed
    (``SvDP-Negative-v0``). Info keys, rendering and the ids: docs/environment.md.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``; out-of-range values are clipped and counted in ``info``.

    | Num | Action                          | Mapping                                   |
    |-----|---------------------------------|-------------------------------------------|
    | 0   | servo speed reference           | action * servo limit (3000 rpm nominal)   |
    | 1   | piston-side valve spool command | (action + 1) / 2, i.e. -1 closed, +1 open |

    NaN, infinite or wrongly shaped actions raise ``ValueError`` and the env does not advance.

    ## Observation Space

    ``Box(-100, 100, (16,), float32)``: each entry is a physical signal over a fixed scale
    (``svdp_gym.task.observation``).

    | Num   | Observation                                   | Scale    |
    |-------|-----------------------------------------------|----------|
    | 0     | measured piston position                      | 0.863 m  |
    | 1     | piston velocity as the sensors give it        | 0.25 m/s |
    | 2-3   | piston- and rod-side pressure p_p, p_r        | 100 bar  |
    | 4     | servo speed                                   | 3000 rpm |
    | 5-7   | reference position, velocity, acceleration    | 0.863 m, 0.25 m/s, 1 m/s^2 |
    | 8-11  | reference velocity 10, 25, 50, 100 ms ahead   | 0.25 m/s |
    | 12-13 | velocity and position error (reference - measured) | 0.25 m/s, 10 mm |
    | 14-15 | previous action                               | 1        |

    ## Rewards

    Per 1 ms period, with e the velocity error, e_x the position error, P the power throttled
    in the valves, |da/dt| the action rate and p_min the lowest chamber pressure, five weighted
    terms (``svdp_gym.task.reward``): tracking ``w_v (1 - min((e / e_scale)^2, 1))``, position
    ``w_x (1 - min((e_x / 10 mm)^2, 1))``, energy ``w_E (1 - min(P / 100 W, 1))``, action rate
    ``w_u (1 - min((|da/dt| / 100 /s)^2, 1))`` and pressure ``-min(w * max(p_min - 25 bar, 0), 1)``,
    with ``e_scale = 0.1 m/s``, ``w = 0.05 / bar`` and ``(w_v, w_x, w_E, w_u) = (0.6, 0.2, 0.1, 0.1)``
    by default, so every reward lies in [-1, 1] and is non-negative while the limit holds. With
    ``action_repeat = k`` the reward is the mean over the k periods. A terminated episode adds
    ``-1`` per remaining agent step. ``info["cost"]`` is ``max(p_min - 25 bar, 0)`` in bar.

    ## Starting State

    The piston rests at the trajectory's first position, the low chamber at the 2.5 bar
    anti-cavitation floor and the other chamber holding the gravity load, servo at rest,
    valves closed. With ``randomize=True`` the plant parameters are redrawn at every reset
    from ``self.np_random`` (``svdp_gym.plant.parameters.RandomizationRanges``).

    ## Episode End

    ``terminated`` when the piston reaches an end stop (within 0.1 mm) or the plant state stops
    being finite (``info["termination_reason"]``); ``truncated`` when the reference ends. At the
    end ``info["episode_metrics"]`` reports the errors, the pressure limit and the energy ledger
    over the direction's evaluation window.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import svdp_gym
    >>> env = gym.make("svdp_gym/SvDP-Negative-v0")
    >>> observation, info = env.reset(seed=0)
    >>> observation.shape
    (16,)

    ```

    - ``trajectory``: "quintic" (default), "ramp", "random" (drawn from ``self.np_random`` at every
      reset), a ``Trajectory`` (on the 1 ms period), a dict of arrays (``time_s`` or ``dt_s``, ``position_m``,
      optional ``velocity_m_s``, ``acceleration_m_s2``) or ``(fn, duration_s)``, ``fn(t) -> (x, v, a)``.
    - ``start``: "100mm" or "650mm" (full trajectory; directional ids accept only their own).
    - ``sensor_noise``: False (ideal), True (noisy position, SA2 estimate, section 8.2) or a ``SensorConfig``.
    - ``randomize``: False, True (default ranges) or a ``RandomizationRanges``.
    - ``action_repeat``: control periods (1 ms) per agent step, default 1.
    - ``params``: base ``SvdpParameters`` (inside the lookup tables' grids); ``reward``: a ``RewardConfig``.
    - ``substeps``: the integrator's first try of sub-steps per 1 ms (default 1).
    - ``render_mode``: None, "rgb_array" or "human" (a matplotlib window).
    - ``conditions``: None or "lab", the chapter 8 rig (``svdp_gym.task.conditions``): its loaded servo
      goes on top of ``params`` and of every randomised draw; an explicit ``sensor_noise`` replaces its sensor.
    - Configuration objects may be plain dicts of their fields (``svdp_gym.plain``).

    ## Version History

    - v0: initial release.
    """

    # Class value for action_repeat = 1; __init__ sets each instance's real-time rate.
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 1.0 / CONTROL_PERIOD_S}
    # The plant seam (svdp_gym.valve_cylinder_env): state entries of obs[4], servo_speed_rpm, valve_spool
    _drive_entry, _drive_scale, _drive_to_rpm, _spool_entry = pl.X_W, obs_layout.SCALES[4], RAD_S_TO_RPM, pl.X_SPP

    def __init__(self, direction: str = "positive", trajectory: Any = "quintic", start: str | None = None,
                 sensor_noise: bool | SensorConfig | None = None, randomize: bool | RandomizationRanges = False,
                 action_repeat: int = 1, params: SvdpParameters | None = None,
                 reward: RewardConfig | None = None, substeps: int = pl.DEFAULT_SUBSTEPS, render_mode: str | None = None,
                 conditions: str | None = None, **unknown: Any) -> None:
        checked = check_arguments(direction, trajectory, start, sensor_noise, randomize, action_repeat, params, reward,
                                  render_mode, conditions, **unknown)
        self.direction = checked.direction
        self.random_reference = checked.random_reference
        self.conditions = checked.conditions
        self.sensor_config = checked.sensor
        self.randomization: RandomizationRanges | None = checked.randomization
        self.action_repeat = checked.action_repeat
        # RecordVideo takes one frame per step: one step is action_repeat control periods.
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / (CONTROL_PERIOD_S * self.action_repeat)}
        self.base_params = checked.params
        self.reward_config = checked.reward
        self.render_mode = checked.render_mode

        self.plant = self._make_plant(self.base_params, substeps)
        self.sensor = PositionSensor(self.sensor_config)
        # Ideal sensors (no noise, true velocity) have no state: the step skips them.
        self._ideal_sensor = (self.sensor_config.position_noise_std_m == 0.0
                              and self.sensor_config.velocity_source == "true")
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(obs_layout.SIZE,), dtype=np.float32)

        self._set_trajectory(checked.trajectory)
        self._inv_scales = tuple((1.0 / np.r_[obs_layout.SCALES[:4], self._drive_scale, obs_layout.SCALES[5:]]).tolist())
        self._speed_limit = self.base_params.servo_speed_limit_rad_s
        self._stop_low = END_STOP_TOLERANCE_M
        self._stop_high = self.base_params.stroke_m - END_STOP_TOLERANCE_M
        self._k = 0
        self._previous_action = (0.0, 0.0)
        self._measured = (0.0, 0.0)
        self._score = EpisodeScore(self.reward_config, self._ref_position, self._ref_velocity, self._ref_acceleration,
                                   self._window)
        self._clip_count = 0
        self._history: list[tuple[float, ...]] = []
        self._renderer = None  # made on the first frame, kept: it draws only the new rows
        self._human_window: HumanWindow | None = None
        self._shown_k = 0
        self._done = True

    @property
    def params(self) -> SvdpParameters:
        """The episode's plant parameters (randomised at reset with ``randomize``)."""
        return self.plant.params

    @property
    def servo_speed_limit_rad_s(self) -> float:
        """The episode's servo speed limit: action[0] = +-1 commands +-this speed (rad/s)."""
        return self._speed_limit

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None and (not isinstance(options, Mapping) or len(options) > 0):
            raise ValueError(f"options must be None or an empty dict (the env takes no reset options), got {options!r}")
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
            seed = int(seed)
        super().reset(seed=seed)
        if self.random_reference:
            self._set_trajectory(draw_reference(DIRECTION_SIGNS[self.direction], self.np_random))
        params = self.base_params
        if self.randomization is not None:
            params = randomize_params(params, self.np_random, self.randomization)
            if self.conditions is not None:
                params = self.conditions.params(params)  # the preset's choices stay on top of the draw
        if params is not self.plant.params:
            self.plant.set_params(params)
        x0 = self._ref_position[0]
        self.plant.reset(position_m=x0)
        self._speed_limit = params.servo_speed_limit_rad_s
        self._stop_low = END_STOP_TOLERANCE_M
        self._stop_high = params.stroke_m - END_STOP_TOLERANCE_M
        self.sensor.reset(x0)
        self._k = 0
        self._previous_action = (0.0, 0.0)
        self._clip_count = 0
        self._score = EpisodeScore(self.reward_config, self._ref_position, self._ref_velocity, self._ref_acceleration,
                                   self._window)
        self._history = []
        self._done = False
        s = self.plant.state.tolist()
        self._measured = self.sensor.measure(s[0], s[1], self.np_random)
        if self.render_mode is not None:
            self._record(s, 0)
        info = self._state_info(s, 0)
        info.update(_NEUTRAL_STEP_INFO)
        info["remaining_periods"] = _int(self._episode_periods)
        info.update(self._reference_info)
        return self._observation(s, 0), info

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        a0, a1 = validate_action(action)
        c0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
        c1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
        clipped = (c0 != a0) + (c1 != a1)
        self._clip_count += clipped
        servo_ref, spool = self._plant_inputs(c0, c1)
        plant = self.plant
        state = plant.state
        advance = plant.advance_period
        score = self._score
        period = score.period
        # |da/dt| of this agent step, the same for each of its periods (comparable across action_repeat)
        previous0, previous1 = self._previous_action
        score.begin_step(max(abs(c0 - previous0), abs(c1 - previous1)) / (self.action_repeat * CONTROL_PERIOD_S),
                         plant.energy_j)
        measure = None if self._ideal_sensor else self.sensor.measure
        rng = None if measure is None else self.np_random
        stop_low = self._stop_low
        stop_high = self._stop_high
        end = self._episode_periods
        k = self._k
        last = state.tolist()  # the last finite state, restored if a period diverges
        energy_backup = plant.energy_j.tolist()
        reason = None
        periods = 0
        for _ in range(self.action_repeat):
            if not advance(servo_ref, spool, 0.0):
                self._restore(last, energy_backup)
                reason = "non_finite_state"
                break
            last = state.tolist()
            periods += 1
            k += 1
            period(k, last)
            if measure is not None:
                self._measured = measure(last[0], last[1], rng)  # SA2 runs every 1 ms period
            if last[0] <= stop_low or last[0] >= stop_high:
                reason = "end_stop"
                break
            if k >= end:
                break
        self._k = k
        if measure is None:
            self._measured = (last[0], last[1])
        self._previous_action = (c0, c1)
        info = self._state_info(last, k)
        reward = score.end_step(periods, info)
        info["action_clipped"] = _int(clipped)
        info["clipped_actions_total"] = _int(self._clip_count)
        remaining = end - k if end > k else 0
        info["remaining_periods"] = _int(remaining)
        info.update(self._reference_info)
        terminated = reason is not None
        truncated = not terminated and k >= end
        if terminated:
            reward += score.terminate(k, -(-remaining // self.action_repeat))  # ceil: agent steps left
            info["termination_reason"] = reason
        if terminated or truncated:
            self._done = True
            info["episode_metrics"] = score.summary()
        if self.render_mode is not None:
            self._record(last, k)
        return self._observation(last, k), reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        if self.render_mode == "human":
            self._show()
            return None
        return self._frame()

    def close(self) -> None:
        if self._human_window is not None:
            self._human_window.close()
            self._human_window = None
        super().close()

    # ------------------------------------------------------------------ helpers
    def _make_plant(self, params: SvdpParameters, substeps: int) -> pl.SvdpPlant:
        return pl.SvdpPlant(params, substeps=substeps)

    def _plant_inputs(self, c0: float, c1: float) -> tuple[float, float]:  # servo speed, spool fraction
        return c0 * self._speed_limit, 0.5 * (c1 + 1.0)

    def _set_trajectory(self, traj: Trajectory) -> None:
        self.trajectory = traj
        self._episode_periods = len(traj) if traj.direction == 0 else traj.evaluation_window[1]
        self._window = traj.evaluation_window
        # References as lists padded past the end (final position at rest), so that the step and
        # the preview index them without bounds checks: k <= len(traj), k + preview <= len + 100.
        pad = [0.0] * (max(obs_layout.PREVIEW_STEPS) + 1)
        self._ref_position = traj.position_m.tolist() + [float(traj.position_m[-1])] * len(pad)
        self._ref_velocity = traj.velocity_m_s.tolist() + pad
        self._ref_acceleration = traj.acceleration_m_s2.tolist() + pad
        family = traj.description.get("family", "stroke" if traj.direction else "multi_segment")
        self._reference_info = {
            "reference_family": _int(REFERENCE_FAMILIES.index(family) if family in REFERENCE_FAMILIES else -1),
            "reference_start_m": _float(traj.position_m[0]),
            "reference_end_m": _float(traj.position_m[-1]),
            "reference_peak_speed_m_s": _float(np.max(np.abs(traj.velocity_m_s))),
            "reference_duration_s": _float(traj.duration_s),
        }

    def _state_info(self, s: list[float], k: int) -> dict[str, Any]:
        return {
            "piston_position_m": _float(s[pl.X_POS]),
            "piston_velocity_m_s": _float(s[pl.X_VEL]),
            "reference_position_m": _float(self._ref_position[k]),
            "reference_velocity_m_s": _float(self._ref_velocity[k]),
            "p_piston_bar": _float(s[pl.X_PP] * 1e-5),
            "p_rod_bar": _float(s[pl.X_PR] * 1e-5),
            "servo_speed_rpm": _float(s[self._drive_entry] * self._drive_to_rpm),
            "valve_spool": _float(s[self._spool_entry]),
        }

    def _restore(self, state: list[float], energy: list[float]) -> None:
        self.plant.state[:] = state
        if not np.all(np.isfinite(self.plant.energy_j)):
            self.plant.energy_j[:] = energy

    def _observation(self, s: list[float], k: int) -> np.ndarray:
        i = self._inv_scales
        ref_v = self._ref_velocity
        ref_x = self._ref_position[k]
        ref_vel = ref_v[k]
        measured_x, measured_v = self._measured
        p1, p2, p3, p4 = obs_layout.PREVIEW_STEPS
        a0, a1 = self._previous_action
        return np.array((
            measured_x * i[0], measured_v * i[1], s[pl.X_PP] * i[2], s[pl.X_PR] * i[3], s[self._drive_entry] * i[4],
            ref_x * i[5], ref_vel * i[6], self._ref_acceleration[k] * i[7],
            ref_v[k + p1] * i[8], ref_v[k + p2] * i[9], ref_v[k + p3] * i[10], ref_v[k + p4] * i[11],
            (ref_vel - measured_v) * i[12], (ref_x - measured_x) * i[13], a0, a1,
        ), dtype=np.float32)

    def _record(self, s: list[float], k: int) -> None:
        self._history.append((k * CONTROL_PERIOD_S, s[pl.X_POS], self._ref_position[k], s[pl.X_VEL],
                              self._ref_velocity[k], s[pl.X_PP], s[pl.X_PR],
                              s[self._drive_entry] if self._drive_to_rpm else 0.0, s[self._spool_entry]))
        if self.render_mode == "human" and (k == 0 or self._done or k - self._shown_k >= HUMAN_FRAME_PERIODS):
            self._show()

    def _frame(self) -> np.ndarray:
        from svdp_gym.task.rendering import TraceRenderer, plot_ranges
        limit = self.reward_config.pressure_limit_bar
        renderer = self._renderer
        if renderer is None or renderer.pressure_limit_bar != limit:
            renderer = self._renderer = TraceRenderer(limit)
        ranges = plot_ranges(self._episode_periods * CONTROL_PERIOD_S, self.trajectory.velocity_m_s, limit,
                             self.plant.params.stroke_m, self._speed_limit)
        return renderer.render(self._history, ranges)

    def _show(self) -> None:
        if self._human_window is None:
            self._human_window = HumanWindow()
        self._shown_k = self._k
        self._human_window.show(self._frame())
