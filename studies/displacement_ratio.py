"""Thesis section 10.2.1: the displacement ratio delta against the area ratio alpha.

delta = D_r / D_p is swept through alpha = A_r / A_p by changing the rod-side pump's
displacement D_r (D_p, the areas and both pumps' efficiency maps stay). For each delta / alpha
this computes, per direction, the equilibrium the plant settles in with both valves shut at
the critical operating point (650 mm, +-2500 rpm, section 5.2): with delta > alpha the
pressures fall at positive velocity (to the spring check valves' floor) and climb at negative
velocity (to the relief valves); with delta < alpha the reverse (section 10.2.1's two
configurations). What decides is the ratio weighted by the pumps' volumetric efficiencies,
reported beside it. Then the conservative set's tracking and energy on the thesis quintic and
ramp in both directions, on the same plant.

    python -m studies.displacement_ratio                      # delta/alpha 0.90 ... 1.10
    python -m studies.displacement_ratio --ratios 0.95 1.05 --skip-tracking
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Sequence

import numpy as np

from svdp_gym.constants import PRESSURE_LIMIT_BAR, RPM_TO_RAD_S
from svdp_gym.plant.parameters import NOMINAL, PARAMETER_RANGES, SvdpParameters

from .design_variants import (DIRECTIONS, TRAJECTORIES, conservative_episodes, direction_steady_state, new_figure,
                              write_tables)
from .linear_plants import CRITICAL_POSITION_M, CRITICAL_SERVO_SPEED_RAD_S

NOMINAL_RATIO = NOMINAL.displacement_rod_m3_rev / (NOMINAL.area_ratio * NOMINAL.displacement_piston_m3_rev)
"""delta / alpha of the test setup, 1.05 (eq. 3.24)."""
DEFAULT_RATIOS = (0.90, 0.95, 1.00, 1.02, 1.05, 1.10)
RATIO_RANGE = (0.5, 2.0)
"""Accepted delta / alpha: a pump of half to twice the matched displacement."""
CM3 = 1e-6


def ratio_variant(ratio: float, base: SvdpParameters = NOMINAL) -> SvdpParameters:
    """``base`` with the rod-side pump's displacement D_r = ratio * alpha * D_p."""
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float, np.number)):
        raise TypeError(f"ratio must be a real number (delta / alpha), got {type(ratio).__name__}")
    low, high = RATIO_RANGE
    if not low <= ratio <= high:
        raise ValueError(f"ratio (delta / alpha) must be in [{low:g}, {high:g}], got {ratio!r}")
    displacement = float(ratio) * base.area_ratio * base.displacement_piston_m3_rev
    low_d, high_d = PARAMETER_RANGES["displacement_rod_m3_rev"]
    if not low_d <= displacement <= high_d:
        raise ValueError(f"ratio={ratio!r} gives displacement_rod_m3_rev={displacement:.4g}, outside "
                         f"[{low_d:.4g}, {high_d:.4g}] m^3/rev")
    return dataclasses.replace(base, displacement_rod_m3_rev=displacement)


def ratio_row(ratio: float, servo_speed_rad_s: float = CRITICAL_SERVO_SPEED_RAD_S,
              position_m: float = CRITICAL_POSITION_M) -> dict:
    """The valve-shut equilibria of both directions at one delta / alpha."""
    if not servo_speed_rad_s > 0.0:
        raise ValueError(f"servo_speed_rad_s must be > 0 (the magnitude of both directions' speed), got {servo_speed_rad_s!r}")
    params = ratio_variant(ratio)
    row: dict = {"delta_over_alpha": float(ratio), "displacement_rod_cm3": params.displacement_rod_m3_rev / CM3}
    for direction, sign in (("positive", 1.0), ("negative", -1.0)):
        steady = direction_steady_state(params, position_m, sign * servo_speed_rad_s)
        row.update({f"{direction}_{key}": value for key, value in dataclasses.asdict(steady).items()})
        row[f"{direction}_lowest_p_bar"] = min(steady.p_piston_bar, steady.p_rod_bar)
    return row


