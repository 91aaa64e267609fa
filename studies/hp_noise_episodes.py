"""One high-performance episode with the env's own sensor, and the figures measured on it
(the measurements of docs/hp_noise.md; ``python -m studies.hp_noise`` prints them).

Each episode runs a plain control loop (as ``svdp_gym.protocol.rollout.rollout``); a run
stopped early at ``stop_s`` keeps every earlier sample of the full run (same seed, same
draws), so sweeps stop at the end of the cruise. Runs are memoised per process.
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
import svdp_gym  # noqa: F401  (registers the env ids)
from svdp_gym.constants import CONTROL_PERIOD_S, RAD_S_TO_RPM
from svdp_gym.protocol import ENV_ID_OF, TEST_SEEDS, get_suite
from svdp_gym.task import trajectories as tr
from svdp_gym.task.observation import INDEX, SCALES
from svdp_gym.task.sensors import SA2Differentiator, SensorConfig

HIGH_MODE_MM_S = 10.0
"""Late-cruise rms velocity error above which an episode is in the oscillating (high) mode."""
ONSET_RMS_MM_S = 15.0
"""Onset of the cycle: the first cruise sample whose trailing 50 ms rms error exceeds this."""
ONSET_WINDOW = 50
FFT_WINDOW_S = 1.0
"""Length of the stretch the spectra are taken over (1 Hz resolution)."""
CRUISE_M_S = tr.CRUISE_SPEED_M_S
LATE_CRUISE_S = 1.0
"""An episode is in the high mode if the rms error over the last second of its cruise exceeds HIGH_MODE_MM_S."""

_VEL = INDEX["velocity"]
_VEL_SCALE = float(SCALES[_VEL])
_POS_SCALE = float(SCALES[INDEX["position"]])
_CACHE: dict[tuple, dict[str, Any]] = {}


def test_case(name: str):
    """A test-suite case by name (e.g. "positive/thesis_quintic/sensor_noise")."""
    cases = {c.name: c for c in get_suite("test").cases}
    return cases[name]


def _key(value: Any) -> Any:
    """A cache key for an env kwarg: trajectories by their samples, the rest by repr."""
    if isinstance(value, tr.Trajectory):
        return (value.name, hash(value.position_m.tobytes()), len(value.position_m))
    return repr(value)


def run_episode(direction: str, env_kwargs: dict, seed: int, *, stop_s: float | None = None,
                kick_rpm: float = 0.0, kick_at_s: float = 2.5, kick_s: float = 0.010,
                velocity_delay_steps: int = 0) -> dict[str, Any]:
    """One HP episode; returns the trace (arrays), the env metrics if it ran to the end and the plant params.

    ``kick_rpm`` is added to the servo command for ``kick_s`` from ``kick_at_s`` (a disturbance
    the controller does not see). ``velocity_delay_steps`` feeds the controller the observed
    velocity of that many periods ago (use with an ideal sensor: a pure delay on the true velocity).
    """
    key = (direction, tuple((k, _key(v)) for k, v in sorted(env_kwargs.items())), seed, kick_rpm, kick_at_s, kick_s,
           velocity_delay_steps)
    cached = _CACHE.get(key)
    if cached is not None and (cached["complete"] or (stop_s is not None and cached["t"][-1] >= stop_s)):
        return cached
    policy = baselines.make("high_performance", direction)
    env = gym.make(ENV_ID_OF[direction], **env_kwargs)
    obs, _ = env.reset(seed=int(seed))
    limit = env.unwrapped.servo_speed_limit_rad_s
    policy.reset()
    policy.set_servo_limit(limit)
    limit_rpm = limit * RAD_S_TO_RPM
    past = deque([float(obs[_VEL])] * (velocity_delay_steps + 1), maxlen=velocity_delay_steps + 1)
    rows = []
    k = 0
    done = False
    info: dict = {}
    start = np.ones(1, dtype=bool)
    while not done:
        fed = obs
        if velocity_delay_steps:
            fed = obs.copy()
            fed[_VEL] = past[0]
        action, _ = policy.predict(fed, episode_start=start if k == 0 else ~start)
        action = np.asarray(action, dtype=np.float32).copy()
        t = (k + 1) * CONTROL_PERIOD_S
        if kick_rpm and kick_at_s <= t < kick_at_s + kick_s:
            action[0] += kick_rpm / limit_rpm
        action = np.clip(action, -1.0, 1.0)
        obs, _, terminated, truncated, info = env.step(action)
        past.append(float(obs[_VEL]))
        k += 1
        rows.append((t, info["reference_velocity_m_s"], info["piston_velocity_m_s"], float(obs[_VEL]) * _VEL_SCALE,
                     float(action[0]) * limit_rpm, info["servo_speed_rpm"], info["p_piston_bar"], info["p_rod_bar"],
                     info["valve_spool"], info["piston_position_m"], float(obs[INDEX["position"]]) * _POS_SCALE))
        done = terminated or truncated or (stop_s is not None and t >= stop_s)
    params = env.unwrapped.params
    env.close()
    a = np.array(rows)
    out = dict(zip(("t", "v_ref", "v", "v_meas", "cmd_rpm", "servo_rpm", "p_p_bar", "p_r_bar", "spool", "x", "x_meas"),
                   a.T))
    out["complete"] = bool(terminated or truncated)
    out["terminated"] = bool(terminated)
    out["metrics"] = dict(info.get("episode_metrics", {})) if out["complete"] else {}
    out["params"] = params
    out["limit_rpm"] = limit_rpm
    _CACHE[key] = out
    return out


def err_mm_s(run: dict) -> np.ndarray:
    return 1e3 * (run["v_ref"] - run["v"])


def cruise_mask(run: dict) -> np.ndarray:
    """The longest stretch of samples at the cruise speed (|v_ref| within 0.1 % of its largest value): the
    thesis ramp's last step reports the cruise speed again, one sample long."""
    speed = np.abs(run["v_ref"])
    at_speed = np.concatenate([[False], speed >= 0.999 * speed.max(), [False]])
    edges = np.flatnonzero(np.diff(at_speed.astype(int)))
    starts, ends = edges[::2], edges[1::2]
    longest = int(np.argmax(ends - starts))
    mask = np.zeros(speed.size, dtype=bool)
    mask[starts[longest]:ends[longest]] = True
    return mask


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _cycle_samples(run: dict) -> np.ndarray:
    e2 = np.convolve(err_mm_s(run) ** 2, np.ones(ONSET_WINDOW) / ONSET_WINDOW)[: len(run["t"])]
    return np.flatnonzero(cruise_mask(run) & (np.sqrt(e2) > ONSET_RMS_MM_S))


