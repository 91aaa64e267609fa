"""The batched env's numba kernels: one agent step of N envs in one call.

Each env's step is the single env's (``svdp_gym.env.SvdpEnv.step``) term for term and in the
same order of floating-point operations, so that the two give bit-identical episodes: the
integrator (``svdp_gym.plant.integrator.advance`` on that env's row of every array), the
reward terms and cost of ``svdp_gym.task.reward.step_reward``, the episode metrics of
``EpisodeMetrics.add``, the sensor of ``svdp_gym.task.sensors.PositionSensor.measure`` (noise,
SA2 of eq. 8.5, the optional low-pass) with the env's own PCG64 stream, the end stops and the
observation layout of ``svdp_gym.task.observation``. tests/test_vector.py holds them equal.

Column layouts of the per-env arrays are the index constants below; :mod:`svdp_gym.vector.batch`
allocates them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from svdp_gym.constants import CONTROL_PERIOD_S, END_STOP_TOLERANCE_M, PRESSURE_LIMIT_BAR, RAD_S_TO_RPM
from svdp_gym.plant.integrator import advance
from svdp_gym.plant.model import N_STATES, X_POS, X_PP, X_PR, X_SPP, X_VEL, X_W
from svdp_gym.task.observation import PREVIEW_STEPS, SCALES
from svdp_gym.task.reward import BAR
from svdp_gym.vector.random import standard_normal

# sensor: per-env state columns
SA2_X_HAT, SA2_Z, SA2_VELOCITY, FILTER_S1, FILTER_S2, MEASURED_X, MEASURED_V = range(7)
N_SENSOR_STATE = 7
# sensor: shared configuration entries
(SENSOR_STD, SENSOR_C1, SENSOR_C2, SENSOR_TS, SENSOR_USE_SA2, SENSOR_FILTERED, SENSOR_B0, SENSOR_B1, SENSOR_B2,
 SENSOR_A1, SENSOR_A2, SENSOR_IDEAL) = range(12)
N_SENSOR_CONFIG = 12
# reward: shared configuration entries (RewardConfig fields)
(R_VELOCITY_SCALE, R_LIMIT_BAR, R_PRESSURE_WEIGHT, R_TRACKING_WEIGHT, R_POSITION_WEIGHT, R_POSITION_SCALE,
 R_ENERGY_WEIGHT, R_POWER_SCALE, R_RATE_WEIGHT, R_RATE_SCALE) = range(10)
N_REWARD_CONFIG = 10
# metrics: per-env running sums (EpisodeMetrics' fields)
(M_SAMPLES, M_VELOCITY_SQ, M_VELOCITY_MAX, M_POSITION_SQ, M_POSITION_MAX, M_PRESSURE_SQ, M_LIMIT_SAMPLES,
 M_LIMIT_MAX, M_ENERGY_START_SET, M_ENERGY_END_SET, M_REST_SAMPLES, M_REST_POSITION_SQ) = range(12)
N_METRICS = 12
# episode: per-env integer columns
E_PERIOD, E_END, E_WINDOW_START, E_WINDOW_STOP, E_REF_OFFSET, E_CLIPS_TOTAL = range(6)
N_EPISODE = 6
# episode: per-env float columns
F_PREV_SERVO, F_PREV_VALVE, F_LOSS_ENERGY, F_SPEED_LIMIT, F_STOP_HIGH = range(5)
N_EPISODE_FLOAT = 5
# step outputs: per-env float columns (the per-step info values)
O_COST, O_COST_MAX, O_TRACKING, O_POSITION, O_ENERGY, O_RATE, O_PRESSURE, O_POWER = range(8)
N_STEP_OUT = 8
# references: rows of the reference table (columns: the samples of every env's reference, from its offset)
REF_POSITION, REF_VELOCITY, REF_ACCELERATION = range(3)
# termination reasons
REASON_NONE, REASON_END_STOP, REASON_NON_FINITE = range(3)

_INV_SCALES = 1.0 / SCALES  # the single env's factors, 1 / scale in float64
_P1, _P2, _P3, _P4 = PREVIEW_STEPS
_DT = CONTROL_PERIOD_S
_STOP_LOW = END_STOP_TOLERANCE_M
_PRESSURE_REFERENCE_PA = PRESSURE_LIMIT_BAR * BAR


@njit(cache=True)
def observe(i, state, sensor, episode, episode_float, refs, obs):
    """Env ``i``'s observation into ``obs[i]`` (``SvdpEnv._observation``)."""
    inv = _INV_SCALES
    k = episode[i, E_PERIOD]
    j = episode[i, E_REF_OFFSET] + k
    s = state[i]
    ref_x = refs[REF_POSITION, j]
    ref_vel = refs[REF_VELOCITY, j]
    measured_x = sensor[i, MEASURED_X]
    measured_v = sensor[i, MEASURED_V]
    out = obs[i]
    out[0] = measured_x * inv[0]
    out[1] = measured_v * inv[1]
    out[2] = s[X_PP] * inv[2]
    out[3] = s[X_PR] * inv[3]
    out[4] = s[X_W] * inv[4]
    out[5] = ref_x * inv[5]
    out[6] = ref_vel * inv[6]
    out[7] = refs[REF_ACCELERATION, j] * inv[7]
    out[8] = refs[REF_VELOCITY, j + _P1] * inv[8]
    out[9] = refs[REF_VELOCITY, j + _P2] * inv[9]
    out[10] = refs[REF_VELOCITY, j + _P3] * inv[10]
    out[11] = refs[REF_VELOCITY, j + _P4] * inv[11]
    out[12] = (ref_vel - measured_v) * inv[12]
    out[13] = (ref_x - measured_x) * inv[13]
    out[14] = episode_float[i, F_PREV_SERVO]
    out[15] = episode_float[i, F_PREV_VALVE]