def sweep(ratios: Sequence[float] = DEFAULT_RATIOS, tracking: bool = True,
          servo_speed_rad_s: float = CRITICAL_SERVO_SPEED_RAD_S, directions: Sequence[str] = DIRECTIONS,
          trajectories: Sequence[str] = TRAJECTORIES) -> list[dict]:
    """One row per delta / alpha: :func:`ratio_row`, and with ``tracking`` the conservative set's
    episodes (``design_variants.conservative_episodes``)."""
    if isinstance(ratios, (str, bytes)) or len(ratios) == 0:
        raise ValueError(f"ratios must be a non-empty sequence of delta / alpha values, got {ratios!r}")
    rows = []
    for ratio in sorted(float(r) for r in ratios):
        row = ratio_row(ratio, servo_speed_rad_s)
        if tracking:
            row.update(conservative_episodes(ratio_variant(ratio), directions, trajectories))
        rows.append(row)
    return rows


def regime_changes(rows: list[dict], direction: str) -> list[tuple[float, float, str, str]]:
    """(ratio below, ratio above, regime below, regime above) wherever ``direction``'s
    equilibrium changes between falling to the floor and climbing."""
    changes = []
    for below, above in zip(rows, rows[1:]):
        a, b = below[f"{direction}_regime"], above[f"{direction}_regime"]
        if (a == "floor") != (b == "floor"):
            changes.append((below["delta_over_alpha"], above["delta_over_alpha"], a, b))
    return changes


def summary(rows: list[dict], servo_speed_rad_s: float) -> str:
    """Where each direction's pressure behaviour reverses, one paragraph."""
    rpm = servo_speed_rad_s / RPM_TO_RAD_S
    parts = [f"Valves shut, {CRITICAL_POSITION_M * 1e3:.0f} mm, +-{rpm:.0f} rpm; nominal delta/alpha = {NOMINAL_RATIO:.3f}."]
    for direction in ("positive", "negative"):
        changes = regime_changes(rows, direction)
        if not changes:
            regimes = sorted({r[f"{direction}_regime"] for r in rows})
            parts.append(f"{direction.capitalize()}: no reversal over the swept ratios ({', '.join(regimes)}).")
        for low, high, a, b in changes:
            parts.append(f"{direction.capitalize()}: {a} at delta/alpha {low:.3f}, {b} at {high:.3f}.")
    return " ".join(parts)


STEADY_COLUMNS = [
    ("delta_over_alpha", "delta/alpha"),
    ("displacement_rod_cm3", "D_r [cm^3]"),
    ("positive_p_piston_bar", "+ p_p [bar]"),
    ("positive_p_rod_bar", "+ p_r [bar]"),
    ("positive_weighted_ratio", "+ eta-weighted"),
    ("positive_regime", "+ held by"),
    ("negative_p_piston_bar", "- p_p [bar]"),
    ("negative_p_rod_bar", "- p_r [bar]"),
    ("negative_weighted_ratio", "- eta-weighted"),
    ("negative_regime", "- held by"),
]
TRACKING_COLUMNS = [
    ("delta_over_alpha", "delta/alpha"),
    ("positive_quintic_rms_velocity_error_mm_s", "+ quintic e_rms [mm/s]"),
    ("positive_ramp_rms_velocity_error_mm_s", "+ ramp e_rms [mm/s]"),
    ("negative_quintic_rms_velocity_error_mm_s", "- quintic e_rms [mm/s]"),
    ("negative_ramp_rms_velocity_error_mm_s", "- ramp e_rms [mm/s]"),
    ("positive_quintic_max_limit_excess_bar", "+ quintic max cost [bar]"),
    ("negative_quintic_max_limit_excess_bar", "- quintic max cost [bar]"),
]
ENERGY_COLUMNS = [
    ("delta_over_alpha", "delta/alpha"),
    ("positive_quintic_hydraulic_energy_j", "+ quintic pump [J]"),
    ("positive_quintic_spring_check_valve_energy_j", "+ spring CV [J]"),
    ("positive_quintic_relief_throttled_energy_j", "+ relief [J]"),
    ("negative_quintic_hydraulic_energy_j", "- quintic pump [J]"),
    ("negative_quintic_spring_check_valve_energy_j", "- spring CV [J]"),
    ("negative_quintic_valve_throttled_energy_j", "- valve [J]"),
    ("negative_quintic_relief_throttled_energy_j", "- relief [J]"),
]
FORMATS = {key: ".2f" for key, _ in STEADY_COLUMNS + TRACKING_COLUMNS}
FORMATS.update({key: ".0f" for key, _ in ENERGY_COLUMNS})
FORMATS.update({"delta_over_alpha": ".3f", "positive_weighted_ratio": ".3f", "negative_weighted_ratio": ".3f"})


