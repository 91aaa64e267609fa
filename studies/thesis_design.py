"""The design figures of chapter 7 (margins, crossovers, bandwidths) of the four controller
sets, on the thesis' plants or the env plant's linearisation, against the published ones.

    python -m studies.thesis_design           # every linear-model figure docs/baselines.md quotes
    python -m studies.thesis_design --plant   # ... and the design figures on the plant's linearisation
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from baselines.designs import CONTROLLER_DESIGNS, ControllerDesign, discretise
from svdp_gym.constants import CONTROL_PERIOD_S
from svdp_gym.task.trajectories import BLEND_TIME_S, HIGH_M, LOW_M, MIDDLE_DWELL_S

from .linear_closed_loop import linear_quintic_errors, tune_anti_windup
from .linear_plants import THESIS_PLANTS, LinearPlant, damped_plant, plant_linearisation
from .transfer_functions import (
    LoopFigures,
    TransferFunction,
    feedback,
    freqresp,
    loop_figures,
    second_order_characteristics,
    series,
)

PUBLISHED_DESIGN_FIGURES: tuple[tuple[str, str, str, float, str, str], ...] = (
    # (design, loop, LoopFigures attribute, published value, kind, thesis source)
    ("conservative_positive", "velocity", "gain_margin_db", 11.0, "gm", "7.1.1, fig. 7.3"),
    ("conservative_positive", "velocity", "phase_margin_deg", 57.6, "pm", "7.1.1, fig. 7.3"),
    ("conservative_positive", "velocity", "bandwidth_rad_s", 18.65, "bw", "7.1.1, table 9.1"),
    ("conservative_positive", "position", "bandwidth_rad_s", 11.54, "bw", "7.1.2, fig. 7.5"),
    ("conservative_negative", "velocity", "gain_margin_db", 10.0, "gm", "7.2.3, fig. 7.14"),
    ("conservative_negative", "velocity", "phase_margin_deg", 58.2, "pm", "7.2.3, fig. 7.14"),
    ("conservative_negative", "velocity", "bandwidth_rad_s", 34.77, "bw", "7.2.3, table 9.1"),
    ("conservative_negative", "position", "gain_margin_db", 10.0, "gm", "7.2.4, fig. 7.16"),
    ("conservative_negative", "position", "phase_margin_deg", 63.4, "pm", "7.2.4, fig. 7.16"),
    ("conservative_negative", "position", "bandwidth_rad_s", 17.34, "bw", "7.2.4"),
    ("conservative_negative", "pressure", "gain_crossover_rad_s", 6.1, "bw", "7.2.2, fig. 7.13"),
    ("conservative_negative", "pressure", "bandwidth_rad_s", 6.2, "bw", "7.2.2"),
    ("high_performance_positive", "velocity", "phase_margin_deg", 52.1, "pm", "7.3.2, fig. 7.22"),
    ("high_performance_positive", "velocity", "gain_crossover_rad_s", 68.9, "bw", "7.3.2, fig. 7.22"),
    ("high_performance_positive", "velocity", "bandwidth_rad_s", 108.6, "bw", "7.3.2, table 9.1"),
    ("high_performance_positive", "position", "gain_crossover_rad_s", 10.9, "bw", "7.3.2"),
    ("high_performance_positive", "position", "bandwidth_rad_s", 13.5, "bw", "7.3.2"),
    ("high_performance_negative", "velocity", "phase_margin_deg", 52.1, "pm", "7.3.3, fig. 7.27"),
    ("high_performance_negative", "velocity", "gain_crossover_rad_s", 111.0, "bw", "7.3.3, fig. 7.27"),
    ("high_performance_negative", "velocity", "bandwidth_rad_s", 174.3, "bw", "7.3.3, table 9.1"),
    ("high_performance_negative", "position", "gain_crossover_rad_s", 17.4, "bw", "7.3.3"),
    ("high_performance_negative", "pressure", "gain_crossover_rad_s", 17.4, "bw", "7.3.3, fig. 7.26"),
)
"""Every margin, crossover and bandwidth chapter 7 prints for the four sets."""

DESIGN_TOLERANCES = {"gm": 1.5, "pm": 5.0, "bw": 0.15}
"""Acceptance band of a design figure against the published one (the "band" column of
``python -m studies.thesis_design``): 1.5 dB (gain margin), 5 deg (phase margin), 15 %
(crossover / bandwidth frequencies). The tests bound the measured deviations more tightly."""


def design_deviation(value: float, published: float, kind: str) -> float:
    """Deviation in the unit of ``DESIGN_TOLERANCES[kind]``: dB, deg, or relative."""
    if kind not in DESIGN_TOLERANCES:
        raise ValueError(f"kind must be one of {sorted(DESIGN_TOLERANCES)}, got {kind!r}")
    return value - published if kind in ("gm", "pm") else value / published - 1.0


def velocity_loop(design: ControllerDesign, plant: TransferFunction | LinearPlant | None = None) -> tuple:
    """Open velocity loop C_v * G_v, with the active damping closed on the plant first."""
    plant = _plant_for(design, plant)
    g = damped_plant(plant, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g11"]
    return series((design.velocity_num, design.velocity_den), g)


def position_loop(design: ControllerDesign, plant: TransferFunction | LinearPlant | None = None) -> tuple:
    """Open position loop K_p * T_v / s (eq. 7.3, 7.12)."""
    t_v = feedback(velocity_loop(design, plant))
    return series(((design.position_gain,), (1.0,)), t_v, ((1.0,), (1.0, 0.0)))


def pressure_loop(design: ControllerDesign, plant: LinearPlant | None = None) -> tuple:
    """Open pressure loop K_pp * G_22 (velocity loop open, damping closed; figures 7.13, 7.26)."""
    plant = _plant_for(design, plant)
    if design.pressure_gain == 0.0 or plant.g22 is None:
        raise ValueError(f"design {design.name!r} has no pressure loop")
    g22 = damped_plant(plant, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g22"]
    return series(((design.pressure_gain,), (1.0,)), g22)


def _plant_for(design: ControllerDesign, plant) -> LinearPlant:
    """The thesis plant of the design's direction, or ``plant`` (a bare TF becomes G_11)."""
    if plant is None:
        return THESIS_PLANTS[design.direction]
    if isinstance(plant, LinearPlant):
        return plant
    base = THESIS_PLANTS[design.direction]
    return LinearPlant(g11=plant, equivalent_mass_kg=base.equivalent_mass_kg,
                       viscous_friction_n_s_m=base.viscous_friction_n_s_m, piston_area_m2=base.piston_area_m2)