@njit(cache=True)
def _measure(i, position, velocity, sensor, sensor_config, rng):
    """``PositionSensor.measure`` for env ``i``: noise, SA2 (eq. 8.5), low-pass."""
    std = sensor_config[SENSOR_STD]
    x = position + std * standard_normal(rng[i]) if std > 0.0 else position
    sensor[i, MEASURED_X] = x
    if sensor_config[SENSOR_USE_SA2] == 0.0:
        sensor[i, MEASURED_V] = velocity
        return
    ts = sensor_config[SENSOR_TS]
    z = sensor[i, SA2_Z]
    e = sensor[i, SA2_X_HAT] - x
    if e > 0.0:
        xdot = z - sensor_config[SENSOR_C1] * math.sqrt(e)
        sensor[i, SA2_Z] = z - sensor_config[SENSOR_C2] * ts
    elif e < 0.0:
        xdot = z + sensor_config[SENSOR_C1] * math.sqrt(-e)
        sensor[i, SA2_Z] = z + sensor_config[SENSOR_C2] * ts
    else:
        xdot = z
    sensor[i, SA2_X_HAT] += xdot * ts
    sensor[i, SA2_VELOCITY] = xdot
    if sensor_config[SENSOR_FILTERED] == 0.0:
        sensor[i, MEASURED_V] = xdot
        return
    y = sensor_config[SENSOR_B0] * xdot + sensor[i, FILTER_S1]
    sensor[i, FILTER_S1] = sensor_config[SENSOR_B1] * xdot - sensor_config[SENSOR_A1] * y + sensor[i, FILTER_S2]
    sensor[i, FILTER_S2] = sensor_config[SENSOR_B2] * xdot - sensor_config[SENSOR_A2] * y
    sensor[i, MEASURED_V] = y


@njit(cache=True)
def _squared_term(weight, value, scale):
    ratio = value / scale
    return weight * (1.0 - min(ratio * ratio, 1.0))