def onset_s(run: dict) -> float:
    """Time of the first cruise sample whose trailing 50 ms rms error exceeds ONSET_RMS_MM_S (nan if none)."""
    hit = _cycle_samples(run)
    return float(run["t"][hit[0]]) if hit.size else math.nan


def last_cycle_s(run: dict) -> float:
    """Time of the last such cruise sample (nan if none)."""
    hit = _cycle_samples(run)
    return float(run["t"][hit[-1]]) if hit.size else math.nan


def late_cruise(run: dict) -> np.ndarray:
    """The last LATE_CRUISE_S of the cruise: the mode an episode settles in."""
    cruise = cruise_mask(run)
    end = run["t"][np.flatnonzero(cruise)[-1]]
    return cruise & (run["t"] > end - LATE_CRUISE_S)


def summary(run: dict) -> dict[str, float]:
    """Whole-episode and cruise figures of one run."""
    cruise = cruise_mask(run)
    e = err_mm_s(run)
    t_on = onset_s(run)
    before = cruise & (run["t"] < t_on) if math.isfinite(t_on) else cruise
    out = {
        "rms": run["metrics"].get("rms_velocity_error_mm_s", math.nan),
        "cruise_rms": rms(e[cruise]),
        "pre_onset_rms": rms(e[before]),
        "standstill_rms": rms(e[(run["t"] > 0.2) & (run["t"] < 0.9)]),
        "estimate_rms": rms(1e3 * (run["v_meas"] - run["v"])[before]),
        "onset_s": t_on,
        "sat": float(np.mean(np.abs(run["cmd_rpm"][cruise]) >= run["limit_rpm"] * (1 - 1e-6))),
        "late_rms": rms(e[late_cruise(run)]),
        "last_cycle_s": last_cycle_s(run),
    }
    out["high"] = float(out["late_rms"] > HIGH_MODE_MM_S)
    out["f_peak_hz"] = spectrum(e[late_cruise(run)])["f_peak"] if out["high"] else math.nan
    return out


