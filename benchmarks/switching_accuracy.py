"""Accuracy of the 1 kHz integrator on switching inputs, the inputs an RL agent gives.

Bang-bang servo commands (+-3000 rpm, a random sign every switching period T) from rest at
375 mm for 1 s, with the piston-side valve shut throughout or toggled at random between shut
and fully open at each switch, integrated by ``plant.simulate`` and by the Radau reference
(``analysis.reference_open_loop``, rtol 1e-8) on the same right-hand side. For each T the table
gives the rms differences at the 1 ms samples (velocity in % of the reference's peak, chamber
and pump-side pressures in bar; the bounds of appendix B.4 are 1 % and 0.2 bar, the pump-side
volumes are held to 0.3 bar) and the lowest pressure of both runs (absolute vacuum is
-1 bar gauge).

The end-stop rebound is the peak velocity away from the stop within 50 ms of the first
contact, for full-speed runs into the top stop (+3000 rpm from 700 mm) and the bottom stop
(-3000 rpm from 150 mm), valves shut.

    python benchmarks/switching_accuracy.py [--periods-ms 1 2 5 10 20 50] [--seed 0] [--substeps N]

Each Radau reference takes 5-120 s; the whole table a few minutes.

``--sweep`` runs inputs nobody tuned for instead: hold times of 2, 7, 13 and 37 ms, seeds 0-4,
valve shut and toggled, from rest at each id's start (100 mm for the positive and full ids,
650 mm for the negative one) and at 375 mm, and prints every case and the worst figure over all
of them. ``--cache DIR`` keeps the Radau references there (keyed by start, inputs and
parameters), so that a second run, or a run of another integrator, costs only the fast runs:

    python benchmarks/switching_accuracy.py --sweep [--seeds 0 1 2 3 4] [--cache /tmp/radau]
        [--reference radau|tight]

On a loaded machine a Radau reference of the sweep takes up to 10 minutes; ``--reference tight``
compares against the fast integrator at a fiftieth of its error bounds instead, which agrees
with Radau to 0.0015 bar and 0.003 % of the peak velocity where both were run.
"""
from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np

from svdp_gym.plant import analysis
from svdp_gym import plant as pl

BAR = 1e5
START_POSITION_M = 0.375
DURATION_S = 1.0
REBOUND_WINDOW_PERIODS = 50
BOUNDS = {"velocity_pct": 1.0, "chamber_bar": 0.2, "pump_side_bar": 0.3}
SWEEP_PERIODS_MS = (2, 7, 13, 37)
SWEEP_STARTS_M = (0.1, 0.375, 0.65)
SWEEP_SEEDS = (0, 1, 2, 3, 4)


def bang_bang_segments(period_ms: int, valve: bool, seed: int, model: pl.PlantModel,
                       duration_s: float = DURATION_S) -> list[tuple[float, np.ndarray]]:
    """:func:`analysis.bang_bang_segments` at the model's servo limit."""
    return analysis.bang_bang_segments(period_ms, valve, seed, model.params.servo_speed_limit_rad_s, duration_s)


inputs_of = analysis.segment_inputs


def rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def compare(fast: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """rms differences of the fast run against the reference, and both runs' lowest pressure."""
    peak = float(np.max(np.abs(ref[:, pl.X_VEL])))
    error = fast - ref
    return {
        "velocity_pct": 100.0 * rms(error[:, pl.X_VEL]) / peak,
        "p_piston_bar": rms(error[:, pl.X_PP]) / BAR,
        "p_rod_bar": rms(error[:, pl.X_PR]) / BAR,
        "p_piston_pump_bar": rms(error[:, pl.X_PPP]) / BAR,
        "p_rod_pump_bar": rms(error[:, pl.X_PRP]) / BAR,
        "min_pressure_fast_bar": float(np.min(fast[:, pl.X_PP:pl.X_PRP + 1])) / BAR,
        "min_pressure_ref_bar": float(np.min(ref[:, pl.X_PP:pl.X_PRP + 1])) / BAR,
    }


def switching_run(period_ms: int, valve: bool, seed: int, model: pl.PlantModel,
                  substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(fast states, reference states), one row per 1 ms period."""
    segments = bang_bang_segments(period_ms, valve, seed, model)
    x0 = pl.rest_state(START_POSITION_M, model)
    kwargs = {} if substeps is None else {"substeps": substeps}
    fast = pl.simulate(x0, inputs_of(segments), model, **kwargs)
    _, ref = analysis.reference_open_loop(x0, segments, model)
    return fast, ref


TIGHT_TOLERANCE_SCALE = 0.02


def reference_states(x0: np.ndarray, segments: list[tuple[float, np.ndarray]], model: pl.PlantModel,
                     reference: str) -> np.ndarray:
    """"radau": :func:`analysis.reference_open_loop`; "tight": the fast integrator with error
    bounds a fiftieth of the plant's (within 0.003 % of the peak velocity, 0.001 bar in the
    chambers and 0.0015 bar on the pump side of Radau on the sweep's six 2 ms runs from 100 mm,
    seeds 0-2), some 100 times faster than Radau."""
    if reference == "tight":
        return pl.simulate(x0, inputs_of(segments), model, tolerance_scale=TIGHT_TOLERANCE_SCALE)
    return analysis.reference_open_loop(x0, segments, model)[1]


def cached_reference(x0: np.ndarray, segments: list[tuple[float, np.ndarray]], model: pl.PlantModel,
                     cache: Path | None, reference: str = "radau") -> np.ndarray:
    """:func:`reference_states`, read from / written to ``cache``."""
    if cache is None:
        return reference_states(x0, segments, model, reference)
    digest = hashlib.sha1()
    for part in (np.asarray(x0, dtype=np.float64), inputs_of(segments), model.vector):
        digest.update(np.ascontiguousarray(part).tobytes())
    path = cache / f"{reference}_{digest.hexdigest()[:20]}.npy"
    if path.exists():
        return np.load(path)
    ref = reference_states(x0, segments, model, reference)
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, ref)
    return ref


def within_bounds(c: dict[str, float], model: pl.PlantModel) -> bool:
    return (c["velocity_pct"] < BOUNDS["velocity_pct"]
            and max(c["p_piston_bar"], c["p_rod_bar"]) < BOUNDS["chamber_bar"]
            and max(c["p_piston_pump_bar"], c["p_rod_pump_bar"]) < BOUNDS["pump_side_bar"]
            and c["min_pressure_fast_bar"] > -model.params.atmospheric_pressure_pa / BAR)


def sweep(model: pl.PlantModel, seeds: tuple[int, ...], cache: Path | None,
          substeps: int | None = None, reference: str = "radau") -> list[tuple[tuple[int, bool, int, float], dict[str, float]]]:
    """Every (hold time, valve, seed, start) case of the sweep and its :func:`compare` figures."""
    kwargs = {} if substeps is None else {"substeps": substeps}
    rows = []
    for start_m in SWEEP_STARTS_M:
        x0 = pl.rest_state(start_m, model)
        for period_ms in SWEEP_PERIODS_MS:
            for valve in (False, True):
                for seed in seeds:
                    segments = bang_bang_segments(period_ms, valve, seed, model)
                    fast = pl.simulate(x0, inputs_of(segments), model, **kwargs)
                    rows.append(((period_ms, valve, seed, start_m),
                                 compare(fast, cached_reference(x0, segments, model, cache, reference))))
    return rows


def print_sweep(rows: list[tuple[tuple[int, bool, int, float], dict[str, float]]], model: pl.PlantModel) -> None:
    print(f"{'start mm':>8} {'T ms':>5} {'valve':>6} {'seed':>4} {'v % pk':>7} {'p_p bar':>8} {'p_r bar':>8}"
          f" {'p_pP bar':>9} {'p_rP bar':>9} {'min fast':>9} {'min ref':>8} {'within':>7}")
    for (period_ms, valve, seed, start_m), c in rows:
        print(f"{1e3 * start_m:>8.0f} {period_ms:>5} {'toggle' if valve else 'shut':>6} {seed:>4}"
              f" {c['velocity_pct']:>7.3f} {c['p_piston_bar']:>8.3f} {c['p_rod_bar']:>8.3f}"
              f" {c['p_piston_pump_bar']:>9.3f} {c['p_rod_pump_bar']:>9.3f} {c['min_pressure_fast_bar']:>9.3f}"
              f" {c['min_pressure_ref_bar']:>8.3f} {'yes' if within_bounds(c, model) else 'NO':>7}")
    worst = {key: max(c[key] for _, c in rows) for key in ("velocity_pct", "p_piston_bar", "p_rod_bar",
                                                           "p_piston_pump_bar", "p_rod_pump_bar")}
    gap = max(abs(c["min_pressure_fast_bar"] - c["min_pressure_ref_bar"]) for _, c in rows)
    print(f"worst over {len(rows)} runs: velocity {worst['velocity_pct']:.3f} % of peak, chambers "
          f"{max(worst['p_piston_bar'], worst['p_rod_bar']):.3f} bar, pump side "
          f"{max(worst['p_piston_pump_bar'], worst['p_rod_pump_bar']):.3f} bar rms; lowest pressure "
          f"{min(c['min_pressure_fast_bar'] for _, c in rows):.3f} bar (reference "
          f"{min(c['min_pressure_ref_bar'] for _, c in rows):.3f}), largest difference of the minima "
          f"{gap:.3f} bar; {sum(within_bounds(c, model) for _, c in rows)} of {len(rows)} within the bounds")


def slam_segments(direction: int, model: pl.PlantModel) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
    """Rest start and inputs of a full-speed run into the top (+1) or bottom (-1) stop."""
    start_m, duration_s = (0.70, 1.2) if direction > 0 else (0.15, 1.5)
    u = np.array([direction * model.params.servo_speed_limit_rad_s, 0.0, 0.0])
    return pl.rest_state(start_m, model), [(duration_s, u)]


def rebound_m_s(states: np.ndarray, direction: int, stroke_m: float) -> float:
    """Peak velocity away from the stop within the window after the first contact."""
    penetration = np.maximum(-states[:, pl.X_POS], states[:, pl.X_POS] - stroke_m)
    contact = int(np.argmax(penetration > 0.0))
    if penetration[contact] <= 0.0:
        raise RuntimeError("the run never reached the end stop")
    return float(np.max(-direction * states[contact:contact + REBOUND_WINDOW_PERIODS, pl.X_VEL]))


def end_stop_rebounds(model: pl.PlantModel, substeps: int | None = None) -> dict[int, tuple[float, float]]:
    """{direction: (fast rebound, reference rebound)} in m/s."""
    out = {}
    kwargs = {} if substeps is None else {"substeps": substeps}
    for direction in (+1, -1):
        x0, segments = slam_segments(direction, model)
        fast = pl.simulate(x0, inputs_of(segments), model, **kwargs)
        _, ref = analysis.reference_open_loop(x0, segments, model)
        out[direction] = (rebound_m_s(fast, direction, model.params.stroke_m),
                          rebound_m_s(ref, direction, model.params.stroke_m))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--periods-ms", type=int, nargs="*", default=[1, 2, 5, 10, 20, 50])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--substeps", type=int, default=None, help="integrator substeps (default: the plant's)")
    parser.add_argument("--sweep", action="store_true", help="the sweep over hold times, seeds and starts")
    parser.add_argument("--seeds", type=int, nargs="*", default=list(SWEEP_SEEDS), help="seeds of the sweep")
    parser.add_argument("--cache", type=Path, default=None, help="folder for the reference runs")
    parser.add_argument("--reference", choices=("radau", "tight"), default="radau",
                        help="the sweep's reference: Radau rtol 1e-8, or the fast integrator at 1/50 of its bounds")
    args = parser.parse_args()
    model = pl.compile_model()
    if args.sweep:
        against = ("Radau rtol 1e-8" if args.reference == "radau"
                   else f"the fast integrator at {TIGHT_TOLERANCE_SCALE} of its error bounds")
        print(f"bang-bang +-3000 rpm, {DURATION_S:.0f} s from rest; rms error vs {against} at the 1 ms samples")
        print_sweep(sweep(model, tuple(args.seeds), args.cache, args.substeps, args.reference), model)
        return

    print(f"bang-bang +-3000 rpm from rest at {1e3 * START_POSITION_M:.0f} mm, {DURATION_S:.0f} s, seed {args.seed}; "
          "rms error vs Radau rtol 1e-8 at the 1 ms samples")
    print(f"{'T ms':>5} {'valve':>6} {'v % pk':>7} {'p_p bar':>8} {'p_r bar':>8} {'p_pP bar':>9} {'p_rP bar':>9}"
          f" {'min fast':>9} {'min ref':>8} {'within':>7} {'ref s':>6}")
    for period_ms in args.periods_ms:
        for valve in (False, True):
            start = time.perf_counter()
            fast, ref = switching_run(period_ms, valve, args.seed, model, args.substeps)
            seconds = time.perf_counter() - start
            c = compare(fast, ref)
            within = within_bounds(c, model)
            print(f"{period_ms:>5} {'toggle' if valve else 'shut':>6} {c['velocity_pct']:>7.3f}"
                  f" {c['p_piston_bar']:>8.3f}"
                  f" {c['p_rod_bar']:>8.3f} {c['p_piston_pump_bar']:>9.3f} {c['p_rod_pump_bar']:>9.3f}"
                  f" {c['min_pressure_fast_bar']:>9.3f} {c['min_pressure_ref_bar']:>8.3f}"
                  f" {'yes' if within else 'NO':>7} {seconds:>6.0f}", flush=True)
    print(f"bounds: velocity {BOUNDS['velocity_pct']} % of peak, chambers {BOUNDS['chamber_bar']} bar, pump side "
          f"{BOUNDS['pump_side_bar']} bar rms, every pressure above absolute vacuum")
    for direction, (fast, ref) in end_stop_rebounds(model, args.substeps).items():
        name = "top" if direction > 0 else "bottom"
        print(f"end-stop rebound, {name} stop at full speed: {1e3 * fast:.1f} mm/s, Radau {1e3 * ref:.1f} mm/s "
              f"({100 * (fast / ref - 1):+.1f} %)")


if __name__ == "__main__":
    main()
