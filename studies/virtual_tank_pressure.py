"""Thesis section 10.3.1: a higher virtual tank pressure (the spring check valves' crack pressure).

For each crack pressure p_spring this computes

- the minimum steady pressures at positive velocity (table 10.2): the equilibrium at the
  minimum-load position, 750 mm, at a creep velocity, beside the thesis' eq. (10.2) figures;
- the hydro-mechanical mode of G_s+ linearised at +250 rpm (figure 10.2) beside G_s11- at the
  critical negative point (650 mm, -2500 rpm, p_p held at 25 bar; figure 7.25 without damping);
- the conservative set's rms velocity error on the thesis quintic and ramp, both directions;
- the energy the spring check valves take there (the energy ledger, docs/model.md 6.3);

and the crack pressure at which the two directions' natural frequencies meet, if one in the
swept range does. The model has one p_spring for both spring check valves (eq. 2.13), and a
valve with another setting keeps the 2.5 bar valve's flow curve shifted along its pressure axis
(``components.spring_check_valve_static_flow``): a stiffer preload on the same valve.

    python -m studies.virtual_tank_pressure                     # 2.5, 5, 10, 15, 20 bar
    python -m studies.virtual_tank_pressure --crack-pressures-bar 2.5 20 --skip-tracking
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy import optimize, signal

from baselines.designs import PRESSURE_REFERENCE_PA
from svdp_gym.constants import BAR_TO_PA, RPM_TO_RAD_S
from svdp_gym.plant import analysis, compile_model
from svdp_gym.plant.parameters import NOMINAL, PARAMETER_RANGES, SvdpParameters

from .design_variants import DIRECTIONS, TRAJECTORIES, conservative_episodes, new_figure, write_tables
from .linear_plants import CRITICAL_POSITION_M, CRITICAL_SERVO_SPEED_RAD_S

THESIS_MINIMUM_P_PISTON_BAR = {2.5: 0.93, 5.0: 2.18, 10.0: 4.68, 20.0: 9.68}
"""Table 10.2: minimum steady p_p at positive velocity per rod-side crack pressure (bar)."""
THESIS_G_S11_MINUS = ((5.05,), (1.0, 23.14, 7085.0))
"""G_s11- of eq. (7.8) (= eq. 5.27), the curve of figure 7.25 without active damping."""
MINIMUM_LOAD_POSITION_M = 0.750
"""Section 10.3.1: the load is smallest at 750 mm (gravity plus Coulomb friction -200 N)."""
CREEP_VELOCITY_M_S = 0.010
"""Velocity of our table 10.2 equilibrium. The thesis takes F_L at v -> 0+ with the full
Coulomb force; our Coulomb term is F_c tanh(v / 2 mm/s), 99.99 % developed at 10 mm/s, where
the viscous term adds B_v+ v / A_p = 0.16 bar to p_p."""
LINEARISATION_SERVO_SPEED_RAD_S = 250.0 * RPM_TO_RAD_S
"""Figure 10.2: G_s+ at 250 rpm, the lowest speed with pump data (section 5.2)."""
DEFAULT_CRACK_PRESSURES_BAR = (2.5, 5.0, 10.0, 15.0, 20.0)
CRACK_RANGE_BAR = tuple(v / BAR_TO_PA for v in PARAMETER_RANGES["spring_check_valve_crack_pa"])


def crack_variant(crack_pressure_bar: float, base: SvdpParameters = NOMINAL) -> SvdpParameters:
    """``base`` with both spring check valves set to ``crack_pressure_bar``."""
    if isinstance(crack_pressure_bar, bool) or not isinstance(crack_pressure_bar, (int, float, np.number)):
        raise TypeError(f"crack_pressure_bar must be a real number, got {type(crack_pressure_bar).__name__}")
    low, high = CRACK_RANGE_BAR
    if not low < crack_pressure_bar <= high:
        raise ValueError(f"crack_pressure_bar must be in ({low:g}, {high:g}] bar, got {crack_pressure_bar!r}")
    return dataclasses.replace(base, spring_check_valve_crack_pa=float(crack_pressure_bar) * BAR_TO_PA)


def minimum_pressures(params: SvdpParameters) -> analysis.OperatingPoint:
    """Table 10.2's operating point: steady creep at the minimum-load position."""
    return analysis.steady_state_at_velocity(MINIMUM_LOAD_POSITION_M, CREEP_VELOCITY_M_S, model=compile_model(params))