@njit(cache=True)
def agent_step(i, actions, action_repeat, substeps, state, energy, pv, tabs, work, u, episode,
               episode_float, refs, sensor, sensor_config, rng, reward_config, metrics, energy_window, obs, rewards,
               terminated, truncated, step_out, clipped, reasons):
    """One agent step (``action_repeat`` periods) of env ``i``; ``SvdpEnv.step`` after validation."""
    a0 = actions[i, 0]
    a1 = actions[i, 1]
    c0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
    c1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
    n_clipped = (1 if c0 != a0 else 0) + (1 if c1 != a1 else 0)
    episode[i, E_CLIPS_TOTAL] += n_clipped
    x = state[i]
    e_j = energy[i]
    u_i = u[i]
    u_i[0] = c0 * episode_float[i, F_SPEED_LIMIT]
    u_i[1] = 0.5 * (c1 + 1.0)
    u_i[2] = 0.0
    jac, lu, piv, control, x_cache, alg_cache, f_cache, counters = work  # Workspace.arrays, a row per env
    work_i = (jac[i], lu[i], piv[i], control[i], x_cache[i], alg_cache[i], f_cache[i], counters[i])
    pv_i = pv[i]
    offset = episode[i, E_REF_OFFSET]
    window_start = episode[i, E_WINDOW_START]
    window_stop = episode[i, E_WINDOW_STOP]
    window_last = window_stop - 1
    stop_high = episode_float[i, F_STOP_HIGH]
    end = episode[i, E_END]
    ideal_sensor = sensor_config[SENSOR_IDEAL] != 0.0
    k = episode[i, E_PERIOD]
    last = x.copy()
    energy_backup = e_j.copy()
    change = max(abs(c0 - episode_float[i, F_PREV_SERVO]), abs(c1 - episode_float[i, F_PREV_VALVE]))
    action_rate = change / (action_repeat * _DT)
    loss_energy = episode_float[i, F_LOSS_ENERGY]
    sum_tracking = sum_position = sum_energy = sum_rate = sum_pressure = 0.0
    cost_sum = cost_max = power_sum = 0.0
    is_terminated = False
    reason = REASON_NONE
    periods = 0
    m = metrics[i]
    cfg = reward_config
    for _ in range(action_repeat):
        if not advance(x, u_i, pv_i, tabs, _DT, substeps, e_j, work_i):
            for q in range(N_STATES):
                x[q] = last[q]
            if not np.all(np.isfinite(e_j)):
                for q in range(e_j.shape[0]):
                    e_j[q] = energy_backup[q]
            is_terminated = True
            reason = REASON_NON_FINITE
            break
        for q in range(N_STATES):
            last[q] = x[q]
        periods += 1
        k += 1
        position = x[X_POS]
        p_p = x[X_PP]
        p_r = x[X_PR]
        velocity_error = refs[REF_VELOCITY, offset + k] - x[X_VEL]
        position_error = refs[REF_POSITION, offset + k] - position
        loss_now = e_j[1] + e_j[2]  # valve + relief throttled energy since reset
        throttled_power = (loss_now - loss_energy) / _DT
        loss_energy = loss_now
        power_sum += throttled_power
        tracking = _squared_term(cfg[R_TRACKING_WEIGHT], velocity_error, cfg[R_VELOCITY_SCALE])
        position_term = _squared_term(cfg[R_POSITION_WEIGHT], position_error, cfg[R_POSITION_SCALE])
        loss = throttled_power / cfg[R_POWER_SCALE]
        energy_term = cfg[R_ENERGY_WEIGHT] * (1.0 - min(loss if loss > 0.0 else 0.0, 1.0))
        rate_term = _squared_term(cfg[R_RATE_WEIGHT], action_rate, cfg[R_RATE_SCALE])
        cost = max((p_p if p_p < p_r else p_r) / BAR - cfg[R_LIMIT_BAR], 0.0)
        pressure_term = -min(cfg[R_PRESSURE_WEIGHT] * cost, 1.0)
        sum_tracking += tracking
        sum_position += position_term
        sum_energy += energy_term
        sum_rate += rate_term
        sum_pressure += pressure_term
        cost_sum += cost
        if cost > cost_max:
            cost_max = cost
        if not ideal_sensor:
            _measure(i, position, x[X_VEL], sensor, sensor_config, rng)
        if window_start <= k < window_stop:
            if k == window_start:
                energy_window[i, 0, :] = e_j
                m[M_ENERGY_START_SET] = 1.0
            m[M_SAMPLES] += 1.0
            m[M_VELOCITY_SQ] += velocity_error * velocity_error
            m[M_VELOCITY_MAX] = max(m[M_VELOCITY_MAX], abs(velocity_error))
            position_sq = position_error * position_error
            m[M_POSITION_SQ] += position_sq
            m[M_POSITION_MAX] = max(m[M_POSITION_MAX], abs(position_error))
            if refs[REF_VELOCITY, offset + k] == 0.0 and refs[REF_ACCELERATION, offset + k] == 0.0:  # reward.at_rest
                m[M_REST_SAMPLES] += 1.0
                m[M_REST_POSITION_SQ] += position_sq
            pressure_error = p_p - _PRESSURE_REFERENCE_PA
            m[M_PRESSURE_SQ] += pressure_error * pressure_error
            if cost > 0.0:
                m[M_LIMIT_SAMPLES] += 1.0
                m[M_LIMIT_MAX] = max(m[M_LIMIT_MAX], cost)
            if k == window_last:
                energy_window[i, 1, :] = e_j
                m[M_ENERGY_END_SET] = 1.0
        if position <= _STOP_LOW or position >= stop_high:
            is_terminated = True
            reason = REASON_END_STOP
            break
        if k >= end:
            break
    episode[i, E_PERIOD] = k
    if ideal_sensor:
        sensor[i, MEASURED_X] = last[X_POS]
        sensor[i, MEASURED_V] = last[X_VEL]
    episode_float[i, F_PREV_SERVO] = c0
    episode_float[i, F_PREV_VALVE] = c1
    episode_float[i, F_LOSS_ENERGY] = loss_energy
    n = periods if periods > 0 else 1
    out = step_out[i]
    out[O_TRACKING] = sum_tracking / n
    out[O_POSITION] = sum_position / n
    out[O_ENERGY] = sum_energy / n
    out[O_RATE] = sum_rate / n
    out[O_PRESSURE] = sum_pressure / n
    reward = out[O_TRACKING] + out[O_POSITION] + out[O_ENERGY] + out[O_RATE] + out[O_PRESSURE]
    out[O_COST] = cost_sum / n
    out[O_COST_MAX] = cost_max
    out[O_POWER] = power_sum / n
    clipped[i] = n_clipped
    if is_terminated:
        remaining = end - k if end > k else 0
        agent_steps_left = -(-remaining // action_repeat)  # ceil
        reward += -float(max(agent_steps_left, 0))  # reward.termination_penalty
        if window_start <= k < window_stop:
            energy_window[i, 1, :] = e_j
            m[M_ENERGY_END_SET] = 1.0
    rewards[i] = reward
    terminated[i] = is_terminated
    truncated[i] = (not is_terminated) and k >= end
    reasons[i] = reason
    observe(i, state, sensor, episode, episode_float, refs, obs)


@njit(cache=True)
def step_serial(active, actions, action_repeat, substeps, state, energy, pv, tabs, work, u, episode,
                episode_float, refs, sensor, sensor_config, rng, reward_config, metrics, energy_window, obs, rewards,
                terminated, truncated, step_out, clipped, reasons):
    """:func:`agent_step` for every env with ``active[i]``, on the calling thread."""
    for i in range(active.shape[0]):
        if active[i]:
            agent_step(i, actions, action_repeat, substeps, state, energy, pv, tabs, work, u, episode, episode_float,
                       refs, sensor, sensor_config, rng, reward_config, metrics, energy_window, obs, rewards,
                       terminated, truncated, step_out, clipped, reasons)


@njit(cache=True, parallel=True)
def step_parallel(active, actions, action_repeat, substeps, state, energy, pv, tabs, work, u, episode,
                  episode_float, refs, sensor, sensor_config, rng, reward_config, metrics, energy_window, obs, rewards,
                  terminated, truncated, step_out, clipped, reasons):
    """:func:`step_serial` with the envs spread over numba's threads (each env's arithmetic unchanged)."""
    for i in prange(active.shape[0]):
        if active[i]:
            agent_step(i, actions, action_repeat, substeps, state, energy, pv, tabs, work, u, episode, episode_float,
                       refs, sensor, sensor_config, rng, reward_config, metrics, energy_window, obs, rewards,
                       terminated, truncated, step_out, clipped, reasons)


@njit(cache=True)
def observe_many(indices, state, sensor, episode, episode_float, refs, obs):
    """:func:`observe` for the envs in ``indices`` (after their reset)."""
    for j in range(indices.shape[0]):
        observe(indices[j], state, sensor, episode, episode_float, refs, obs)


FLOAT_INFO_KEYS = ("piston_position_m", "piston_velocity_m_s", "reference_position_m", "reference_velocity_m_s",
                   "p_piston_bar", "p_rod_bar", "servo_speed_rpm", "valve_spool", "cost", "cost_max",
                   "reward_tracking", "reward_position", "reward_energy", "reward_action_rate", "reward_pressure",
                   "throttled_power_w", "reference_start_m", "reference_end_m", "reference_peak_speed_m_s",
                   "reference_duration_s")
"""The float64 info keys, in the rows of :func:`fill_infos`' ``floats`` (``SvdpEnv``'s info values)."""
INT_INFO_KEYS = ("action_clipped", "clipped_actions_total", "remaining_periods", "reference_family")
"""The int64 info keys, in the rows of ``ints``."""


@njit(cache=True)
def fill_infos(state, episode, refs, step_out, clipped, reference_summary, floats, ints):
    """Every env's per-step info values into the rows of ``floats`` / ``ints`` (the keys above)."""
    for i in range(state.shape[0]):
        s = state[i]
        k = episode[i, E_PERIOD]
        j = episode[i, E_REF_OFFSET] + k
        floats[0, i] = s[X_POS]
        floats[1, i] = s[X_VEL]
        floats[2, i] = refs[REF_POSITION, j]
        floats[3, i] = refs[REF_VELOCITY, j]
        floats[4, i] = s[X_PP] * 1e-5
        floats[5, i] = s[X_PR] * 1e-5
        floats[6, i] = s[X_W] * RAD_S_TO_RPM
        floats[7, i] = s[X_SPP]
        for c in range(N_STEP_OUT):
            floats[8 + c, i] = step_out[i, c]
        for c in range(4):
            floats[16 + c, i] = reference_summary[i, 1 + c]
        end = episode[i, E_END]
        ints[0, i] = clipped[i]
        ints[1, i] = episode[i, E_CLIPS_TOTAL]
        ints[2, i] = end - k if end > k else 0
        ints[3, i] = np.int64(reference_summary[i, 0])
