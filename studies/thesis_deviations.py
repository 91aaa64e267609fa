"""Candidate causes of the gap between the env's quintic velocity errors and the thesis'.

    python -m studies.thesis_deviations

The env's quintic errors of cons-, HP+ and HP- are 0.4-0.7x the thesis' simulated ones
(sections 7.2.5, 7.3.2, 7.3.3) while they equal the thesis' own linear closed loop
(``python -m studies.thesis_design``). Each row below changes one thing, in the env or on the
linear model, and prints the rms velocity error of the four directional sets on the
quintic trajectory of their direction (mm/s), next to the nominal env and the thesis. The
analysis is in docs/baselines.md.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

from baselines import make
from baselines.designs import CONTROLLER_DESIGNS
from svdp_gym.constants import ENV_ID_OF
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.protocol.rollout import evaluate
from svdp_gym.task.sensors import SensorConfig

from .linear_closed_loop import linear_quintic_errors
from .thesis_acceptance import SHORT, SIGN, THESIS, window_slice

SETS = [(family, direction) for family in ("conservative", "high_performance")
        for direction in ("positive", "negative")]

ENV_VARIANTS: dict[str, dict] = {
    "nominal env": {},
    "SA2 velocity estimate, noise-free position (section 8.2)": {
        "sensor_noise": SensorConfig(position_noise_std_m=0.0)},
    "loaded servo: 80 Hz, zeta 0.65 (section 2.2.1)": {
        "params": replace(SvdpParameters(), servo_natural_frequency_rad_s=2.0 * math.pi * 80.0, servo_damping=0.65)},
    "10x steeper Coulomb tanh (0.2 mm/s scale)": {
        "params": replace(SvdpParameters(), coulomb_velocity_scale_m_s=0.2e-3)},
}


def env_errors(kwargs: dict) -> tuple[list[float], list[float]]:
    """Per set: rms velocity error over the window, and over its moving part only (v_ref != 0)."""
    window, moving = [], []
    for family, direction in SETS:
        result = evaluate(make(family, direction), ENV_ID_OF[direction], {"trajectory": "quintic", **kwargs},
                          record_first=True)
        window.append(result.mean()["rms_velocity_error_mm_s"])
        trace = result.episodes[0].trace
        rows = window_slice(ENV_ID_OF[direction], "quintic", len(trace["time_s"]))
        v_ref = trace["reference_velocity_m_s"][rows]
        err = (v_ref - trace["piston_velocity_m_s"][rows])[v_ref != 0.0]
        moving.append(1e3 * float(np.sqrt(np.mean(err ** 2))))
    return window, moving


def linear_errors(key: str = "rms_velocity_error_mm_s", **kwargs) -> list[float]:
    return [linear_quintic_errors(CONTROLLER_DESIGNS[f"{f}_{d}"], **kwargs)[key] for f, d in SETS]


def main(argv: list[str] | None = None) -> int:
    """Print the rms velocity error of the four sets on the quintic under each candidate cause."""
    parser = argparse.ArgumentParser(prog="python -m studies.thesis_deviations", description=__doc__.split("\n\n")[0])
    parser.parse_args(argv)
    rows: list[tuple[str, list[float]]] = [
        ("thesis (nonlinear simulation)", [THESIS[(f, d, "quintic")]["rms_velocity_error_mm_s"] for f, d in SETS])]
    for label, kwargs in ENV_VARIANTS.items():
        window, moving = env_errors(kwargs)
        rows.append((label, window))
        if not kwargs:
            rows.append(("nominal env, rms over the moving part only (no dwell)", moving))
    rows += [
        ("linear model (eq. 5.26, 5.27), 0.8 s quintic blend", linear_errors()),
        ("linear model, 0.5 s quintic blend", linear_errors(blend_s=0.5)),
        ("linear model, 0.8 s cubic blend", linear_errors(smoothstep="cubic")),
        ("linear model, error = v_ref + K_pos e_x - v (velocity-loop input)",
         linear_errors("rms_velocity_loop_input_mm_s")),
    ]
    names = [f"{SHORT[f]}{SIGN[d]}" for f, d in SETS]
    width = max(len(label) for label, _ in rows)
    print(f"{'rms velocity error, quintic, mm/s':<{width}} " + " ".join(f"{n:>7}" for n in names))
    for label, values in rows:
        print(f"{label:<{width}} " + " ".join(f"{v:7.2f}" for v in values))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