@dataclass(frozen=True)
class DesignFigures:
    """The figures chapter 7 quotes for one controller set."""

    velocity: LoopFigures
    position: LoopFigures
    pressure: LoopFigures | None
    damped_natural_frequency_rad_s: float
    damped_damping_ratio: float


def design_figures(design: ControllerDesign | str,
                   plant: LinearPlant | TransferFunction | None = None) -> DesignFigures:
    """Margins and bandwidths of the velocity, position and (if any) pressure loop.

    ``plant`` defaults to the thesis' own model of the design's direction; a bare transfer
    function replaces G_11 only (mechanical data for the damping stay the thesis' ones).
    """
    if isinstance(design, str):
        if design not in CONTROLLER_DESIGNS:
            raise ValueError(f"design must be one of {sorted(CONTROLLER_DESIGNS)}, got {design!r}")
        design = CONTROLLER_DESIGNS[design]
    p = _plant_for(design, plant)
    g = damped_plant(p, design.active_damping_m3_s_pa, design.damping_flow_gain_m3_rad)["g11"]
    wn, zeta = second_order_characteristics(g)
    pressure = None
    if design.pressure_gain != 0.0 and p.g22 is not None:
        pressure = loop_figures(pressure_loop(design, p))
    return DesignFigures(loop_figures(velocity_loop(design, p)), loop_figures(position_loop(design, p)),
                         pressure, wn, zeta)


def discrete_vs_continuous(design: ControllerDesign | str, w: np.ndarray | None = None,
                           sample_time_s: float = CONTROL_PERIOD_S) -> dict[str, np.ndarray]:
    """Relative magnitude error and phase error (deg) of the Tustin velocity controller.

    The discrete response is that of the realisation the controller runs (integrator and
    filter discretised separately, which is exactly the Tustin image of the product).
    """
    if isinstance(design, str):
        design = CONTROLLER_DESIGNS[design]
    if w is None:
        w = np.logspace(-1, 2, 400)
    cont = freqresp((design.velocity_num, design.velocity_den), w)
    z = np.exp(1j * w * sample_time_s)
    parts = discretise(design, sample_time_s)
    disc = parts.proportional + _zresp(parts.filter_tf, z) * _zresp(parts.integrator_tf, z)
    return {
        "w": w,
        "magnitude_ratio_error": np.abs(disc) / np.abs(cont) - 1.0,
        "phase_error_deg": np.degrees(np.angle(disc / cont)),
    }


