"""The arrays of N SvDP envs, their reset (Python, per env, once an episode) and the kernel call.

The state of env ``i`` is row ``i`` of every array; the column layouts are
:mod:`svdp_gym.vector.kernel`'s. A reset does what ``SvdpEnv.reset`` does, with the same
objects where it can (``references.draw``, ``parameters.randomize``, ``compile_model``,
``rest_state``, ``PositionSensor``) and the env's own generator, and leaves the result in
the rows of that env; the generator's state then lives in the ``rng`` rows, which the step
kernel advances (:mod:`svdp_gym.vector.random`).

References live in one table of three rows (position, velocity, acceleration), each env's
samples from its offset on, padded past the end as the single env pads them: envs of a fixed
trajectory share the samples at offset 0, a random reference takes a slot of the env's own,
reused while the next draw fits, so memory follows the references' real lengths.
"""
from __future__ import annotations

from typing import Any

import numba
import numpy as np
from gymnasium.utils import seeding

from svdp_gym.constants import CONTROL_PERIOD_S, DIRECTION_SIGNS, END_STOP_TOLERANCE_M
from svdp_gym.env import REFERENCE_FAMILIES
from svdp_gym.plant.integrator import N_ENERGY, Workspace
from svdp_gym.plant.model import N_INPUTS, N_STATES, compile_model
from svdp_gym.plant.parameters import RandomizationRanges, SvdpParameters
from svdp_gym.plant.parameters import randomize as randomize_params
from svdp_gym.plant.simulation import rest_state
from svdp_gym.task import observation as obs_layout
from svdp_gym.task.references import draw as draw_reference
from svdp_gym.task.reward import EpisodeMetrics, RewardConfig
from svdp_gym.task.sensors import PositionSensor, SensorConfig
from svdp_gym.task.trajectory import Trajectory
from svdp_gym.vector import kernel as kn
from svdp_gym.vector.random import STATE_WORDS, load, store

_PAD = max(obs_layout.PREVIEW_STEPS) + 1
"""Samples past a reference's end that the step and the preview read (the single env's padding)."""


def _reward_vector(config: RewardConfig) -> np.ndarray:
    values = np.empty(kn.N_REWARD_CONFIG)
    values[kn.R_VELOCITY_SCALE] = config.velocity_error_scale_m_s
    values[kn.R_LIMIT_BAR] = config.pressure_limit_bar
    values[kn.R_PRESSURE_WEIGHT] = config.pressure_weight_per_bar
    values[kn.R_TRACKING_WEIGHT] = config.tracking_weight
    values[kn.R_POSITION_WEIGHT] = config.position_weight
    values[kn.R_POSITION_SCALE] = config.position_error_scale_m
    values[kn.R_ENERGY_WEIGHT] = config.energy_weight
    values[kn.R_POWER_SCALE] = config.throttled_power_scale_w
    values[kn.R_RATE_WEIGHT] = config.action_rate_weight
    values[kn.R_RATE_SCALE] = config.action_rate_scale_per_s
    return values


def _sensor_vector(sensor: PositionSensor) -> np.ndarray:
    """The sensor's constants, taken from the objects the single env steps with."""
    config = sensor.config
    values = np.zeros(kn.N_SENSOR_CONFIG)
    values[kn.SENSOR_STD] = config.position_noise_std_m
    c1, c2, ts = sensor.sa2.__getstate__()[:3]
    values[kn.SENSOR_C1], values[kn.SENSOR_C2], values[kn.SENSOR_TS] = c1, c2, ts
    values[kn.SENSOR_USE_SA2] = float(config.velocity_source == "sa2")
    if sensor.filter is not None:
        b0, b1, b2, a1, a2 = sensor.filter.__getstate__()[:5]
        values[kn.SENSOR_FILTERED] = 1.0
        values[[kn.SENSOR_B0, kn.SENSOR_B1, kn.SENSOR_B2, kn.SENSOR_A1, kn.SENSOR_A2]] = (b0, b1, b2, a1, a2)
    values[kn.SENSOR_IDEAL] = float(config.position_noise_std_m == 0.0 and config.velocity_source == "true")
    return values


