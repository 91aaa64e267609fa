"""Gymnasium environment: SvDP velocity tracking at 1 kHz under a 25 bar pressure limit."""
from __future__ import annotations

import math
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from svdp_gym.task import observation as obs_layout
from svdp_gym import plant as pl
from svdp_gym.task.conditions import lab_env_kwargs
from svdp_gym.plain import from_plain
from svdp_gym.constants import CONTROL_PERIOD_S, DIRECTION_SIGNS, END_STOP_TOLERANCE_M, RAD_S_TO_RPM
from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters, check_randomization
from svdp_gym.plant.parameters import randomize as randomize_params
from svdp_gym.task.reward import EpisodeMetrics, RewardConfig, step_reward, termination_penalty
from svdp_gym.task.sensors import PositionSensor, SensorConfig
from svdp_gym.task.references import draw as draw_reference
from svdp_gym.task.trajectories import Trajectory, make_trajectory

_OBS_BOUND = 100.0
RANDOM_TRAJECTORY = "random"
"""``trajectory="random"``: a new reference drawn at every reset (``svdp_gym.task.references``)."""
_float = np.float64  # info values: numbers that are also numpy scalars (TorchRL reads their dtype)
_int = np.int64
REWARD_TERM_KEYS = ("reward_tracking", "reward_position", "reward_energy", "reward_action_rate", "reward_pressure")
"""Info keys of the weighted reward terms (``svdp_gym.task.reward``); they add up to the reward."""
_NEUTRAL_STEP_INFO = {"cost": _float(0.0), "cost_max": _float(0.0), **{key: _float(0.0) for key in REWARD_TERM_KEYS},
                      "throttled_power_w": _float(0.0), "action_clipped": _int(0), "clipped_actions_total": _int(0)}
