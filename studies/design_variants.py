"""What the chapter 10 design studies share: the conservative set on a plant variant, the
steady-state regime of a direction, and the table files.

A design variant is an :class:`~svdp_gym.plant.parameters.SvdpParameters` with one design
choice changed (the spring check valves' crack pressure, one pump's displacement). The
studies run the thesis' conservative cascade (``baselines.make("conservative", direction)``)
on the thesis quintic and ramp of the direction, on that plant, and read the tracking and the
energy ledger from ``info["episode_metrics"]`` (docs/model.md, section 6.3).
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

import baselines
from svdp_gym.constants import BAR_TO_PA, ENV_ID_OF
from svdp_gym.plant import analysis, compile_model
from svdp_gym.plant import model as md
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.protocol.rollout import evaluate, format_table

DIRECTIONS = ("positive", "negative")
TRAJECTORIES = ("quintic", "ramp")

EPISODE_METRICS = (
    "rms_velocity_error_mm_s",
    "max_limit_excess_bar",
    "hydraulic_energy_j",
    "spring_check_valve_energy_j",
    "valve_throttled_energy_j",
    "relief_throttled_energy_j",
    "piston_work_j",
)
"""The ``episode_metrics`` entries a study keeps of each episode (docs/model.md, section 6.3)."""


def _checked_choice(name: str, values: Sequence[str], accepted: Sequence[str]) -> tuple[str, ...]:
    if isinstance(values, str) or not values or any(v not in accepted for v in values):
        raise ValueError(f"{name} must be a non-empty sequence of {list(accepted)}, got {values!r}")
    return tuple(values)


def conservative_episodes(params: SvdpParameters, directions: Sequence[str] = DIRECTIONS,
                          trajectories: Sequence[str] = TRAJECTORIES) -> dict[str, float]:
    """The conservative set on ``params``: one episode per direction and thesis trajectory.

    Returns ``{f"{direction}_{trajectory}_{metric}": value}`` for every metric of
    :data:`EPISODE_METRICS` (ideal sensors, no randomisation, seed 0: deterministic).
    """
    if not isinstance(params, SvdpParameters):
        raise TypeError(f"params must be SvdpParameters, got {type(params).__name__}")
    out: dict[str, float] = {}
    for direction in _checked_choice("directions", directions, DIRECTIONS):
        for trajectory in _checked_choice("trajectories", trajectories, TRAJECTORIES):
            result = evaluate(baselines.make("conservative", direction), ENV_ID_OF[direction],
                              {"trajectory": trajectory, "params": params})
            metrics = result.mean()
            for name in EPISODE_METRICS:
                out[f"{direction}_{trajectory}_{name}"] = float(metrics.get(name, math.nan))
    return out


@dataclass(frozen=True)
class DirectionSteadyState:
    """The equilibrium the plant settles in with both valves shut at a constant servo speed
    (position frozen), and which limit holds it there."""

    p_piston_bar: float
    p_rod_bar: float
    velocity_mm_s: float
    regime: str
    """"floor": the pressures fell until a spring check valve holds the emptied side at its
    crack pressure; "relief": they climbed until a relief valve passes the pumps' imbalance;
    "leakage": they climbed until the line leakage balances it, below the relief settings."""
    weighted_ratio: float
    """D_r eta_rv / (alpha D_p eta_pv) at the equilibrium: the displacement ratio over the area
    ratio weighted by the volumetric efficiencies there (eq. 3.24 with eta). In the positive
    direction above 1 empties the circuit, in the negative one above 1 fills it (section 3.1)."""


REGIME_MARGIN_PA = 1.0 * BAR_TO_PA
"""Within 1 bar of a crack pressure or a relief setting a chamber counts as held by that valve."""


def direction_steady_state(params: SvdpParameters, position_m: float, servo_speed_rad_s: float) -> DirectionSteadyState:
    """Steady state of one direction with the valves shut (``analysis.steady_state``)."""
    model = compile_model(params)
    op = analysis.steady_state(position_m, servo_speed_rad_s, model=model)
    alg = np.empty(md.N_ALGEBRAIC)
    md.algebraic_into(op.state, op.inputs, model.vector, model.arrays, alg)
    weighted = (params.displacement_rod_m3_rev * alg[md.A_ER]) / (
        params.area_ratio * params.displacement_piston_m3_rev * alg[md.A_EP])
    p_p, p_r = op.state[md.X_PP], op.state[md.X_PR]
    floor = params.tank_pressure_pa + params.spring_check_valve_crack_pa
    if min(p_p, p_r) <= floor + REGIME_MARGIN_PA:
        regime = "floor"
    elif p_p >= params.prv_crack_piston_pa - REGIME_MARGIN_PA or p_r >= params.prv_crack_rod_pa - REGIME_MARGIN_PA:
        regime = "relief"
    else:
        regime = "leakage"
    return DirectionSteadyState(p_piston_bar=p_p / BAR_TO_PA, p_rod_bar=p_r / BAR_TO_PA,
                                velocity_mm_s=1e3 * op.piston_velocity_m_s, regime=regime,
                                weighted_ratio=float(weighted))


def write_tables(rows: list[dict], column_groups: list[list[tuple[str, str]]], out_dir: Path, stem: str,
                 floatfmt: dict[str, str], preamble: str = "") -> str:
    """Write ``rows`` as ``stem``.md (``preamble``, then one Markdown table per column group),
    .csv and .json (every key of every row) under ``out_dir``; returns the Markdown tables."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = "\n\n".join(format_table(rows, columns, floatfmt) for columns in column_groups)
    (out_dir / f"{stem}.md").write_text((preamble + "\n\n" if preamble else "") + table + "\n")
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    with open(out_dir / f"{stem}.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    plain = [{k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()} for row in rows]
    (out_dir / f"{stem}.json").write_text(json.dumps(plain, indent=1) + "\n")
    return table


def new_figure(n_rows: int, n_cols: int, size: tuple[float, float]):
    """A bare matplotlib Figure with its Agg canvas (no pyplot state) and its axes array."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig, np.atleast_2d(fig.subplots(n_rows, n_cols, squeeze=False))
