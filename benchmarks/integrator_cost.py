"""What the adaptive integrator spends per 1 ms control period, by kind of input.

For each input and ``substeps`` (the longest step is 1 ms / substeps): accepted and rejected
steps, Jacobians and LU factorisations per period (``SvdpPlant.workspace.counters``), and
``plant.simulate``'s rate in periods per second of CPU time (``time.process_time``, median of
``--repeats``), which a shared machine does not inflate the way it does wall-clock time.

Inputs: the closed-loop-like sequence of ``benchmarks/plant_speed.py``; uniformly random
servo and valve references every period (what a random agent sends); bang-bang servo commands
(+-3000 rpm) with the valve toggled, switching every 1, 5 and 20 ms.

    taskset -c 0 python benchmarks/integrator_cost.py [--repeats 3] [--substeps 1 2]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from svdp_gym import plant as pl
from svdp_gym.plant.parameters import SvdpParameters

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plant_speed import closed_loop_like_inputs  # noqa: E402
from switching_accuracy import bang_bang_segments, inputs_of  # noqa: E402


def input_sets(model: pl.PlantModel) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{name: (start state, inputs)}."""
    params = model.params
    limit = params.servo_speed_limit_rad_s
    rng = np.random.default_rng(0)
    n = 10000
    uniform = np.column_stack([rng.uniform(-limit, limit, n), rng.uniform(0.0, 1.0, n), np.zeros(n)])
    sets = {"closed-loop-like (plant_speed)": (pl.rest_state(0.65, model), closed_loop_like_inputs(params)),
            "uniform random every 1 ms": (pl.rest_state(0.43, model), uniform)}
    for period_ms in (1, 5, 20):
        segments = bang_bang_segments(period_ms, True, 0, model, duration_s=5.0)
        sets[f"bang-bang {period_ms} ms, valve toggled"] = (pl.rest_state(0.375, model), inputs_of(segments))
    return sets


def counters(model: pl.PlantModel, x0: np.ndarray, inputs: np.ndarray, substeps: int) -> dict[str, float]:
    """The integrator's counters per period over the run."""
    plant = pl.SvdpPlant(model.params, substeps=substeps)
    plant.reset(state=x0)
    for row in inputs.tolist():
        if not plant.advance_period(*row):
            raise RuntimeError("the run stopped being finite")
    return {k: v / len(inputs) for k, v in plant.workspace.counters.items()}


def cpu_rate(model: pl.PlantModel, x0: np.ndarray, inputs: np.ndarray, substeps: int, repeats: int) -> float:
    pl.simulate(x0, inputs[:10], model, substeps=substeps)
    times = []
    for _ in range(repeats):
        start = time.process_time()
        pl.simulate(x0, inputs, model, substeps=substeps)
        times.append(time.process_time() - start)
    return len(inputs) / statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--substeps", type=int, nargs="*", default=[1, 2])
    args = parser.parse_args()
    model = pl.compile_model(SvdpParameters())
    print(f"{'input':34s} {'substeps':>8s} {'accepted':>9s} {'rejected':>9s} {'Jacobians':>10s} {'LU':>6s}"
          f" {'periods/s CPU':>14s}")
    for name, (x0, inputs) in input_sets(model).items():
        for substeps in args.substeps:
            c = counters(model, x0, inputs, substeps)
            rate = cpu_rate(model, x0, inputs, substeps, args.repeats)
            print(f"{name:34s} {substeps:>8d} {c['accepted_steps']:>9.2f} {c['rejected_steps']:>9.2f}"
                  f" {c['jacobians']:>10.2f} {c['factorisations']:>6.2f} {rate:>14.0f}", flush=True)
    print("per 1 ms period; rates of plant.simulate in periods per CPU second")


if __name__ == "__main__":
    main()
