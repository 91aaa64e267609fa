"""Gymnasium environment: SvDP velocity tracking at 1 kHz under a 25 bar pressure limit."""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from svdp_gym import observation as obs_layout
from svdp_gym import plant as pl
from svdp_gym.parameters import RandomizationRanges, SvdpParameters, randomize as randomize_params
from svdp_gym.reward import EpisodeMetrics, RewardConfig, step_reward, termination_penalty
from svdp_gym.sensors import PositionSensor, SensorConfig
from svdp_gym.trajectories import Trajectory, make_trajectory

DIRECTIONS = {"positive": 1, "negative": -1, "full": 0}
_OBS_BOUND = 100.0


class SvdpEnv(gym.Env):
    """
    ## Description

    The Speed-variable Differential Pump (SvDP) of the thesis "Development of Control
    Strategies for the SvDP Concept": one servo motor drives two fixed gear pumps (28 and
    14.7 cm^3/rev) connected to the two chambers of an asymmetric cylinder that moves the
    outer link of a backhoe loader. There is no throttling main valve: the piston velocity
    is set by the motor speed, and a 2/2 proportional valve on the piston side bleeds oil to
    tank to hold the chamber pressures down. The plant is the thesis' full nonlinear model
    (chapter 2: both pumps with their efficiency maps, six check valves, two relief valves,
    two proportional valves, line leakage, pressure-dependent bulk modulus, second-order
    servo, position-dependent equivalent mass and gravity load, end stops), integrated
    exactly 1 ms per control period.

    The task is to make the piston velocity track a reference trajectory (chapter 4) while
    keeping the lowest chamber pressure at or below 25 bar (section 3.2). With positive
    motion the pressures fall to the 2.5 bar anti-cavitation floor by themselves; with
    negative motion the flow imbalance of the pumps makes them rise and the valve must bleed
    (``SvDP-Negative-v0``).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``; out-of-range values are clipped and counted in ``info``.

    | Num | Action                         | Mapping                                    |
    |-----|--------------------------------|--------------------------------------------|
    | 0   | servo speed reference          | action * 3000 rpm                          |
    | 1   | piston-side valve spool command | (action + 1) / 2, i.e. -1 closed, +1 open |

    NaN, infinite or wrongly shaped actions raise ``ValueError`` and the env does not advance.

    ## Observation Space

    ``Box(-100, 100, (16,), float32)``: each entry is a physical signal over a fixed scale
    (``svdp_gym.observation``); the bounds lie beyond anything the relief valves and end
    stops let the plant reach (the largest, a position error across the whole stroke, is 86).

    | Num | Observation                          | Scale        |
    |-----|--------------------------------------|--------------|
    | 0   | measured piston position             | 0.863 m      |
    | 1   | piston velocity as the sensors give it (true, or SA2 estimate with noise) | 0.25 m/s |
    | 2   | piston-side pressure p_p             | 100 bar      |
    | 3   | rod-side pressure p_r                | 100 bar      |
    | 4   | servo speed                          | 3000 rpm     |
    | 5   | reference position                   | 0.863 m      |
    | 6   | reference velocity                   | 0.25 m/s     |
    | 7   | reference acceleration               | 1 m/s^2      |
    | 8-11 | reference velocity 10, 25, 50, 100 ms ahead | 0.25 m/s |
    | 12  | velocity error (reference - measured) | 0.25 m/s    |
    | 13  | position error (reference - measured) | 10 mm       |
    | 14-15 | previous action                    | 1            |

    ## Rewards

    Per 1 ms period, with e the true velocity error and p_min the lowest chamber pressure:
    ``reward = 1 - min((e / e_scale)^2, 1) - min(w * max(p_min - 25 bar, 0), 1)`` with
    ``e_scale = 0.1 m/s`` and ``w = 0.05 / bar`` by default, so every reward lies in [-1, 1]
    and, while the limit holds and |e| <= e_scale, the return of an N-period episode is
    ``N (1 - rms(e)^2 / e_scale^2)``. With ``action_repeat = k`` the reward is the mean
    over the k periods. A terminated episode adds ``-1`` per remaining agent step, so
    ending early never pays. ``info["cost"]`` is ``max(p_min - 25 bar, 0)`` in bar (the
    largest over the repeated periods), for constrained-RL libraries.

    ## Starting State

    The piston rests at the trajectory's first position, the low chamber at the 2.5 bar
    anti-cavitation floor and the other chamber holding the gravity load, servo at rest,
    valves closed. With ``randomize=True`` the plant parameters are redrawn at every reset
    from ``self.np_random`` (``svdp_gym.parameters.RandomizationRanges``).

    ## Episode End

    - ``terminated``: the piston reaches an end stop (0 or 863 mm), or the plant state stops
      being finite (the observation then repeats the last finite state and
      ``info["termination_reason"]`` says why).
    - ``truncated``: the reference trajectory has ended. Positive / negative ids run the
      trajectory up to the end of their direction's evaluation window (rest, stroke, dwell);
      the full id runs both strokes.
    - At the end of every episode ``info["episode_metrics"]`` reports, over the direction's
      evaluation window: rms / max velocity error (mm/s), rms / max position error (mm), rms
      piston-pressure error to 25 bar, time above and maximum excess of the limit, pump
      hydraulic energy and the energy throttled in the valves (J).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import svdp_gym
    >>> env = gym.make("svdp_gym/SvDP-Negative-v0")
    >>> observation, info = env.reset(seed=0)
    >>> observation.shape
    (16,)
    >>> observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> round(info["p_piston_bar"], 1) > 0
    True

    ```

    - ``direction``: "positive", "negative" or "full" (set by the id).
    - ``trajectory``: "quintic" (default), "ramp", a ``Trajectory``, a dict of arrays
      (``time_s``, ``position_m``, optional ``velocity_m_s``, ``acceleration_m_s2``) or
      ``(fn, duration_s)`` with ``fn(t) -> (position, velocity, acceleration)``.
    - ``start``: "100mm" or "650mm" (full trajectory; directional ids accept only their own).
    - ``sensor_noise``: False (ideal sensors), True (position noise calibrated so the SA2
      differentiator gives about 5.8 mm/s rms velocity error, section 8.2), or a ``SensorConfig``.
    - ``randomize``: False, True (default ranges) or a ``RandomizationRanges``.
    - ``action_repeat``: control periods (1 ms) per agent step, default 1.
    - ``params``: base ``SvdpParameters``; ``reward``: a ``RewardConfig``.
    - ``substeps``: integrator sub-steps per 1 ms (default 2).

    ## Version History

    - v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, direction: str = "positive", trajectory: Any = "quintic", start: str | None = None,
                 sensor_noise: bool | SensorConfig = False, randomize: bool | RandomizationRanges = False,
                 action_repeat: int = 1, params: SvdpParameters | None = None,
                 reward: RewardConfig | None = None, substeps: int = 2, render_mode: str | None = None) -> None:
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) or not 1 <= action_repeat <= 1000:
            raise ValueError(f"action_repeat must be an integer in [1, 1000], got {action_repeat!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if params is not None and not isinstance(params, SvdpParameters):
            raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
        if reward is not None and not isinstance(reward, RewardConfig):
            raise TypeError(f"reward must be a RewardConfig, got {type(reward).__name__}")
        self.direction = direction
        self.trajectory: Trajectory = make_trajectory(trajectory, DIRECTIONS[direction], start)
        if isinstance(sensor_noise, SensorConfig):
            self.sensor_config = sensor_noise
        elif isinstance(sensor_noise, (bool, np.bool_)):
            self.sensor_config = SensorConfig() if sensor_noise else SensorConfig.ideal()
        else:
            raise TypeError(f"sensor_noise must be a bool or a SensorConfig, got {type(sensor_noise).__name__}")
        if isinstance(randomize, RandomizationRanges):
            self.randomization: RandomizationRanges | None = randomize
        elif isinstance(randomize, (bool, np.bool_)):
            self.randomization = RandomizationRanges() if randomize else None
        else:
            raise TypeError(f"randomize must be a bool or RandomizationRanges, got {type(randomize).__name__}")
        self.action_repeat = int(action_repeat)
        self.base_params = params if params is not None else SvdpParameters()
        self.reward_config = reward if reward is not None else RewardConfig()
        self.render_mode = render_mode

        self.plant = pl.SvdpPlant(self.base_params, substeps=substeps)
        self.sensor = PositionSensor(self.sensor_config)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(obs_layout.SIZE,), dtype=np.float32)

        traj = self.trajectory
        self._episode_periods = len(traj) if traj.direction == 0 else traj.evaluation_window[1]
        self._window = traj.evaluation_window
        self._ref_position = traj.position_m.tolist()
        self._ref_velocity = traj.velocity_m_s.tolist()
        self._ref_acceleration = traj.acceleration_m_s2.tolist()
        self._inv_scales = (1.0 / obs_layout.SCALES).tolist()
        self._speed_limit = self.base_params.servo_speed_limit_rad_s
        self._k = 0
        self._previous_action = (0.0, 0.0)
        self._measured = (0.0, 0.0)
        self._metrics = EpisodeMetrics(pl.CONTROL_PERIOD_S)
        self._clip_count = 0
        self._history: list[tuple[float, ...]] = []
        self._done = True

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        params = self.base_params
        if self.randomization is not None:
            params = randomize_params(params, self.np_random, self.randomization)
        self.plant.set_params(params)
        self.plant.reset(position_m=self._ref_position[0])
        self._speed_limit = params.servo_speed_limit_rad_s
        self.sensor.reset(self._ref_position[0])
        self._k = 0
        self._previous_action = (0.0, 0.0)
        self._clip_count = 0
        self._metrics = EpisodeMetrics(pl.CONTROL_PERIOD_S)
        self._history = []
        self._done = False
        state = self.plant.state
        self._measured = self.sensor.measure(state[pl.X_POS], state[pl.X_VEL], self.np_random)
        if self.render_mode == "rgb_array":
            self._record()
        return self._observation(), {"params": params, "remaining_periods": self._episode_periods}

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        a0, a1 = self._validate_action(action)
        clipped_0 = min(max(a0, -1.0), 1.0)
        clipped_1 = min(max(a1, -1.0), 1.0)
        clipped = (clipped_0 != a0) + (clipped_1 != a1)
        self._clip_count += clipped
        servo_ref = clipped_0 * self._speed_limit
        spool = 0.5 * (clipped_1 + 1.0)

        plant = self.plant
        state = plant.state
        stroke = plant.params.stroke_m
        config = self.reward_config
        window_start, window_stop = self._window
        tracking_sum = pressure_sum = 0.0
        cost_max = 0.0
        terminated = False
        reason = None
        periods = 0
        for _ in range(self.action_repeat):
            backup = state.copy()
            if not plant.advance_period(servo_ref, spool, 0.0):
                state[:] = backup
                terminated, reason = True, "non_finite_state"
                break
            periods += 1
            self._k += 1
            k = self._k
            position = state[pl.X_POS]
            velocity = state[pl.X_VEL]
            ref_position, ref_velocity = self._reference(k)
            velocity_error = ref_velocity - velocity
            tracking, pressure, cost = step_reward(velocity_error, min(state[pl.X_PP], state[pl.X_PR]), config)
            tracking_sum += tracking
            pressure_sum += pressure
            cost_max = max(cost_max, cost)
            if window_start <= k < window_stop:
                if k == window_start:
                    self._metrics.energy_start = tuple(plant.energy_j.tolist())
                self._metrics.add(velocity_error, ref_position - position, state[pl.X_PP], cost)
                self._metrics.energy_end = tuple(plant.energy_j.tolist())
            if position <= 0.0 or position >= stroke:
                terminated, reason = True, "end_stop"
                break
            if k >= self._episode_periods:
                break
        periods = max(periods, 1)
        reward = (tracking_sum + pressure_sum) / periods
        self._measured = self.sensor.measure(state[pl.X_POS], state[pl.X_VEL], self.np_random)
        self._previous_action = (clipped_0, clipped_1)
        truncated = not terminated and self._k >= self._episode_periods
        remaining = max(self._episode_periods - self._k, 0)
        if terminated:
            reward += termination_penalty(math.ceil(remaining / self.action_repeat))
        info = {
            "piston_position_m": float(state[pl.X_POS]),
            "piston_velocity_m_s": float(state[pl.X_VEL]),
            "reference_position_m": self._reference(self._k)[0],
            "reference_velocity_m_s": self._reference(self._k)[1],
            "p_piston_bar": float(state[pl.X_PP]) * 1e-5,
            "p_rod_bar": float(state[pl.X_PR]) * 1e-5,
            "servo_speed_rpm": float(state[pl.X_W]) * (60.0 / (2.0 * math.pi)),
            "valve_spool": float(state[pl.X_SPP]),
            "cost": cost_max,
            "reward_tracking": tracking_sum / periods,
            "reward_pressure": pressure_sum / periods,
            "action_clipped": clipped,
            "clipped_actions_total": self._clip_count,
        }
        if terminated:
            info["termination_reason"] = reason
        if terminated or truncated:
            self._done = True
            info["episode_metrics"] = self._metrics.summary()
        if self.render_mode == "rgb_array":
            self._record()
        return self._observation(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from svdp_gym.rendering import render_history
        return render_history(np.array(self._history), self.reward_config.pressure_limit_bar)

    # ------------------------------------------------------------------ helpers
    def _reference(self, k: int) -> tuple[float, float]:
        n = len(self._ref_position)
        if k >= n:
            return self._ref_position[-1], 0.0
        return self._ref_position[k], self._ref_velocity[k]

    def _validate_action(self, action) -> tuple[float, float]:
        if isinstance(action, np.ndarray) and action.shape == (2,):
            a0 = float(action[0])
            a1 = float(action[1])
        else:
            arr = np.asarray(action, dtype=np.float64) if not isinstance(action, (str, bytes)) else None
            if arr is None or arr.shape != (2,):
                raise ValueError(f"action must have shape (2,), got {getattr(arr, 'shape', type(action).__name__)}")
            a0, a1 = float(arr[0]), float(arr[1])
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got [{a0}, {a1}]")
        return a0, a1

    def _observation(self) -> np.ndarray:
        k = self._k
        state = self.plant.state
        n = len(self._ref_velocity)
        ref_v = self._ref_velocity
        ref_x, ref_vel = self._reference(k)
        ref_acc = self._ref_acceleration[k] if k < n else 0.0
        measured_x, measured_v = self._measured
        s = self._inv_scales
        values = [
            measured_x * s[0], measured_v * s[1], state[pl.X_PP] * s[2], state[pl.X_PR] * s[3],
            state[pl.X_W] * s[4], ref_x * s[5], ref_vel * s[6], ref_acc * s[7],
        ]
        values += [(ref_v[k + ahead] if k + ahead < n else 0.0) * s[8] for ahead in obs_layout.PREVIEW_STEPS]
        values += [(ref_vel - measured_v) * s[12], (ref_x - measured_x) * s[13],
                   self._previous_action[0], self._previous_action[1]]
        return np.array(values, dtype=np.float32)

    def _record(self) -> None:
        state = self.plant.state
        ref_x, ref_v = self._reference(self._k)
        self._history.append((self._k * pl.CONTROL_PERIOD_S, state[pl.X_POS], ref_x, state[pl.X_VEL], ref_v,
                              state[pl.X_PP], state[pl.X_PR], state[pl.X_W], state[pl.X_SPP]))