"""Per-step info keys with their neutral values, also in the reset info, so that vector-env
infos (autoreset steps included) always hold every key."""
REFERENCE_FAMILIES = ("stroke", "multi_segment", "sinusoid")
"""``info["reference_family"]`` indexes this tuple (-1: a user trajectory of another family)."""
CONDITIONS = {"lab": lab_env_kwargs}
"""Presets of ``conditions=``: name -> function giving the env kwargs they set (``svdp_gym.task.conditions``)."""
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
    | 0   | servo speed reference          | action * servo limit (3000 rpm nominal)    |
    | 1   | piston-side valve spool command | (action + 1) / 2, i.e. -1 closed, +1 open |

    NaN, infinite or wrongly shaped actions raise ``ValueError`` and the env does not advance.

    ## Observation Space

    ``Box(-100, 100, (16,), float32)``: each entry is a physical signal over a fixed scale
    (``svdp_gym.task.observation``); the bounds lie beyond anything the relief valves and end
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

    Per 1 ms period, with e the true velocity error, e_x the position error, p_min the lowest
    chamber pressure, P the power throttled in the valves and |da/dt| the action rate, five
    terms (``svdp_gym.task.reward``): tracking ``w_v (1 - min((e / e_scale)^2, 1))``, position
    ``w_x (1 - min((e_x / 10 mm)^2, 1))``, energy ``w_E (1 - min(P / 100 W, 1))``, action
    rate ``w_u (1 - min((|da/dt| / 100 /s)^2, 1))`` and pressure
    ``-min(w * max(p_min - 25 bar, 0), 1)``, with ``e_scale = 0.1 m/s``, ``w = 0.05 / bar``
    and weights ``(w_v, w_x, w_E, w_u) = (0.6, 0.2, 0.1, 0.1)`` by default (they sum to 1), so
    every reward lies in [-1, 1] and is non-negative while the limit holds. The tracking
    terms of an N-period episode sum to ``w_v N (1 - rms(e)^2 / e_scale^2)`` while
    |e| <= e_scale: the return falls strictly with the rms velocity error. Each weighted term
    is in ``info`` and they add up to the reward. With ``action_repeat = k`` the reward is
    the mean over the k periods. A terminated episode adds ``-1`` per remaining agent step,
    so ending early never pays. ``info["cost"]`` is ``max(p_min - 25 bar, 0)`` in bar, for
    constrained-RL libraries; with ``action_repeat = k`` it is the mean over the k periods,
    like the reward, so episode cost sums compare across k (sum * k * 1 ms = bar s above the
    limit), and ``info["cost_max"]`` is the largest of the k.

    ## Starting State

    The piston rests at the trajectory's first position, the low chamber at the 2.5 bar
    anti-cavitation floor and the other chamber holding the gravity load, servo at rest,
    valves closed. With ``randomize=True`` the plant parameters are redrawn at every reset
    from ``self.np_random`` (``svdp_gym.plant.parameters.RandomizationRanges``).

    ## Episode End

    - ``terminated``: the piston reaches an end stop (0 or 863 mm, within 0.1 mm), or the
      plant state stops being finite (the observation then repeats the last finite state);
      ``info["termination_reason"]`` is ``"end_stop"`` or ``"non_finite_state"``.
    - ``truncated``: the reference trajectory has ended. Positive / negative ids run the
      trajectory up to the end of their direction's evaluation window (rest, stroke, dwell);
      the full id runs both strokes.
    - At the end of every episode ``info["episode_metrics"]`` reports, over the direction's
      evaluation window: rms / max velocity error (mm/s), rms / max position error (mm), rms
      piston-pressure error to 25 bar, time above and maximum excess of the limit, pump
      hydraulic energy and every other term of the energy ledger (J; ``integrator.ENERGY_NAMES``).

    ## Info

    Every step (values are ``numpy.float64`` / ``numpy.int64``: Python numbers that are also
    numpy scalars, as TorchRL's info reader needs; SI units unless the key says otherwise):
    the true state after the step (``piston_position_m``, ``piston_velocity_m_s``,
    ``p_piston_bar``, ``p_rod_bar``, ``servo_speed_rpm``, ``valve_spool``), the reference
    (``reference_position_m``, ``reference_velocity_m_s``), ``cost`` and ``cost_max``, the
    weighted reward terms ``reward_tracking``, ``reward_position``, ``reward_energy``,
    ``reward_action_rate`` and ``reward_pressure`` (without the termination penalty),
    ``throttled_power_w`` (valve + relief, mean over the step), ``action_clipped`` (entries clipped this step) and ``clipped_actions_total``.
    ``reset`` returns the state and reference keys, every other per-step key at its neutral
    value (0), so vector-env infos always hold them. Reset and step infos also carry
    ``remaining_periods`` and a summary of the episode's reference, the same all episode:
    ``reference_family`` (index into ``REFERENCE_FAMILIES``; the thesis strokes count as
    "stroke", the full thesis trajectory as "multi_segment"), ``reference_start_m``,
    ``reference_end_m``, ``reference_peak_speed_m_s`` and ``reference_duration_s``; the full
    description of a drawn reference (plain values) is ``env.unwrapped.trajectory.description``.
    Reset and step infos hold the same keys, all numpy scalars, as TorchRL's batched envs need.
    The episode's parameters (randomised or not) are ``env.unwrapped.params``, its servo
    limit ``env.unwrapped.servo_speed_limit_rad_s``. With sensor noise the position sensor
    and its SA2 estimator run every 1 ms period, also when ``action_repeat > 1``.

    ## Rendering

    ``render_mode="rgb_array"``: ``render()`` returns a 480x640x3 uint8 plot of the episode
    so far (position, velocity and their references, chamber pressures with the limit line,
    servo speed and valve spool), the same shape for every frame. The env keeps one
    ``svdp_gym.task.rendering.TraceRenderer`` that draws only the rows added since the last
    frame (about 0.5 ms a frame, ``python benchmarks/render_speed.py``). One row per agent
    step: with ``action_repeat = k`` the traces are sampled every k ms.
    ``metadata["render_fps"]`` is ``1000 / action_repeat`` on each instance, so
    ``gymnasium.wrappers.RecordVideo`` (one frame per step) writes real-time video. At
    ``action_repeat = 1`` that is 1000 frames per simulated second, all held in memory until
    the episode ends: record with ``action_repeat`` 20-50, or pass ``fps=`` to RecordVideo
    for slow motion.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import svdp_gym
    >>> env = gym.make("svdp_gym/SvDP-Negative-v0")
    >>> observation, info = env.reset(seed=0)
    >>> observation.shape
    (16,)
    >>> observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> bool(info["p_piston_bar"] > 0)
    True

    ```

    - ``direction``: "positive", "negative" or "full" (set by the id).
    - ``trajectory``: "quintic" (default), "ramp", "random" (a new reference drawn from
      ``self.np_random`` at every reset, ``svdp_gym.task.references``), a ``Trajectory`` (on the
      1 ms period), a dict of arrays (``time_s``, ``position_m``, optional ``velocity_m_s``,
      ``acceleration_m_s2``; or ``dt_s``, the spacing of the samples, instead of ``time_s``),
      resampled onto 1 ms, or ``(fn, duration_s)`` with ``fn(t) -> (position, velocity, acceleration)``.
    - ``start``: "100mm" or "650mm" (full trajectory; directional ids accept only their own).
    - ``sensor_noise``: False (ideal sensors), True (position noise calibrated so the SA2
      differentiator gives about 5.8 mm/s rms velocity error, section 8.2), or a ``SensorConfig``.
    - ``randomize``: False, True (default ranges) or a ``RandomizationRanges``.
    - ``action_repeat``: control periods (1 ms) per agent step, default 1.
    - ``params``: base ``SvdpParameters``; ``reward``: a ``RewardConfig``.
    - ``conditions``: None or "lab", the chapter 8 test rig (loaded servo 80 Hz / zeta 0.65,
      noisy position, SA2 with the rig's 500 rad/s low-pass; ``svdp_gym.task.conditions``,
      docs/lab.md); an explicit ``params`` or ``sensor_noise`` replaces the preset's entry.
    - Every configuration object may also be given as a plain dict of its fields (YAML,
      RLlib ``env_config``); unknown keys raise ``ValueError`` naming the accepted ones, and
      ``svdp_gym.plain.asdict(config)`` gives the dict back.
    - ``substeps``: the integrator's first try of sub-steps per 1 ms (default
      ``plant.DEFAULT_SUBSTEPS`` = 1; its error control splits further where it must).

    ## Version History

    - v0: initial release.
    """

    # Class value for action_repeat = 1; __init__ sets each instance's real-time rate.
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / CONTROL_PERIOD_S}

    def __init__(self, direction: str = "positive", trajectory: Any = "quintic", start: str | None = None,
                 sensor_noise: bool | SensorConfig | None = None, randomize: bool | RandomizationRanges = False,
                 action_repeat: int = 1, params: SvdpParameters | None = None,
                 reward: RewardConfig | None = None, substeps: int = pl.DEFAULT_SUBSTEPS, render_mode: str | None = None,
                 conditions: str | None = None) -> None:
        if conditions is not None:
            if conditions not in CONDITIONS:
                raise ValueError(f"conditions must be None or one of {sorted(CONDITIONS)}, got {conditions!r}")
            preset = CONDITIONS[conditions]()
            params = preset["params"] if params is None else params
            sensor_noise = preset["sensor_noise"] if sensor_noise is None else sensor_noise
        if sensor_noise is None:
            sensor_noise = False
        if direction not in DIRECTION_SIGNS:
            raise ValueError(f"direction must be one of {sorted(DIRECTION_SIGNS)}, got {direction!r}")
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, (int, np.integer)) or not 1 <= action_repeat <= 1000:
            raise ValueError(f"action_repeat must be an integer in [1, 1000], got {action_repeat!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        base_params = SvdpParameters() if params is None else from_plain(SvdpParameters, params, "params")
        reward_config = RewardConfig() if reward is None else from_plain(RewardConfig, reward, "reward")
        if isinstance(sensor_noise, (bool, np.bool_)):
            sensor_config = SensorConfig() if sensor_noise else SensorConfig.ideal()
        else:
            sensor_config = from_plain(SensorConfig, sensor_noise, "sensor_noise")
        if isinstance(randomize, (bool, np.bool_)):
            randomization = RandomizationRanges() if randomize else None
        else:
            randomization = from_plain(RandomizationRanges, randomize, "randomize")
        if randomization is not None:
            check_randomization(base_params, randomization)
        self.direction = direction
        self.random_reference = isinstance(trajectory, str) and trajectory == RANDOM_TRAJECTORY
        if self.random_reference:
            if start is not None:
                raise ValueError(f"start must be None with trajectory={RANDOM_TRAJECTORY!r} (the draw picks it), got {start!r}")
            # Until the first reset draws one, the thesis trajectory of the direction stands in.
            trajectory = "quintic"
        self.sensor_config = sensor_config
        self.randomization: RandomizationRanges | None = randomization
        self.action_repeat = int(action_repeat)
        # RecordVideo takes one frame per step: one step is action_repeat control periods.
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / (CONTROL_PERIOD_S * self.action_repeat)}
        self.base_params = base_params
        self.reward_config = reward_config
        self.render_mode = render_mode

        self.plant = pl.SvdpPlant(self.base_params, substeps=substeps)
        self.sensor = PositionSensor(self.sensor_config)
        # Ideal sensors (no noise, true velocity) have no state: the step skips them.
        self._ideal_sensor = (self.sensor_config.position_noise_std_m == 0.0
                              and self.sensor_config.velocity_source == "true")
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(obs_layout.SIZE,), dtype=np.float32)

        self._set_trajectory(make_trajectory(trajectory, DIRECTION_SIGNS[direction], start, stroke_m=base_params.stroke_m))
        self._inv_scales = tuple((1.0 / obs_layout.SCALES).tolist())
        self._speed_limit = self.base_params.servo_speed_limit_rad_s
        self._stop_low = END_STOP_TOLERANCE_M
        self._stop_high = self.base_params.stroke_m - END_STOP_TOLERANCE_M
        self._k = 0
        self._previous_action = (0.0, 0.0)
        self._loss_energy = 0.0
        self._measured = (0.0, 0.0)
        self._metrics = EpisodeMetrics(CONTROL_PERIOD_S)
        self._clip_count = 0
        self._history: list[tuple[float, ...]] = []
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
        self._loss_energy = 0.0
        self._clip_count = 0
        self._metrics = EpisodeMetrics(CONTROL_PERIOD_S)
        self._history = []
        self._done = False
        s = self.plant.state.tolist()
        self._measured = self.sensor.measure(s[0], s[1], self.np_random)
        if self.render_mode == "rgb_array":
            self._record(s, 0)
        info = self._state_info(s, 0)
        info.update(_NEUTRAL_STEP_INFO)
        info["remaining_periods"] = _int(self._episode_periods)
        info.update(self._reference_info)
        return self._observation(s, 0), info

    def step(self, action):
        if self._done:
            raise RuntimeError("step() called after the episode ended: call reset() first")
        a0, a1 = self._validate_action(action)
        c0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
        c1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
        clipped = (c0 != a0) + (c1 != a1)
        self._clip_count += clipped
        servo_ref = c0 * self._speed_limit
        spool = 0.5 * (c1 + 1.0)

        plant = self.plant
        state = plant.state
        advance = plant.advance_period
        ref_x = self._ref_position
        ref_v = self._ref_velocity
        config = self.reward_config
        window_start, window_stop = self._window
        window_last = window_stop - 1
        stop_low = self._stop_low
        stop_high = self._stop_high
        end = self._episode_periods
        metrics = self._metrics
        ideal_sensor = self._ideal_sensor
        rng = None if ideal_sensor else self.np_random
        measure = self.sensor.measure
        k = self._k
        last = state.tolist()  # the last finite state, restored if a period diverges
        energy = plant.energy_j
        energy_backup = energy.tolist()
        dt = CONTROL_PERIOD_S
        # |da/dt| of this agent step, the same for each of its periods (comparable across action_repeat)
        a_prev0, a_prev1 = self._previous_action
        change = max(abs(c0 - a_prev0), abs(c1 - a_prev1))
        action_rate = change / (self.action_repeat * dt)
        loss_energy = self._loss_energy
        sums = [0.0, 0.0, 0.0, 0.0, 0.0]
        cost_sum = cost_max = power_sum = 0.0
        terminated = False
        reason = None
        periods = 0
        for _ in range(self.action_repeat):
            if not advance(servo_ref, spool, 0.0):
                self._restore(last, energy_backup)
                terminated, reason = True, "non_finite_state"
                break
            s = state.tolist()
            last = s
            periods += 1
            k += 1
            position = s[0]
            p_p = s[2]
            p_r = s[3]
            velocity_error = ref_v[k] - s[1]
            position_error = ref_x[k] - position
            loss_now = float(energy[1] + energy[2])  # valve + relief throttled energy since reset
            throttled_power = (loss_now - loss_energy) / dt
            loss_energy = loss_now
            power_sum += throttled_power
            tracking, position_term, energy_term, rate_term, pressure_term, cost = step_reward(
                velocity_error, p_p if p_p < p_r else p_r, config, position_error, throttled_power, action_rate)
            sums[0] += tracking
            sums[1] += position_term
            sums[2] += energy_term
            sums[3] += rate_term
            sums[4] += pressure_term
            cost_sum += cost
            if cost > cost_max:
                cost_max = cost
            if not ideal_sensor:
                self._measured = measure(position, s[1], rng)  # SA2 runs every 1 ms period
            if window_start <= k < window_stop:
                if k == window_start:
                    metrics.energy_start = tuple(plant.energy_j.tolist())
                metrics.add(velocity_error, position_error, p_p, cost)
                if k == window_last:
                    metrics.energy_end = tuple(plant.energy_j.tolist())
            if position <= stop_low or position >= stop_high:
                terminated, reason = True, "end_stop"
                break
            if k >= end:
                break
        self._k = k
        if ideal_sensor:
            self._measured = (last[0], last[1])
        self._previous_action = (c0, c1)
        self._loss_energy = float(loss_energy)
        n = periods if periods > 0 else 1
        terms = [x / n for x in sums]
        reward = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
        truncated = not terminated and k >= end
        info = self._state_info(last, k)
        info["cost"] = _float(cost_sum / n)
        info["cost_max"] = _float(cost_max)
        for key, value in zip(REWARD_TERM_KEYS, terms):
            info[key] = _float(value)
        info["throttled_power_w"] = _float(power_sum / n)
        info["action_clipped"] = _int(clipped)
        info["clipped_actions_total"] = _int(self._clip_count)
        info["remaining_periods"] = _int(end - k if end > k else 0)
        info.update(self._reference_info)
        if terminated:
            remaining = end - k if end > k else 0
            reward += termination_penalty(-(-remaining // self.action_repeat))  # ceil: agent steps left
            info["termination_reason"] = reason
            if window_start <= k < window_stop:
                metrics.energy_end = tuple(plant.energy_j.tolist())
        if terminated or truncated:
            self._done = True
            info["episode_metrics"] = metrics.summary()
        if self.render_mode == "rgb_array":
            self._record(last, k)
        return self._observation(last, k), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from svdp_gym.task.rendering import TraceRenderer, plot_ranges
        limit = self.reward_config.pressure_limit_bar
        renderer = getattr(self, "_renderer", None)  # made on the first frame, kept: it draws only new rows
        if renderer is None or renderer.pressure_limit_bar != limit:
            renderer = self._renderer = TraceRenderer(limit)
        ranges = plot_ranges(self._episode_periods * CONTROL_PERIOD_S, self.trajectory.velocity_m_s, limit,
                             self.plant.params.stroke_m, self._speed_limit)
        return renderer.render(self._history, ranges)

    # ------------------------------------------------------------------ helpers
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
            "servo_speed_rpm": _float(s[pl.X_W] * RAD_S_TO_RPM),
            "valve_spool": _float(s[pl.X_SPP]),
        }

    def _restore(self, state: list[float], energy: list[float]) -> None:
        self.plant.state[:] = state
        if not np.all(np.isfinite(self.plant.energy_j)):
            self.plant.energy_j[:] = energy

    @staticmethod
    def _validate_action(action) -> tuple[float, float]:
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind in "fiu":
            a0, a1 = action.tolist()
        else:
            if isinstance(action, (str, bytes, dict)):
                raise ValueError(f"action must be an array of shape (2,), got {type(action).__name__}")
            raw = np.asarray(action, dtype=object if not isinstance(action, np.ndarray) else None)
            if raw.shape != (2,):
                raise ValueError(f"action must have shape (2,), got {raw.shape}")
            if raw.dtype.kind == "b" or any(isinstance(a, (bool, np.bool_)) for a in raw.tolist()):
                raise ValueError(f"action must hold real numbers in [-1, 1], not booleans, got {action!r}")
            if raw.dtype.kind not in "fiuO" or any(
                    not isinstance(a, (int, float, np.integer, np.floating)) for a in raw.tolist()):
                raise ValueError(f"action must hold real numbers in [-1, 1], got {action!r}")
            try:
                arr = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action must be an array of shape (2,) of real numbers, got {action!r}") from exc
            a0, a1 = arr.tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got [{a0}, {a1}]")
        return a0, a1

    def _observation(self, s: list[float], k: int) -> np.ndarray:
        i = self._inv_scales
        ref_v = self._ref_velocity
        ref_x = self._ref_position[k]
        ref_vel = ref_v[k]
        measured_x, measured_v = self._measured
        p1, p2, p3, p4 = obs_layout.PREVIEW_STEPS
        a0, a1 = self._previous_action
        return np.array((
            measured_x * i[0], measured_v * i[1], s[pl.X_PP] * i[2], s[pl.X_PR] * i[3], s[pl.X_W] * i[4],
            ref_x * i[5], ref_vel * i[6], self._ref_acceleration[k] * i[7],
            ref_v[k + p1] * i[8], ref_v[k + p2] * i[9], ref_v[k + p3] * i[10], ref_v[k + p4] * i[11],
            (ref_vel - measured_v) * i[12], (ref_x - measured_x) * i[13], a0, a1,
        ), dtype=np.float32)

    def _record(self, s: list[float], k: int) -> None:
        self._history.append((k * CONTROL_PERIOD_S, s[pl.X_POS], self._ref_position[k], s[pl.X_VEL],
                              self._ref_velocity[k], s[pl.X_PP], s[pl.X_PR], s[pl.X_W], s[pl.X_SPP]))
