"""The ``slow`` part of ``python -m studies.hp_noise``: the HP sets on the slow negative strokes
of the test suite, under each condition, per drawn parameter set, and against kicks and delta.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from svdp_gym.constants import PRESSURE_LIMIT_BAR
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.protocol import TEST_SEEDS
from svdp_gym.task.sensors import SensorConfig

from .hp_noise_episodes import err_mm_s, fmt, rms, run_episode, seeds_of, spectrum, test_case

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