def _zresp(tf: tuple[np.ndarray, np.ndarray], z: np.ndarray) -> np.ndarray:
    num, den = tf
    return np.polyval(num, z) / np.polyval(den, z)


def _print_design_figures(figures: dict[str, DesignFigures], title: str) -> None:
    print(title)
    print(f"{'set':<27} {'loop':<9} {'figure':<21} {'ours':>8} {'thesis':>8} {'dev':>8}  band  source")
    for name, loop, attr, published, kind, source in PUBLISHED_DESIGN_FIGURES:
        value = getattr(getattr(figures[name], loop), attr)
        dev = design_deviation(value, published, kind)
        dev_s = f"{100 * dev:+7.1f}%" if kind == "bw" else f"{dev:+8.2f}"
        mark = "pass" if abs(dev) <= DESIGN_TOLERANCES[kind] else "FAIL"
        print(f"{name:<27} {loop:<9} {attr:<21} {value:8.2f} {published:8.2f} {dev_s}  {mark}  {source}")
    print("Damped plant (active damping closed): natural frequency rad/s, damping ratio")
    for name, f in figures.items():
        print(f"{name:<27} {f.damped_natural_frequency_rad_s:8.2f} {f.damped_damping_ratio:8.3f}")


def main(argv: list[str] | None = None) -> int:
    """Print the design figures vs chapter 7, the Tustin error and the linear tracking errors."""
    parser = argparse.ArgumentParser(prog="python -m studies.thesis_design", description=main.__doc__)
    parser.add_argument("--plant", action="store_true",
                        help="also compute the design figures on the plant module's own linearisation")
    args = parser.parse_args(argv)
    _print_design_figures({name: design_figures(name) for name in CONTROLLER_DESIGNS},
                          "Design figures on the thesis' plants (eq. 5.26, 5.27) vs chapter 7")
    if args.plant:
        plants = plant_linearisation()
        on_plant = {name: design_figures(name, plants[d.direction]) for name, d in CONTROLLER_DESIGNS.items()}
        _print_design_figures(on_plant, "\nDesign figures on the plant's linearisation (svdp_gym.plant.analysis)")
    print("\nTustin at 1 ms vs continuous C_v below 100 rad/s: max |magnitude error| %, max |phase error| deg")
    for name in CONTROLLER_DESIGNS:
        r = discrete_vs_continuous(name, w=np.logspace(-1, 2, 300))
        print(f"{name:<27} {100 * np.max(np.abs(r['magnitude_ratio_error'])):8.3f} "
              f"{np.max(np.abs(r['phase_error_deg'])):8.3f}")
    print(f"\nLinear closed loop, quintic stroke of {1e3 * (HIGH_M - LOW_M):.0f} mm + {MIDDLE_DWELL_S:.1f} s dwell: "
          "v rms / v max mm/s, x rms mm, x rms / v rms s")
    for blend_s in (0.5, BLEND_TIME_S, 1.0):
        for name, design in CONTROLLER_DESIGNS.items():
            m = linear_quintic_errors(design, blend_s)
            ratio = m["rms_position_error_mm"] / m["rms_velocity_error_mm_s"]
            print(f"T = {blend_s:.1f} s  {name:<27} {m['rms_velocity_error_mm_s']:7.2f} "
                  f"{m['max_velocity_error_mm_s']:6.1f} {m['rms_position_error_mm']:7.3f} {ratio:6.3f}")
    sweep = np.array([0.0, 5e-4, 1e-3, 2e-3, 3e-3, 4e-3])
    print("\nAnti-windup: rms velocity error mm/s over 1.5 s after the saturating ramp step, per K_t")
    print(f"{'set':<27} " + " ".join(f"{kt:>8g}" for kt in sweep) + "   default")
    for name, design in CONTROLLER_DESIGNS.items():
        _, rms = tune_anti_windup(design, sweep)
        print(f"{name:<27} " + " ".join(f"{1e3 * r:8.2f}" for r in rms) + f"   {design.anti_windup_gain:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
