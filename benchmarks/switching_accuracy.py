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
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from svdp_gym.plant import analysis
from svdp_gym import plant as pl

BAR = 1e5
START_POSITION_M = 0.375
DURATION_S = 1.0
REBOUND_WINDOW_PERIODS = 50
BOUNDS = {"velocity_pct": 1.0, "chamber_bar": 0.2, "pump_side_bar": 0.3}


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
    args = parser.parse_args()
    model = pl.compile_model()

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
            within = (c["velocity_pct"] < BOUNDS["velocity_pct"]
                      and max(c["p_piston_bar"], c["p_rod_bar"]) < BOUNDS["chamber_bar"]
                      and max(c["p_piston_pump_bar"], c["p_rod_pump_bar"]) < BOUNDS["pump_side_bar"]
                      and c["min_pressure_fast_bar"] > -model.params.atmospheric_pressure_pa / BAR)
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
