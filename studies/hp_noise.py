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

    nice -n 10 .venv/bin/python -m studies.hp_noise --plots          # all parts (~5 CPU minutes)
    nice -n 10 .venv/bin/python -m studies.hp_noise --part kick delay
    nice -n 10 .venv/bin/python -m studies.hp_noise --part compare --plots   # docs/hp_noise_*.png

The episodes and their measures are in ``studies.hp_noise_episodes`` (env's own sensor, a plain
control loop; sweeps stop at the end of the cruise, which leaves every earlier sample
unchanged), the ``slow`` part in ``studies.hp_noise_slow``, the figures in ``studies.hp_noise_plots``.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.protocol import TEST_SEEDS
from svdp_gym.task import references as ref
from svdp_gym.task import trajectories as tr
from svdp_gym.task.sensors import SensorConfig, sa2_velocity_rms_error

from .hp_noise_episodes import (
    CRUISE_M_S,
    FFT_WINDOW_S,
    HIGH_MODE_MM_S,
    LATE_CRUISE_S,
    ONSET_RMS_MM_S,
    cruise_mask,
    err_mm_s,
    first_harmonic,
    fmt,
    kurtosis,
    late_cruise,
    noisy,
    onset_s,
    rms,
    run_episode,
    sa2_describing_function,
    seeds_of,
    spectrum,
    summary,
    test_case,
)
from .hp_noise_plots import plot_compare, plot_mechanism
from .hp_noise_slow import SLOW_CASES, part_slow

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
        plot_compare(low, high, s_lo, s_hi, start, specs)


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


PARTS = {"modes": part_modes, "compare": part_compare, "kick": part_kick, "noise": part_noise, "delta": part_delta,
         "speed": part_speed, "delay": part_delay, "slow": part_slow}


def _code_state() -> str:
    """Commit and whether the package, the baselines or the studies differ from it (the figures depend on them)."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "svdp_gym", "baselines", "studies"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit (no git)"
    changed = sorted({d for d in dirty if d.endswith(".py")})
    return f"commit {head}" + (f" with local changes in {', '.join(changed)}" if changed else "")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m studies.hp_noise", description=__doc__.split("\n")[0])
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
        plot_mechanism(results["noise"], results["delay"]["critical"])


if __name__ == "__main__":
    main(sys.argv[1:])