def positive_plant(params: SvdpParameters) -> analysis.LinearModel:
    """G_s+ of figure 10.2: valves shut, +250 rpm, at the critical position 650 mm (section 5.2)."""
    model = compile_model(params)
    op = analysis.steady_state(CRITICAL_POSITION_M, LINEARISATION_SERVO_SPEED_RAD_S, model=model)
    return analysis.linearize(op, model).simplified()


def negative_plant(params: SvdpParameters) -> analysis.LinearModel:
    """G_s- at the critical negative point, linearised as chapter 5 does
    (``studies.linear_plants.plant_linearisation``): -2500 rpm, p_p held at 25 bar, the valve's
    gain taken at 35 % opening, the pump slope read with |omega|."""
    model = compile_model(params)
    op = analysis.pressure_controlled_steady_state(CRITICAL_POSITION_M, -CRITICAL_SERVO_SPEED_RAD_S,
                                                   PRESSURE_REFERENCE_PA, model=model)
    return analysis.linearize(op, model, spool_for_gain=0.35, pump_slope="speed_magnitude").simplified()


def mode_of(transfer: tuple) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping of the lowest complex pole pair of ``(num, den)``."""
    poles = np.roots(transfer[1])
    pair = poles[poles.imag > 1e-9]
    pole = pair[np.argmin(np.abs(pair))]
    return float(abs(pole)), float(-pole.real / abs(pole))


def pressure_row(crack_pressure_bar: float) -> dict[str, float]:
    """Table 10.2 and figure 10.2 at one crack pressure (no episodes)."""
    params = crack_variant(crack_pressure_bar)
    creep = minimum_pressures(params)
    w_plus, z_plus = positive_plant(params).hydromechanical_mode()
    w_minus, z_minus = negative_plant(params).hydromechanical_mode()
    return {
        "crack_pressure_bar": float(crack_pressure_bar),
        "thesis_min_p_piston_bar": THESIS_MINIMUM_P_PISTON_BAR.get(float(crack_pressure_bar), math.nan),
        "min_p_piston_bar": creep.p_piston_bar,
        "min_p_rod_bar": creep.p_rod_bar,
        "creep_servo_speed_rpm": float(creep.inputs[0] / RPM_TO_RAD_S),
        "positive_natural_frequency_rad_s": w_plus,
        "positive_damping": z_plus,
        "negative_natural_frequency_rad_s": w_minus,
        "negative_damping": z_minus,
    }


def sweep(crack_pressures_bar: Sequence[float] = DEFAULT_CRACK_PRESSURES_BAR, tracking: bool = True,
          directions: Sequence[str] = DIRECTIONS, trajectories: Sequence[str] = TRAJECTORIES) -> list[dict]:
    """One row per crack pressure: :func:`pressure_row`, and with ``tracking`` the conservative
    set's episodes (``design_variants.conservative_episodes``) plus each episode's spring
    check-valve share of the pump energy (``*_spring_check_share``)."""
    if isinstance(crack_pressures_bar, (str, bytes)) or len(crack_pressures_bar) == 0:
        raise ValueError(f"crack_pressures_bar must be a non-empty sequence of bar values, got {crack_pressures_bar!r}")
    rows = []
    for crack in sorted(float(c) for c in crack_pressures_bar):
        row = pressure_row(crack)
        if tracking:
            episodes = conservative_episodes(crack_variant(crack), directions, trajectories)
            row.update(episodes)
            for direction in directions:
                for trajectory in trajectories:
                    key = f"{direction}_{trajectory}"
                    row[f"{key}_spring_check_share"] = (episodes[f"{key}_spring_check_valve_energy_j"]
                                                        / episodes[f"{key}_hydraulic_energy_j"])
        rows.append(row)
    return rows


def frequency_gap(crack_pressure_bar: float) -> float:
    """omega_n of G_s+ minus omega_n of G_s11- (rad/s) at one crack pressure."""
    params = crack_variant(crack_pressure_bar)
    return positive_plant(params).hydromechanical_mode()[0] - negative_plant(params).hydromechanical_mode()[0]


def matching_crack_pressure(rows: list[dict], xtol_bar: float = 0.05) -> float | None:
    """The crack pressure between two swept ones where G_s+ and G_s11- have the same natural
    frequency (Brent's method on :func:`frequency_gap`), or None if the gap keeps its sign."""
    gaps = [(r["crack_pressure_bar"], r["positive_natural_frequency_rad_s"] - r["negative_natural_frequency_rad_s"])
            for r in rows]
    for (low, gap_low), (high, gap_high) in zip(gaps, gaps[1:]):
        if gap_low == 0.0:
            return low
        if gap_low * gap_high < 0.0:
            return float(optimize.brentq(frequency_gap, low, high, xtol=xtol_bar))
    return gaps[-1][0] if gaps[-1][1] == 0.0 else None


COLUMNS = [
    ("crack_pressure_bar", "p_spring [bar]"),
    ("thesis_min_p_piston_bar", "thesis min p_p [bar]"),
    ("min_p_piston_bar", "min p_p [bar]"),
    ("min_p_rod_bar", "min p_r [bar]"),
    ("positive_natural_frequency_rad_s", "G_s+ w_n [rad/s]"),
    ("positive_damping", "G_s+ zeta"),
    ("negative_natural_frequency_rad_s", "G_s11- w_n [rad/s]"),
]
TRACKING_COLUMNS = [
    ("positive_quintic_rms_velocity_error_mm_s", "+ quintic e_rms [mm/s]"),
    ("positive_ramp_rms_velocity_error_mm_s", "+ ramp e_rms [mm/s]"),
    ("negative_quintic_rms_velocity_error_mm_s", "- quintic e_rms [mm/s]"),
    ("negative_ramp_rms_velocity_error_mm_s", "- ramp e_rms [mm/s]"),
    ("positive_quintic_spring_check_valve_energy_j", "+ quintic spring CV [J]"),
    ("positive_quintic_spring_check_share", "of pump"),
    ("negative_quintic_spring_check_valve_energy_j", "- quintic spring CV [J]"),
    ("negative_quintic_spring_check_share", "of pump"),
]
FORMATS = {key: ".2f" for key, _ in COLUMNS + TRACKING_COLUMNS}
FORMATS.update({"crack_pressure_bar": ".1f", "positive_damping": ".3f", "positive_natural_frequency_rad_s": ".1f",
                "negative_natural_frequency_rad_s": ".1f", "positive_quintic_spring_check_share": ".1%",
                "negative_quintic_spring_check_share": ".1%", "positive_quintic_spring_check_valve_energy_j": ".0f",
                "negative_quintic_spring_check_valve_energy_j": ".0f"})


def summary(rows: list[dict], match_bar: float | None) -> str:
    """The answer to section 10.3.1's question, one paragraph."""
    thesis_w, thesis_z = mode_of(THESIS_G_S11_MINUS)
    last = rows[-1]
    ratio = last["positive_natural_frequency_rad_s"] / last["negative_natural_frequency_rad_s"]
    head = (f"G_s11- (thesis eq. 7.8): w_n {thesis_w:.1f} rad/s, zeta {thesis_z:.3f}; ours at p_spring "
            f"{last['crack_pressure_bar']:g} bar: w_n {last['negative_natural_frequency_rad_s']:.1f} rad/s, "
            f"zeta {last['negative_damping']:.3f}.")
    if match_bar is not None:
        return f"{head} The natural frequencies of G_s+ (250 rpm) and G_s11- meet at p_spring = {match_bar:.2f} bar."
    side = "below" if ratio < 1.0 else "above"
    return (f"{head} G_s+ (250 rpm) stays {side} G_s11- over the swept range: at {last['crack_pressure_bar']:g} bar "
            f"it is at {ratio:.1%} of it; no crack pressure from {rows[0]['crack_pressure_bar']:g} to "
            f"{last['crack_pressure_bar']:g} bar matches the two (the model accepts up to {CRACK_RANGE_BAR[1]:g} bar).")


def plot(rows: list[dict], path: Path) -> None:
    """Figure 10.2 (Bode of G_s+ per crack pressure beside G_s11-) and the sweep's trends."""
    fig, axes = new_figure(2, 3, (15, 8))
    w = np.logspace(0, 3, 400)
    cracks = [r["crack_pressure_bar"] for r in rows]
    for i, crack in enumerate(cracks):
        num, den = positive_plant(crack_variant(crack)).transfer_function(0, 0)
        _, h = signal.freqs(num, den, w)
        axes[0, 0].semilogx(w, 20 * np.log10(np.abs(h)), color=f"C{i}", label=f"G_s+ VTP {crack:g} bar")
        axes[0, 1].semilogx(w, np.degrees(np.unwrap(np.angle(h))), color=f"C{i}")
    minus = negative_plant(crack_variant(cracks[0])).transfer_function(0, 0)
    for label, tf, style in (("G_s11- ours", minus, "k-"), ("G_s11- thesis eq. 7.8", THESIS_G_S11_MINUS, "k:")):
        _, h = signal.freqs(tf[0], tf[1], w)
        axes[0, 0].semilogx(w, 20 * np.log10(np.abs(h)), style, label=label)
        axes[0, 1].semilogx(w, np.degrees(np.unwrap(np.angle(h))), style)
    axes[0, 0].set_ylabel("|v / omega_ref| [dB (m/s per rad/s)]")
    axes[0, 1].set_ylabel("phase [deg]")
    for ax in axes[0, :2]:
        ax.set_xlabel("frequency [rad/s]")
    ax = axes[0, 2]
    ax.plot(cracks, [r["min_p_piston_bar"] for r in rows], "o-", label="min p_p, ours")
    ax.plot(cracks, [r["min_p_rod_bar"] for r in rows], "s-", label="min p_r, ours")
    ax.plot(list(THESIS_MINIMUM_P_PISTON_BAR), list(THESIS_MINIMUM_P_PISTON_BAR.values()), "kx", label="table 10.2")
    ax.set_ylabel("pressure [bar]")
    ax = axes[1, 0]
    ax.plot(cracks, [r["positive_natural_frequency_rad_s"] for r in rows], "o-", label="G_s+ (250 rpm)")
    ax.plot(cracks, [r["negative_natural_frequency_rad_s"] for r in rows], "s-", label="G_s11- ours")
    ax.axhline(mode_of(THESIS_G_S11_MINUS)[0], color="k", ls=":", label="G_s11- thesis")
    ax.set_ylabel("natural frequency [rad/s]")
    if "positive_quintic_rms_velocity_error_mm_s" in rows[0]:
        for key, style in (("positive_quintic", "o-"), ("positive_ramp", "o--"),
                           ("negative_quintic", "s-"), ("negative_ramp", "s--")):
            axes[1, 1].plot(cracks, [r[f"{key}_rms_velocity_error_mm_s"] for r in rows], style, label=key)
            axes[1, 2].plot(cracks, [r[f"{key}_spring_check_valve_energy_j"] for r in rows], style, label=key)
    axes[1, 1].set_ylabel("conservative set e_rms [mm/s]")
    axes[1, 2].set_ylabel("spring check valves [J]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in (axes[0, 2], *axes[1]):
        ax.set_xlabel("crack pressure p_spring [bar]")
    fig.suptitle("Virtual tank pressure (thesis section 10.3.1)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--crack-pressures-bar", type=float, nargs="+", default=list(DEFAULT_CRACK_PRESSURES_BAR))
    parser.add_argument("--skip-tracking", action="store_true", help="no episodes: table 10.2 and figure 10.2 only")
    parser.add_argument("--out", type=Path, default=Path("runs/virtual_tank_pressure"))
    args = parser.parse_args(argv)
    rows = sweep(args.crack_pressures_bar, tracking=not args.skip_tracking)
    match = matching_crack_pressure(rows)
    text = summary(rows, match)
    groups = [COLUMNS] + ([] if args.skip_tracking else [COLUMNS[:1] + TRACKING_COLUMNS])
    table = write_tables(rows, groups, args.out, "virtual_tank_pressure", FORMATS, preamble=text)
    plot(rows, args.out / "virtual_tank_pressure.png")
    print(table)
    print()
    print(text)
    print(f"wrote {args.out}/virtual_tank_pressure.{{md,csv,json,png}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
