"""Why the high-performance sets are bimodal under sensor noise (docs/hp_noise.md).

The high-performance (HP) PI velocity loops of section 7.3 fed the SA2 estimate of eq. (8.5)
either track with a few mm/s of error or fall into a ~20 Hz oscillation of ~35-70 mm/s rms
during the cruise. This script runs the measurements behind docs/hp_noise.md and prints
every figure the page quotes:

* ``modes``    per-seed rms error, cruise rms, cycle onset and frequency on the benchmark's
               noisy thesis cases (test seeds);
* ``compare``  a low-mode and a high-mode seed of the positive quintic: windows, spectra,
               amplitude distribution, estimate gain and lag at the cycle frequency;
* ``kick``     noise-free SA2 (and the true velocity) with a 10 ms servo-command kick in the cruise;
* ``noise``    position noise scaled 0.1x-2x;
* ``delta``    the SA2 parameter delta;
* ``speed``    cruise speed (servo headroom below the 3000 rpm limit);
* ``delay``    true velocity through a pure delay (the loop's phase margin) and the describing
               function of SA2 (gain and lag of its first harmonic against the amplitude);
* ``slow``     the slow negative strokes of the test suite: conditions and single parameters.

    nice -n 10 .venv/bin/python benchmarks/hp_noise.py --plots          # all parts (~5 CPU minutes)
    nice -n 10 .venv/bin/python benchmarks/hp_noise.py --part kick delay
    nice -n 10 .venv/bin/python benchmarks/hp_noise.py --part compare --plots   # docs/hp_noise_*.png

Each episode runs with the env's own sensor and a plain control loop (as
``svdp_gym.protocol.rollout.rollout``); sweeps stop at the end of the cruise, which leaves every
earlier sample unchanged (same seed, same draws).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections import deque
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import baselines
import svdp_gym  # noqa: F401  (registers the env ids)
from svdp_gym.task import references as ref
from svdp_gym.protocol import ENV_ID_OF, TEST_SEEDS, get_suite
from svdp_gym.constants import CONTROL_PERIOD_S, PRESSURE_LIMIT_BAR
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.protocol.rollout import RAD_S_TO_RPM
from svdp_gym.task.observation import INDEX, SCALES
from svdp_gym.task.sensors import SA2Differentiator, SensorConfig, sa2_velocity_rms_error
from svdp_gym.task import trajectories as tr

DOCS = Path(__file__).resolve().parents[1] / "docs"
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


# ----------------------------------------------------------------------------- episodes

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


# ----------------------------------------------------------------------------- parts

MODE_CASES = ("positive/thesis_quintic/sensor_noise", "positive/thesis_quintic/both",
              "positive/thesis_ramp/sensor_noise", "negative/thesis_quintic/sensor_noise")


def part_modes(n_seeds: int, plots: bool) -> None:
    print("## modes: HP on the benchmark's noisy thesis cases (test seeds)")
    print(f"high mode: rms over the last {LATE_CRUISE_S:.0f} s of the cruise > {HIGH_MODE_MM_S} mm/s; cycle from / to: "
          f"first / last cruise sample with trailing 50 ms rms > {ONSET_RMS_MM_S} mm/s")
    for name in MODE_CASES:
        case = test_case(name)
        runs = [run_episode(case.direction, case.env_kwargs, s) for s in case.seeds[:n_seeds]]
        rows = [summary(r) for r in runs]
        print(f"\n{name}")
        print("seed    | rms mm/s | cruise rms | late-cruise rms | cycle from s | to s | f_cycle Hz | servo sat frac")
        for s, r in zip(case.seeds, rows):
            print(f"{s} | {fmt(r['rms']):>8} | {fmt(r['cruise_rms']):>10} | {fmt(r['late_rms']):>15} | "
                  f"{fmt(r['onset_s']):>12} | {fmt(r['last_cycle_s']):>4} | {fmt(r['f_peak_hz'], '.0f'):>10} | {fmt(r['sat']):>5}")
        high = [r for r in rows if r["high"]]
        low = [r["rms"] for r in rows if not r["high"]]
        print(f"high mode {len(high)}/{len(rows)}; rms low {fmt(float(np.mean(low)) if low else math.nan)} "
              f"high {fmt(float(np.mean([r['rms'] for r in high])) if high else math.nan)} mm/s")


def _pick_low_high(n_seeds: int) -> tuple[dict, dict, int, int]:
    case = test_case("positive/thesis_quintic/sensor_noise")
    runs = {s: run_episode("positive", case.env_kwargs, s) for s in case.seeds[:n_seeds]}
    cruise = {s: summary(r)["cruise_rms"] for s, r in runs.items()}
    lo, hi = min(cruise, key=cruise.get), max(cruise, key=cruise.get)
    return runs[lo], runs[hi], lo, hi


def part_compare(n_seeds: int, plots: bool) -> None:
    print("## compare: a low-mode and a high-mode seed, positive thesis quintic with noise")
    low, high, s_lo, s_hi = _pick_low_high(n_seeds)
    print(f"low seed {s_lo} (rms {summary(low)['rms']:.2f}), high seed {s_hi} (rms {summary(high)['rms']:.2f}) mm/s")
    print("\nt0 s  | v_ref mm/s | err rms low / high | estimate err rms low / high | cmd std rpm low / high | "
          "sat frac low / high")
    for t0 in np.arange(0.0, high["t"][-1] - 0.1, 0.25):
        m = (low["t"] >= t0) & (low["t"] < t0 + 0.25)
        cells = []
        for run in (low, high):
            cells.append((rms(err_mm_s(run)[m]), rms(1e3 * (run["v_meas"] - run["v"])[m]), np.std(run["cmd_rpm"][m]),
                          np.mean(np.abs(run["cmd_rpm"][m]) >= run["limit_rpm"] * (1 - 1e-6))))
        print(f"{t0:5.2f} | {1e3 * np.mean(low['v_ref'][m]):10.1f} | {cells[0][0]:6.2f} / {cells[1][0]:6.2f} | "
              f"{cells[0][1]:6.2f} / {cells[1][1]:6.2f} | {cells[0][2]:5.0f} / {cells[1][2]:5.0f} | "
              f"{cells[0][3]:.2f} / {cells[1][3]:.2f}")
    t_on = onset_s(high)
    start = t_on + 0.3
    print(f"\nhigh-mode onset {t_on:.3f} s; spectra over {start:.2f}-{start + FFT_WINDOW_S:.2f} s (both seeds, 1 Hz bins)")
    print("seed    | signal         | f_peak Hz | power within +-2 Hz | at 2 f_peak | at 3 f_peak | flatness 2-200 Hz | "
          "kurtosis")
    specs = {}
    for s, run in ((s_lo, low), (s_hi, high)):
        m = (run["t"] >= start) & (run["t"] < start + FFT_WINDOW_S)
        for label, sig in (("velocity error", err_mm_s(run)[m]), ("servo command", run["cmd_rpm"][m])):
            sp = spectrum(sig)
            specs[(s, label)] = sp
            print(f"{s} | {label:14} | {sp['f_peak']:9.0f} | {sp['share_peak']:19.2f} | {sp['share_2nd']:11.3f} | "
                  f"{sp['share_3rd']:11.3f} | "
                  f"{sp['flatness']:17.3f} | {kurtosis(sig):8.2f}")
    # the cycle's frequency drifts by ~1 Hz over a second: gain and lag over 0.2 s at the best-fitting frequency
    m = (high["t"] >= start) & (high["t"] < start + 0.2)
    v, vm = high["v"][m], high["v_meas"][m]
    f0 = max(np.arange(12.0, 30.0, 0.05), key=lambda f: abs(first_harmonic(v, f)))
    h_v, h_m = first_harmonic(v, f0), first_harmonic(vm, f0)
    ratio = h_m / h_v
    cfg = SensorConfig()
    print(f"\nhigh mode over {start:.2f}-{start + 0.2:.2f} s at {f0:.1f} Hz: true velocity {1e3 * v.min():.0f}..{1e3 * v.max():.0f} mm/s "
          f"(first harmonic {1e3 * abs(h_v):.0f} mm/s); estimate {1e3 * vm.min():.0f}..{1e3 * vm.max():.0f} mm/s; "
          f"estimate / true: gain {abs(ratio):.2f}, lag {-math.degrees(np.angle(ratio)):.0f} deg "
          f"({-np.angle(ratio) / (2 * np.pi * f0) * 1e3:.1f} ms)")
    m = (high["t"] >= start) & (high["t"] < start + FFT_WINDOW_S)
    acc = np.diff(high["v"][m]) / CONTROL_PERIOD_S
    print(f"true acceleration over {start:.2f}-{start + FFT_WINDOW_S:.2f} s: |a| 99th percentile "
          f"{np.percentile(np.abs(acc), 99):.1f} m/s^2 (high mode) vs the SA2 integral slew k2 delta = "
          f"{cfg.k2 * cfg.delta_m_s2:.1f} m/s^2")
    ml = (low["t"] >= start) & (low["t"] < start + FFT_WINDOW_S)
    acc_lo = np.diff(low["v"][ml]) / CONTROL_PERIOD_S
    print(f"low mode over the same stretch: |a| 99th percentile {np.percentile(np.abs(acc_lo), 99):.2f} m/s^2, "
          f"rms {rms(acc_lo):.2f} m/s^2; velocity error rms {rms(err_mm_s(low)[ml]):.2f} mm/s, estimate error rms "
          f"{rms(1e3 * (low['v_meas'] - low['v'])[ml]):.2f} mm/s")
    if plots:
        _plot_compare(low, high, s_lo, s_hi, start, specs)


def part_kick(n_seeds: int, plots: bool) -> None:
    print("## kick: noise-free position, 10 ms servo-command kick at 2.5 s (cruise), positive thesis quintic")
    print("kick rpm | velocity | cruise rms before 2.5 s | peak |err| 2.5-2.6 s | rms 2.7-3.2 s | rms 3.4-3.9 s | "
          "f Hz (3.4-3.9 s)")
    results = {}
    for source, kicks in (("sa2", (0, -250, -500, -600, -700, -800, -900, -1000, -3000)), ("true", (0, -3000))):
        env_kwargs = {"sensor_noise": SensorConfig(position_noise_std_m=0.0, velocity_source=source)}
        for kick in kicks:
            run = run_episode("positive", env_kwargs, TEST_SEEDS[0], stop_s=3.94, kick_rpm=kick)
            e, t = err_mm_s(run), run["t"]
            late = (t >= 3.4) & (t < 3.9)
            pre = cruise_mask(run) & (t < 2.5)
            f = spectrum(e[late])["f_peak"]
            results[(source, kick)] = run
            peak = float(np.max(np.abs(e[(t >= 2.5) & (t < 2.6)])))
            print(f"{kick:8d} | {source:8} | {rms(e[pre]):23.2f} | {peak:19.1f} | {rms(e[(t >= 2.7) & (t < 3.2)]):13.2f} | "
                  f"{rms(e[late]):13.2f} | {f:.0f}")
    for source in ("sa2", "true"):
        ramp = run_episode("positive", {"trajectory": "ramp", "sensor_noise": SensorConfig(position_noise_std_m=0.0,
                                                                                            velocity_source=source)},
                           TEST_SEEDS[0], stop_s=3.94)
        late = err_mm_s(ramp)[late_cruise(ramp)]
        print(f"positive thesis ramp, noise-free position, velocity {source}, no kick: cruise rms "
              f"{rms(err_mm_s(ramp)[cruise_mask(ramp)]):.2f}, last second of the cruise {rms(late):.2f} mm/s")
    print("\nnegative thesis quintic, noise-free position, SA2, no kick / +3000 rpm kick at 2.5 s:")
    env_kwargs = {"sensor_noise": SensorConfig(position_noise_std_m=0.0, velocity_source="sa2")}
    for kick in (0, 3000):
        run = run_episode("negative", env_kwargs, TEST_SEEDS[0], stop_s=3.94, kick_rpm=kick)
        e, t = err_mm_s(run), run["t"]
        print(f"  kick {kick:5d} rpm: cruise rms before 2.5 s {rms(e[cruise_mask(run) & (t < 2.5)]):.2f}, "
              f"3.4-3.9 s {rms(e[(t >= 3.4) & (t < 3.9)]):.2f} mm/s")


def part_noise(n_seeds: int, plots: bool) -> dict:
    print(f"## noise: position noise scaled, thesis quintics, SA2, {n_seeds} seeds, stopped at the cruise end")
    print("direction | scale | noise um | SA2 error on the reference mm/s | high mode | median onset s | "
          "standstill rms | pre-onset cruise rms | low-mode late-cruise rms")
    out = {}
    for direction, scales in (("positive", (0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0)),
                              ("negative", (0.0, 0.1, 0.25, 0.5, 0.75, 1.0))):
        traj = tr.quintic(1 if direction == "positive" else -1)
        for scale in scales:
            kwargs = noisy(scale) if scale > 0 else {"sensor_noise": SensorConfig(position_noise_std_m=0.0)}
            seeds = seeds_of(n_seeds) if scale > 0 else seeds_of(1)
            rows = [summary(run_episode(direction, kwargs, s, stop_s=3.94)) for s in seeds]
            std = scale * SensorConfig().position_noise_std_m
            sa2_err = 1e3 * sa2_velocity_rms_error(std, traj)
            high = int(sum(r["high"] for r in rows))
            onsets = [r["onset_s"] for r in rows if math.isfinite(r["onset_s"])]
            low_late = [r["late_rms"] for r in rows if not r["high"]]
            out[(direction, scale)] = (high / len(rows), rows)
            print(f"{direction:9} | {scale:5.2f} | {1e6 * std:8.2f} | {sa2_err:31.2f} | {high:3d}/{len(rows):<3d}   | "
                  f"{fmt(float(np.median(onsets)) if onsets else math.nan):>14} | "
                  f"{np.mean([r['standstill_rms'] for r in rows]):14.3f} | "
                  f"{np.mean([r['pre_onset_rms'] for r in rows]):20.2f} | "
                  f"{fmt(float(np.mean(low_late)) if low_late else math.nan):>24}")
    return out


def part_delta(n_seeds: int, plots: bool) -> None:
    print(f"## delta: SA2 parameter delta at the calibrated noise, positive thesis quintic, {n_seeds} seeds")
    print("delta m/s^2 | SA2 error on the reference mm/s (noise / none) | high mode | mean cruise rms | "
          "noise-free, -3000 rpm kick: rms 3.4-3.9 s (thesis quintic / 0.5x stroke)")
    half = ref.stroke(0.10, 0.75, 0.5 * CRUISE_M_S, blend_time_s=tr.BLEND_TIME_S, initial_rest_s=1.0)
    traj = tr.quintic(1)
    for delta in (1.0, 2.0, 4.0, 8.0):
        cfg = dataclasses.replace(SensorConfig(), delta_m_s2=delta)
        rows = [summary(run_episode("positive", {"sensor_noise": cfg}, s, stop_s=3.94)) for s in seeds_of(n_seeds)]
        clean = dataclasses.replace(cfg, position_noise_std_m=0.0)
        kicked = run_episode("positive", {"sensor_noise": clean}, TEST_SEEDS[0], stop_s=3.94, kick_rpm=-3000)
        t = kicked["t"]
        slow = run_episode("positive", {"trajectory": half, "sensor_noise": clean}, TEST_SEEDS[0], stop_s=3.94,
                           kick_rpm=-3000)
        late_slow = rms(err_mm_s(slow)[(slow["t"] >= 3.4) & (slow["t"] < 3.9)])
        print(f"{delta:11.1f} | {1e3 * sa2_velocity_rms_error(cfg.position_noise_std_m, traj, cfg):21.2f} / "
              f"{1e3 * sa2_velocity_rms_error(0.0, traj, cfg):5.2f}{'':17} | {sum(r['high'] for r in rows):3.0f}/{len(rows):<3d}   | "
              f"{np.mean([r['cruise_rms'] for r in rows]):15.2f} | {rms(err_mm_s(kicked)[(t >= 3.4) & (t < 3.9)]):.2f} / "
              f"{late_slow:.2f}")


def part_speed(n_seeds: int, plots: bool) -> None:
    print(f"## speed: positive quintic strokes 0.10 -> 0.75 m at a fraction of 187.5 mm/s, calibrated noise, {n_seeds} seeds")
    print("speed x | cruise mm/s | mean servo command in cruise rpm | headroom to the limit rpm | high mode | "
          "mean late-cruise rms (high) | servo sat frac (high) | noise-free, -3000 rpm kick at 2.5 s: rms 3.4-3.9 s, "
          "sat frac")
    for factor in (0.5, 0.75, 1.0):
        traj = ref.stroke(0.10, 0.75, factor * CRUISE_M_S, blend_time_s=tr.BLEND_TIME_S, initial_rest_s=1.0)
        runs = [run_episode("positive", {"trajectory": traj, **noisy()}, s, stop_s=3.94) for s in seeds_of(n_seeds)]
        rows = [summary(r) for r in runs]
        cmd = np.mean([np.mean(r["cmd_rpm"][cruise_mask(r) & (r["t"] < 2.0)]) for r in runs])
        kicked = run_episode("positive", {"trajectory": traj, "sensor_noise": SensorConfig(position_noise_std_m=0.0)},
                             TEST_SEEDS[0], stop_s=3.94, kick_rpm=-3000)
        t = kicked["t"]
        late = (t >= 3.4) & (t < 3.9)
        high = [r for r in rows if r["high"]]
        kicked_sat = np.mean(np.abs(kicked["cmd_rpm"][late]) >= kicked["limit_rpm"] * (1 - 1e-6))
        print(f"{factor:7.2f} | {1e3 * factor * CRUISE_M_S:11.1f} | {cmd:32.0f} | {runs[0]['limit_rpm'] - cmd:25.0f} | "
              f"{len(high):3d}/{len(rows):<3d}   | {fmt(np.mean([r['late_rms'] for r in high]) if high else math.nan):>27} | "
              f"{fmt(np.mean([r['sat'] for r in high]) if high else math.nan):>21} | "
              f"{rms(err_mm_s(kicked)[late]):.2f}, {kicked_sat:.2f}")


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


def part_delay(n_seeds: int, plots: bool) -> None:
    print("## delay: true velocity (noise-free) through a pure delay: late-cruise rms mm/s (f Hz where > 10)")
    delays = (0, 1, 2, 3, 4, 5, 6, 8)
    print("case | " + " | ".join(f"{d} ms" for d in delays))
    slow = test_case(f"{SLOW_CASES[1]}/both").env_kwargs["trajectory"]
    critical = {}
    for label, direction, extra in (("positive thesis quintic", "positive", {}),
                                    ("negative thesis quintic", "negative", {}),
                                    (SLOW_CASES[1], "negative", {"trajectory": slow})):
        cells = []
        previous = 0
        for steps in delays:
            run = run_episode(direction, {"sensor_noise": SensorConfig.ideal(), **extra}, TEST_SEEDS[0],
                              stop_s=None if extra else 3.94, velocity_delay_steps=steps)
            late = err_mm_s(run)[late_cruise(run)]
            unstable = rms(late) > HIGH_MODE_MM_S
            cells.append(f"{rms(late):.2f}" + (f" ({spectrum(late)['f_peak']:.0f} Hz)" if unstable else ""))
            if unstable and label not in critical:
                critical[label] = (steps * CONTROL_PERIOD_S, spectrum(late)["f_peak"], previous * CONTROL_PERIOD_S)
            previous = steps
        print(f"{label} | " + " | ".join(cells))
    print("\nSA2 describing function (noise-free, v = 187.5 mm/s + A cos 2 pi f t): gain | lag deg | lag ms")
    print("A mm/s | " + " | ".join(f"{f} Hz (delta 2)" for f in (15, 20, 25)) + " | 20 Hz (delta 8)")
    for amp_mm in (2, 5, 10, 15, 20, 30, 50, 75, 100, 150):
        cells = []
        for f, d in ((15, 2.0), (20, 2.0), (25, 2.0), (20, 8.0)):
            n = sa2_describing_function(amp_mm * 1e-3, f, d)
            lag = -math.degrees(np.angle(n))
            cells.append(f"{abs(n):.2f} {lag:4.0f} {lag / 360 / f * 1e3:4.1f}")
        print(f"{amp_mm:6d} | " + " | ".join(cells))
    for label, (tau, f, stable) in critical.items():
        print(f"{label}: stable with {1e3 * stable:.0f} ms of delay, unstable with {1e3 * tau:.0f} ms (at {f:.0f} Hz): "
              f"phase margin {360 * f * stable:.0f}-{360 * f * tau:.0f} deg")
    slew = {d: SensorConfig().k2 * d for d in (2.0, 8.0)}
    print(f"slew bound: SA2 leaves its sliding mode where the acceleration A 2 pi f exceeds ~k2 delta = "
          f"{slew[2.0]:.1f} m/s^2, i.e. A > {1e3 * slew[2.0] / (2 * np.pi * 20):.0f} mm/s at 20 Hz (delta 2), "
          f"{1e3 * slew[8.0] / (2 * np.pi * 20):.0f} mm/s (delta 8)")
    return {"critical": critical}


SLOW_CASES = ("negative/slow_partial_0.25x", "negative/half_shifted_0.5x")


def _slow_row(run: dict) -> dict[str, float]:
    """Figures of a slow-stroke run; pressures and valve over the oscillation (from 0.3 s after |err| first
    exceeds 30 mm/s to the end), or over the motion if it never does."""
    e = err_mm_s(run)
    big = np.flatnonzero(np.abs(e) > 30.0)
    mask = run["t"] > run["t"][big[0]] + 0.3 if big.size else np.abs(run["v_ref"]) > 1e-3
    return {
        "rms": run["metrics"].get("rms_velocity_error_mm_s", math.nan),
        "first_30": float(run["t"][big[0]]) if big.size else math.nan,
        "p_p_at_30": float(run["p_p_bar"][big[0]]) if big.size else math.nan,
        "f": spectrum(e[mask][:1000])["f_peak"] if big.size else math.nan,
        "v_min": 1e3 * float(run["v"][mask].min()), "v_max": 1e3 * float(run["v"][mask].max()),
        "p_p_min": float(run["p_p_bar"][mask].min()), "p_p_max": float(run["p_p_bar"][mask].max()),
        "p_r_min": float(run["p_r_bar"][mask].min()), "p_r_max": float(run["p_r_bar"][mask].max()),
        "above": float(np.mean(run["p_p_bar"][mask] > PRESSURE_LIMIT_BAR)),
        "valve": float(np.mean(run["spool"][mask] > 0.01)),
        "sat": float(np.mean(np.abs(run["cmd_rpm"][mask]) >= run["limit_rpm"] * (1 - 1e-6))),
        "dwell_rms": rms(e[run["t"] > run["t"][-1] - 0.5]),
    }


def part_slow(n_seeds: int, plots: bool) -> None:
    print(f"## slow: HP on the slow negative strokes of the test suite, {n_seeds} seeds")
    print("case | condition | rms per seed mm/s | high (> 10 mm/s)")
    for base in SLOW_CASES:
        case = test_case(f"{base}/both")
        traj = case.env_kwargs["trajectory"]
        for label, kw in (("nominal", {}), ("sensor_noise", {"sensor_noise": True}), ("randomize", {"randomize": True}),
                          ("both", {"sensor_noise": True, "randomize": True})):
            seeds = seeds_of(1) if not kw else seeds_of(n_seeds)
            rows = [_slow_row(run_episode("negative", {"trajectory": traj, **kw}, s)) for s in seeds]
            print(f"{base} | {label} | {' '.join(fmt(r['rms'], '.1f') for r in rows)} | "
                  f"{sum(r['rms'] > 10 for r in rows)}/{len(rows)}")
    case = test_case(f"{SLOW_CASES[0]}/both")
    print(f"\n{SLOW_CASES[0]}, both: per seed (drawn parameters, growth, pressures)")
    print("seed | rms | air % | friction N | servo Hz / zeta | mass x | first |err|>30 mm/s at s (p_p bar) | f Hz | "
          "oscillation: v min..max mm/s | p_p min-max bar | p_r min-max bar | p_p > 25 bar frac | valve open frac | "
          "servo sat frac | rms over the last 0.5 s (at rest)")
    for s in seeds_of(n_seeds):
        run = run_episode("negative", case.env_kwargs, s)
        r, p = _slow_row(run), run["params"]
        print(f"{s} | {r['rms']:6.1f} | {100 * p.air_content_atm:.2f} | {p.coulomb_friction_n:5.0f} | "
              f"{p.servo_natural_frequency_rad_s / 2 / np.pi:4.1f} / {p.servo_damping:.2f} | {p.equivalent_mass_scale:.3f} | "
              f"{fmt(r['first_30'])} ({fmt(r['p_p_at_30'], '.1f')}) | {fmt(r['f'], '.0f')} | "
              f"{r['v_min']:.0f}..{r['v_max']:.0f} | {r['p_p_min']:.1f}-{r['p_p_max']:.1f} | "
              f"{r['p_r_min']:.1f}-{r['p_r_max']:.1f} | {r['above']:.2f} | {r['valve']:.2f} | {r['sat']:.2f} | "
              f"{r['dwell_rms']:.1f}")
    print(f"\n{SLOW_CASES[0]} with noise, nominal plant but one parameter at the end of its randomisation range "
          f"({min(n_seeds, 3)} seeds): rms per seed mm/s")
    traj = case.env_kwargs["trajectory"]
    variants = {
        "nominal": NOMINAL,
        "air 1 %": dataclasses.replace(NOMINAL, air_content_atm=0.01),
        "air 0.25 %": dataclasses.replace(NOMINAL, air_content_atm=0.0025),
        "friction x0.8": dataclasses.replace(NOMINAL, coulomb_friction_n=0.8 * NOMINAL.coulomb_friction_n,
                                             viscous_friction_positive_n_s_m=0.8 * NOMINAL.viscous_friction_positive_n_s_m,
                                             viscous_friction_negative_n_s_m=0.8 * NOMINAL.viscous_friction_negative_n_s_m),
        "mass x1.1": dataclasses.replace(NOMINAL, equivalent_mass_scale=1.1),
        "servo 80 Hz": dataclasses.replace(NOMINAL, servo_natural_frequency_rad_s=2 * np.pi * 80.0),
        "servo zeta 0.35": dataclasses.replace(NOMINAL, servo_damping=0.35),
    }
    for label, params in variants.items():
        rows = [_slow_row(run_episode("negative", {"trajectory": traj, "sensor_noise": True, "params": params}, s))
                for s in seeds_of(min(n_seeds, 3))]
        print(f"  {label:15} | {' '.join(fmt(r['rms'], '.1f') for r in rows)}")
    print("\nkick and delta on the slow strokes (a 10 ms +1500 rpm servo kick at 2.5 s, in the cruise); rms mm/s:")
    print("case | noise-free SA2, no kick | noise-free SA2, kick | true velocity, kick | noise, delta 8: per seed")
    for base in SLOW_CASES:
        traj = test_case(f"{base}/both").env_kwargs["trajectory"]
        clean = {"trajectory": traj, "sensor_noise": SensorConfig(position_noise_std_m=0.0)}
        cells = [run_episode("negative", clean, TEST_SEEDS[0]),
                 run_episode("negative", clean, TEST_SEEDS[0], kick_rpm=1500.0),
                 run_episode("negative", {"trajectory": traj, "sensor_noise": SensorConfig.ideal()}, TEST_SEEDS[0],
                             kick_rpm=1500.0)]
        wide = {"trajectory": traj, "sensor_noise": dataclasses.replace(SensorConfig(), delta_m_s2=8.0)}
        delta8 = [_slow_row(run_episode("negative", wide, s))["rms"] for s in seeds_of(n_seeds)]
        print(f"{base} | " + " | ".join(f"{_slow_row(c)['rms']:.1f}" for c in cells) + " | "
              + " ".join(fmt(x, ".1f") for x in delta8))


# ----------------------------------------------------------------------------- plots

def _plot_compare(low: dict, high: dict, s_lo: int, s_hi: int, start: float, specs: dict) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 1)
    for run, s, c in ((low, s_lo, "C0"), (high, s_hi, "C3")):
        ax[0].plot(run["t"], err_mm_s(run), c, lw=0.5, label=f"seed {s}")
    ax[0].set_ylabel("v_ref - v [mm/s]")
    ax[0].set_xlabel("time [s]")
    ax[0].legend(fontsize=7, loc="upper left")
    m = (high["t"] >= start) & (high["t"] < start + 0.15)
    ax[1].plot(high["t"][m], 1e3 * high["v"][m], "C3", lw=1, label="true velocity")
    ax[1].plot(high["t"][m], 1e3 * high["v_meas"][m], "k--", lw=1, label="SA2 estimate")
    ax1b = ax[1].twinx()
    ax1b.plot(high["t"][m], high["cmd_rpm"][m], "C2", lw=0.8, label="servo command")
    ax1b.set_ylabel("servo [rpm]")
    ax[1].set_ylabel("velocity [mm/s]")
    ax[1].set_xlabel(f"time [s], seed {s_hi} (high mode)")
    ax[1].legend(fontsize=7, loc="upper left")
    ax1b.legend(fontsize=7, loc="upper right")
    for (s, label), sp in specs.items():
        if label == "velocity error":
            ax[2].semilogy(sp["f"], sp["p"], "C0" if s == s_lo else "C3", lw=0.8, label=f"seed {s}")
    ax[2].set_xlim(0, 150)
    ax[2].set_ylim(bottom=1e-1)
    ax[2].set_xlabel(f"frequency [Hz] (velocity error, {start:.2f}-{start + FFT_WINDOW_S:.2f} s)")
    ax[2].set_ylabel("power")
    ax[2].legend(fontsize=7)
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.savefig(DOCS / "hp_noise_modes.png", dpi=80)
    print(f"wrote {DOCS / 'hp_noise_modes.png'}")


def _plot_mechanism(noise: dict, critical: dict) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_df, ax_n = fig.subplots(1, 2)
    amps = np.array([2, 5, 10, 15, 20, 25, 30, 40, 50, 75, 100, 150])
    for delta, c in ((1.0, "C1"), (2.0, "C3"), (4.0, "C2"), (8.0, "C0")):
        lag_ms = [-np.angle(sa2_describing_function(a * 1e-3, 20.0, delta)) / (2 * np.pi * 20.0) * 1e3 for a in amps]
        ax_df.plot(amps, lag_ms, "o-", color=c, ms=3, label=f"SA2 delta {delta:g}")
    tau = critical.get("positive thesis quintic")
    if tau is not None:
        ax_df.axhline(1e3 * tau[0], color="k", ls="--", lw=0.8, label="delay that destabilises HP+")
    ax_df.set_xscale("log")
    ax_df.set_xlabel("velocity amplitude at 20 Hz [mm/s]")
    ax_df.set_ylabel("SA2 first-harmonic lag [ms]")
    ax_df.legend(fontsize=7)
    for direction, c in (("positive", "C3"), ("negative", "C0")):
        pts = sorted((k[1], v[0]) for k, v in noise.items() if k[0] == direction)
        ax_n.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=c, ms=3, label=f"HP {direction}: high-mode fraction")
    pts = sorted((k[1], np.mean([r["standstill_rms"] for r in v[1]])) for k, v in noise.items() if k[0] == "positive")
    ax_s = ax_n.twinx()
    ax_s.plot([p[0] for p in pts], [p[1] for p in pts], "s:", color="C7", ms=3, label="HP+ standstill rms")
    ax_s.set_ylabel("standstill rms error [mm/s]")
    ax_n.set_xlabel("position noise / 9.4 um")
    ax_n.set_ylabel("fraction of seeds in the high mode")
    ax_n.legend(fontsize=7, loc="center right")
    ax_s.legend(fontsize=7, loc="lower right")
    for a in (ax_df, ax_n):
        a.grid(True, alpha=0.3)
    fig.savefig(DOCS / "hp_noise_mechanism.png", dpi=80)
    print(f"wrote {DOCS / 'hp_noise_mechanism.png'}")


PARTS = {"modes": part_modes, "compare": part_compare, "kick": part_kick, "noise": part_noise, "delta": part_delta,
         "speed": part_speed, "delay": part_delay, "slow": part_slow}


def _code_state() -> str:
    """Commit and whether the package or the baselines differ from it (the figures depend on the plant code)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "svdp_gym", "baselines"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit (no git)"
    changed = sorted({d for d in dirty if d.endswith(".py")})
    return f"commit {head}" + (f" with local changes in {', '.join(changed)}" if changed else "")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", nargs="+", choices=list(PARTS), default=list(PARTS))
    parser.add_argument("--seeds", type=int, default=10, help="seeds per stochastic setting (test seeds from 2 000 000)")
    parser.add_argument("--plots", action="store_true",
                        help="write docs/hp_noise_modes.png (with compare) and docs/hp_noise_mechanism.png "
                             "(with noise and delay)")
    args = parser.parse_args(argv)
    if not 1 <= args.seeds <= 10:
        parser.error("--seeds must be in [1, 10] (the benchmark's test cases have 10)")
    print(f"# hp_noise at {_code_state()}\n")
    results = {}
    for name in args.part:
        results[name] = PARTS[name](args.seeds, args.plots)
        print(flush=True)
    if args.plots and "noise" in results and "delay" in results:
        _plot_mechanism(results["noise"], results["delay"]["critical"])


if __name__ == "__main__":
    main(sys.argv[1:])