def spectrum(x: np.ndarray) -> dict[str, Any]:
    """Hann-windowed power spectrum of a detrended stretch: peak, the power shares within +-2 Hz of it and of
    its 2nd and 3rd harmonics, and the spectral flatness."""
    x = np.asarray(x, dtype=float)
    x = x - np.polyval(np.polyfit(np.arange(x.size), x, 1), np.arange(x.size))
    f = np.fft.rfftfreq(x.size, CONTROL_PERIOD_S)
    p = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    p[0] = 0.0
    i = int(np.argmax(p))
    near = np.abs(f - f[i]) <= 2.0
    second = np.abs(f - 2 * f[i]) <= 2.0
    third = np.abs(f - 3 * f[i]) <= 2.0
    # spectral flatness (geometric / arithmetic mean) over 2-200 Hz: 1 = white, 0 = a line
    band = (f >= 2.0) & (f <= 200.0)
    flat = float(np.exp(np.mean(np.log(p[band] + 1e-30))) / np.mean(p[band]))
    return {"f": f, "p": p, "f_peak": float(f[i]), "share_peak": float(p[near].sum() / p.sum()),
            "share_2nd": float(p[second].sum() / p.sum()), "share_3rd": float(p[third].sum() / p.sum()),
            "flatness": flat}


def kurtosis(x: np.ndarray) -> float:
    """Pearson kurtosis (3 for a Gaussian, 1.5 for a sine)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    return float(np.mean(x ** 4) / np.mean(x ** 2) ** 2)


def first_harmonic(x: np.ndarray, freq_hz: float) -> complex:
    """Complex amplitude of x at freq_hz (least squares on cos/sin, mean removed)."""
    t = np.arange(x.size) * CONTROL_PERIOD_S
    basis = np.column_stack([np.cos(2 * np.pi * freq_hz * t), np.sin(2 * np.pi * freq_hz * t), np.ones_like(t)])
    c, s, _ = np.linalg.lstsq(basis, x, rcond=None)[0]
    return complex(c, -s)


def noisy(scale: float = 1.0, **fields) -> dict:
    """Env kwargs with the default sensor, position noise scaled by ``scale``."""
    base = SensorConfig()
    return {"sensor_noise": dataclasses.replace(base, position_noise_std_m=scale * base.position_noise_std_m, **fields)}


def seeds_of(n: int) -> list[int]:
    return list(TEST_SEEDS[:n])


def fmt(x: float, spec: str = ".2f") -> str:
    return "-" if not math.isfinite(x) else format(x, spec)


def sa2_describing_function(amplitude_m_s: float, freq_hz: float, delta_m_s2: float = 2.0,
                            mean_m_s: float = CRUISE_M_S) -> complex:
    """First-harmonic ratio estimate / true velocity of noise-free SA2 for v = mean + A cos(2 pi f t)."""
    cfg = dataclasses.replace(SensorConfig(), position_noise_std_m=0.0, delta_m_s2=delta_m_s2)
    w = 2 * np.pi * freq_hz
    n = int(round(2.0 / CONTROL_PERIOD_S))
    t = np.arange(1, n + 1) * CONTROL_PERIOD_S
    x = mean_m_s * t + amplitude_m_s / w * np.sin(w * t)
    sa2 = SA2Differentiator(cfg, 0.0)
    sa2.reset(0.0, mean_m_s + amplitude_m_s)
    est = np.array([sa2.update(xi) for xi in x])
    tail = slice(n // 2, n)
    v = mean_m_s + amplitude_m_s * np.cos(w * t)
    return first_harmonic(est[tail], freq_hz) / first_harmonic(v[tail], freq_hz)