def plot(rows: list[dict], path: Path) -> None:
    """Steady chamber pressures per direction, the eta-weighted ratio, tracking and energy."""
    fig, axes = new_figure(2, 2, (12, 8))
    ratios = [r["delta_over_alpha"] for r in rows]
    ax = axes[0, 0]
    for direction, marker in (("positive", "o"), ("negative", "s")):
        ax.semilogy(ratios, [r[f"{direction}_p_piston_bar"] for r in rows], marker + "-", label=f"{direction}: p_p")
        ax.semilogy(ratios, [r[f"{direction}_p_rod_bar"] for r in rows], marker + "--", label=f"{direction}: p_r")
    ax.axhline(PRESSURE_LIMIT_BAR, color="k", lw=0.8, ls=":", label="25 bar")
    ax.set_ylabel("steady chamber pressure, valves shut [bar]")
    ax = axes[0, 1]
    for direction, marker in (("positive", "o"), ("negative", "s")):
        ax.plot(ratios, [r[f"{direction}_weighted_ratio"] for r in rows], marker + "-", label=direction)
    ax.plot(ratios, ratios, "k:", label="delta/alpha")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylabel("D_r eta_rv / (alpha D_p eta_pv)")
    if "positive_quintic_rms_velocity_error_mm_s" in rows[0]:
        for key, style in (("positive_quintic", "o-"), ("positive_ramp", "o--"),
                           ("negative_quintic", "s-"), ("negative_ramp", "s--")):
            axes[1, 0].plot(ratios, [r[f"{key}_rms_velocity_error_mm_s"] for r in rows], style, label=key)
            axes[1, 1].plot(ratios, [r[f"{key}_hydraulic_energy_j"] for r in rows], style, label=f"{key} pump")
    axes[1, 0].set_ylabel("conservative set e_rms [mm/s]")
    axes[1, 1].set_ylabel("pump hydraulic energy [J]")
    for ax in axes.flat:
        ax.axvline(1.0, color="grey", lw=0.8)
        ax.axvline(NOMINAL_RATIO, color="grey", lw=0.8, ls="--")
        ax.set_xlabel("delta / alpha (dashed: the test setup)")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("Displacement ratio against area ratio (thesis section 10.2.1)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ratios", type=float, nargs="+", default=list(DEFAULT_RATIOS), help="delta / alpha values")
    parser.add_argument("--servo-speed-rpm", type=float, default=CRITICAL_SERVO_SPEED_RAD_S / RPM_TO_RAD_S,
                        help="servo speed magnitude of the steady states (both directions)")
    parser.add_argument("--skip-tracking", action="store_true", help="no episodes: the steady states only")
    parser.add_argument("--out", type=Path, default=Path("runs/displacement_ratio"))
    args = parser.parse_args(argv)
    speed = args.servo_speed_rpm * RPM_TO_RAD_S
    rows = sweep(args.ratios, tracking=not args.skip_tracking, servo_speed_rad_s=speed)
    text = summary(rows, speed)
    groups = [STEADY_COLUMNS] + ([] if args.skip_tracking else [TRACKING_COLUMNS, ENERGY_COLUMNS])
    table = write_tables(rows, groups, args.out, "displacement_ratio", FORMATS, preamble=text)
    plot(rows, args.out / "displacement_ratio.png")
    print(table)
    print()
    print(text)
    print(f"wrote {args.out}/displacement_ratio.{{md,csv,json,png}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