def reference_info(traj: Trajectory) -> tuple[int, float, float, float, float]:
    """(family index, start, end, peak speed, duration): ``SvdpEnv``'s reference summary."""
    family = traj.description.get("family", "stroke" if traj.direction else "multi_segment")
    return (REFERENCE_FAMILIES.index(family) if family in REFERENCE_FAMILIES else -1, float(traj.position_m[0]),
            float(traj.position_m[-1]), float(np.max(np.abs(traj.velocity_m_s))), float(traj.duration_s))


class Batch:
    """Arrays of ``num_envs`` plants, sensors, references and episode counters (see module doc)."""

    def __init__(self, num_envs: int, direction: str, trajectory: Trajectory, random_reference: bool,
                 base_params: SvdpParameters, randomization: RandomizationRanges | None, sensor_config: SensorConfig,
                 reward_config: RewardConfig, action_repeat: int, substeps: int, conditions: Any = None) -> None:
        n = num_envs
        self.num_envs = n
        self.sign = DIRECTION_SIGNS[direction]
        self.random_reference = random_reference
        self.base_params = base_params
        self.randomization = randomization
        self.conditions = conditions  # a preset (LabConditions) whose choices go on top of every draw
        self.action_repeat = action_repeat
        self.substeps = substeps
        self.sensor = PositionSensor(sensor_config)
        self.sensor_config = _sensor_vector(self.sensor)
        self.reward_config = _reward_vector(reward_config)
        base = compile_model(base_params)
        self.tables = base.arrays
        self.params: list[SvdpParameters] = [base_params] * n
        self.trajectories: list[Trajectory] = [trajectory] * n
        self.generators: list[np.random.Generator | None] = [None] * n
        self.seeds: list[int | None] = [None] * n
        # plant and integrator workspace (svdp_gym.plant.integrator.Workspace, one row per env)
        self.state = np.zeros((n, N_STATES))
        self.energy = np.zeros((n, N_ENERGY))
        self.pv = np.repeat(base.vector[None, :], n, axis=0)
        self._fresh_work = Workspace().arrays
        self.work = tuple(np.repeat(a[None], n, axis=0) for a in self._fresh_work)
        self.u = np.zeros((n, N_INPUTS))
        # episode, sensor, metrics
        self.episode = np.zeros((n, kn.N_EPISODE), dtype=np.int64)
        self.episode_float = np.zeros((n, kn.N_EPISODE_FLOAT))
        self.sensor_state = np.zeros((n, kn.N_SENSOR_STATE))
        self.rng = np.zeros((n, STATE_WORDS), dtype=np.uint64)
        self.metrics = np.zeros((n, kn.N_METRICS))
        self.energy_window = np.zeros((n, 2, N_ENERGY))
        self.reference_summary = np.zeros((n, 5))
        # step outputs
        self.obs = np.zeros((n, obs_layout.SIZE), dtype=np.float32)
        self.rewards = np.zeros(n)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.step_out = np.zeros((n, kn.N_STEP_OUT))
        self.clipped = np.zeros(n, dtype=np.int64)
        self.reasons = np.zeros(n, dtype=np.int8)
        self._shared = len(trajectory) + _PAD  # the shared reference's samples, at offset 0
        self.refs = np.zeros((3, self._shared))
        self._write(0, trajectory)
        self.slot_size = np.zeros(n, dtype=np.int64)  # samples of each env's own slot (random references)
        self._used = self._shared
        self.reference_summary[:] = reference_info(trajectory)
        self._set_episode_length(slice(None), trajectory)

    # ------------------------------------------------------------------ references
    def _write(self, offset: int, traj: Trajectory) -> None:
        n = len(traj)
        stop = offset + n + _PAD
        self.refs[kn.REF_POSITION, offset:offset + n] = traj.position_m
        self.refs[kn.REF_POSITION, offset + n:stop] = traj.position_m[-1]
        self.refs[kn.REF_VELOCITY, offset:offset + n] = traj.velocity_m_s
        self.refs[kn.REF_VELOCITY, offset + n:stop] = 0.0
        self.refs[kn.REF_ACCELERATION, offset:offset + n] = traj.acceleration_m_s2
        self.refs[kn.REF_ACCELERATION, offset + n:stop] = 0.0

    def _place_reference(self, i: int, traj: Trajectory) -> None:
        """Env ``i``'s own reference into its slot, or a new slot at the end of the table where it
        does not fit or would leave more than half the slot idle (compacted into a new table
        when the end has no room)."""
        need = len(traj) + _PAD
        if need > self.slot_size[i] or 2 * need < self.slot_size[i]:  # too small, or mostly idle
            if self._used + need > self.refs.shape[1]:  # no room at the end
                self._compact(i, need)
            self.episode[i, kn.E_REF_OFFSET] = self._used
            self.slot_size[i] = need
            self._used += need
        self._write(int(self.episode[i, kn.E_REF_OFFSET]), traj)

    def _compact(self, moving: int, need: int) -> None:
        """Copy every live slot but ``moving``'s to the front of a new table with half as much again
        free (so the table stays under about twice the live samples, and moves rarely)."""
        live = self._shared + int(self.slot_size.sum() - self.slot_size[moving]) + need
        new = np.zeros((3, live + live // 2))
        new[:, :self._shared] = self.refs[:, :self._shared]
        used = self._shared
        for j in np.flatnonzero(self.slot_size).tolist():
            if j == moving:
                continue
            size = int(self.slot_size[j])
            start = int(self.episode[j, kn.E_REF_OFFSET])
            new[:, used:used + size] = self.refs[:, start:start + size]
            self.episode[j, kn.E_REF_OFFSET] = used
            used += size
        self.slot_size[moving] = 0
        self.episode[moving, kn.E_REF_OFFSET] = 0
        self.refs = new
        self._used = used

    def _set_episode_length(self, rows, traj: Trajectory) -> None:
        self.episode[rows, kn.E_END] = len(traj) if traj.direction == 0 else traj.evaluation_window[1]
        self.episode[rows, kn.E_WINDOW_START] = traj.evaluation_window[0]
        self.episode[rows, kn.E_WINDOW_STOP] = traj.evaluation_window[1]

    # ------------------------------------------------------------------ reset
    def reset_env(self, i: int, seed: int | None) -> dict[str, float]:
        """``SvdpEnv.reset(seed=seed)`` for env ``i``; returns its sensor's first reading."""
        generator = self.generators[i]
        if seed is not None:
            generator, self.seeds[i] = seeding.np_random(seed)
        elif generator is None:
            generator, self.seeds[i] = seeding.np_random()
        else:
            load(self.rng[i], generator)
        self.generators[i] = generator
        if self.random_reference:
            traj = draw_reference(self.sign, generator)
            self.trajectories[i] = traj
            self._place_reference(i, traj)
            self._set_episode_length(i, traj)
            self.reference_summary[i] = reference_info(traj)
        traj = self.trajectories[i]
        params = self.base_params
        if self.randomization is not None:
            params = randomize_params(params, generator, self.randomization)
            if self.conditions is not None:
                params = self.conditions.params(params)
        self.params[i] = params
        model = compile_model(params)
        self.pv[i] = model.vector
        x0 = float(traj.position_m[0])
        self.state[i] = rest_state(x0, model)
        self.energy[i] = 0.0
        for rows, fresh in zip(self.work, self._fresh_work):  # Workspace.reset
            rows[i] = fresh
        ep, epf = self.episode[i], self.episode_float[i]
        ep[kn.E_PERIOD] = 0
        ep[kn.E_CLIPS_TOTAL] = 0
        epf[kn.F_PREV_SERVO] = epf[kn.F_PREV_VALVE] = epf[kn.F_LOSS_ENERGY] = 0.0
        epf[kn.F_SPEED_LIMIT] = params.servo_speed_limit_rad_s
        epf[kn.F_STOP_HIGH] = params.stroke_m - END_STOP_TOLERANCE_M
        self.metrics[i] = 0.0
        self.energy_window[i] = 0.0
        sensor = self.sensor
        sensor.reset(x0)
        measured = sensor.measure(float(self.state[i, 0]), float(self.state[i, 1]), generator)
        sens = self.sensor_state[i]
        sens[kn.SA2_X_HAT], sens[kn.SA2_Z], sens[kn.SA2_VELOCITY] = sensor.sa2.state()
        if sensor.filter is not None:
            sens[kn.FILTER_S1], sens[kn.FILTER_S2] = sensor.filter.__getstate__()[5:]
        sens[kn.MEASURED_X], sens[kn.MEASURED_V] = measured
        store(generator, self.rng[i])
        return measured

    def observe(self, indices: np.ndarray) -> None:
        kn.observe_many(indices, self.state, self.sensor_state, self.episode, self.episode_float, self.refs, self.obs)

    def generator(self, i: int) -> np.random.Generator | None:
        """Env ``i``'s generator with the state the kernel left (None before its first reset)."""
        generator = self.generators[i]
        if generator is not None:
            load(self.rng[i], generator)
        return generator

    # ------------------------------------------------------------------ step
    def step(self, active: np.ndarray, actions: np.ndarray, num_threads: int) -> None:
        """One agent step of the envs in ``active`` (``actions`` validated float64 (N, 2))."""
        args = (active, actions, self.action_repeat, self.substeps, self.state, self.energy, self.pv, self.tables,
                self.work, self.u, self.episode, self.episode_float, self.refs, self.sensor_state, self.sensor_config,
                self.rng, self.reward_config, self.metrics, self.energy_window, self.obs, self.rewards, self.terminated,
                self.truncated, self.step_out, self.clipped, self.reasons)
        if num_threads == 1:
            kn.step_serial(*args)
            return
        previous = numba.get_num_threads()
        numba.set_num_threads(num_threads)
        try:
            kn.step_parallel(*args)
        finally:
            numba.set_num_threads(previous)

    # ------------------------------------------------------------------ metrics
    def episode_metrics(self, i: int) -> dict[str, float]:
        """``EpisodeMetrics.summary()`` of env ``i``'s episode so far (the single env's own summary)."""
        m = self.metrics[i].tolist()
        metrics = EpisodeMetrics(CONTROL_PERIOD_S)
        metrics.samples = int(m[kn.M_SAMPLES])
        metrics.velocity_sq = m[kn.M_VELOCITY_SQ]
        metrics.velocity_max = m[kn.M_VELOCITY_MAX]
        metrics.position_sq = m[kn.M_POSITION_SQ]
        metrics.position_max = m[kn.M_POSITION_MAX]
        metrics.rest_samples = int(m[kn.M_REST_SAMPLES])
        metrics.rest_position_sq = m[kn.M_REST_POSITION_SQ]
        metrics.pressure_sq = m[kn.M_PRESSURE_SQ]
        metrics.limit_samples = int(m[kn.M_LIMIT_SAMPLES])
        metrics.limit_max_bar = m[kn.M_LIMIT_MAX]
        if m[kn.M_ENERGY_START_SET]:
            metrics.energy_start = tuple(self.energy_window[i, 0].tolist())
        if m[kn.M_ENERGY_END_SET]:
            metrics.energy_end = tuple(self.energy_window[i, 1].tolist())
        return metrics.summary()
