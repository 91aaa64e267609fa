"""Plant steps per second (one step = one 1 ms control period) on one core.

The input is closed-loop-like: the servo follows the negative quintic trajectory's velocity
as a feed-forward speed (v * A_p / (D_p / 2 pi)) plus a small 7 Hz correction, the
piston-side valve sits near 0.3 with some activity during the negative stroke (pressure
control) and is closed otherwise. Timed three ways, each after a warm-up (numba compile
time excluded), best of ``--repeats``:

- ``plant.simulate``: the whole sequence inside the numba loop (``integrator.run_open_loop``);
- ``SvdpPlant.step``: one Python call per period, with input validation and clipping report;
- ``SvdpPlant.advance_period``: one Python call per period, no checks (the env's hot path).

It also times ``import svdp_gym`` plus the first plant step in a fresh interpreter (numba's
on-disk cache warm after the first run), so the start-up cost is visible.

    taskset -c 0 python benchmarks/plant_speed.py [--repeats 5] [--substeps 1]
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

from svdp_gym import plant as pl
from svdp_gym.plant.parameters import SvdpParameters
from svdp_gym.task.trajectories import quintic

TARGET_STEPS_PER_S = 50_000


def closed_loop_like_inputs(params: SvdpParameters) -> np.ndarray:
    traj = quintic(-1)
    t = traj.time_s
    per_rad = params.displacement_piston_m3_rev / (2.0 * math.pi)
    servo = traj.velocity_m_s * params.piston_area_m2 / per_rad + 15.0 * np.sin(2 * math.pi * 7.0 * t)
    negative = traj.velocity_m_s < -1e-4
    spool = np.where(negative, 0.3 + 0.05 * np.sin(2 * math.pi * 3.0 * t), 0.0)
    limit = params.servo_speed_limit_rad_s
    return np.column_stack([np.clip(servo, -limit, limit), np.clip(spool, 0.0, 1.0), np.zeros_like(t)])


def best_rate(fn, n: int, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return n / best


def startup_seconds() -> float:
    code = ("import time; t = time.perf_counter(); import svdp_gym; from svdp_gym import plant; "
            "p = plant.SvdpPlant(); p.step(100.0, 0.0, 0.0); print(time.perf_counter() - t)")
    env = dict(os.environ)
    run = lambda: subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)  # noqa: E731
    run()  # make sure numba's cache is written
    return min(float(run().stdout.strip()) for _ in range(3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--substeps", type=int, default=pl.DEFAULT_SUBSTEPS)
    args = parser.parse_args()

    params = SvdpParameters()
    model = pl.compile_model(params)
    inputs = closed_loop_like_inputs(params)
    n = inputs.shape[0]
    x0 = pl.rest_state(0.65, model)
    rows = inputs.tolist()

    def via_simulate():
        pl.simulate(x0, inputs, model, substeps=args.substeps)

    plant = pl.SvdpPlant(params, substeps=args.substeps)

    def via_step():
        plant.reset(state=x0)
        step = plant.step
        for a, b, c in rows:
            step(a, b, c)

    def via_advance_period():
        plant.reset(state=x0)
        advance = plant.advance_period
        for a, b, c in rows:
            advance(a, b, c)

    via_simulate()   # warm-up: compile / load from the numba cache
    via_step()
    states = pl.simulate(x0, inputs, model, substeps=args.substeps)
    assert np.all(np.isfinite(states)), "the benchmark run diverged"

    results = [("plant.simulate (numba loop)", best_rate(via_simulate, n, args.repeats)),
               ("SvdpPlant.step (1 call/ms)", best_rate(via_step, n, args.repeats)),
               ("SvdpPlant.advance_period", best_rate(via_advance_period, n, args.repeats))]
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"SvDP plant speed: {n} periods of 1 ms ({n / 1000:.1f} s simulated, quintic(-1) feed-forward), "
          f"substeps={args.substeps}, best of {args.repeats}, CPUs {cpus}")
    print(f"stroke covered: {1e3 * states[:, pl.X_POS].min():.0f}-{1e3 * states[:, pl.X_POS].max():.0f} mm, "
          f"p_p {states[:, pl.X_PP].min() / 1e5:.1f}-{states[:, pl.X_PP].max() / 1e5:.1f} bar")
    print(f"{'path':<30} {'steps/s':>10} {'us/step':>9} {'real-time x':>12} {'>= 50k/s':>9}")
    for name, rate in results:
        ok = "yes" if rate >= TARGET_STEPS_PER_S else "NO"
        print(f"{name:<30} {rate:>10.0f} {1e6 / rate:>9.1f} {rate / 1000:>12.1f} {ok:>9}")
    print(f"import svdp_gym + first step (fresh interpreter, cache warm): {startup_seconds():.2f} s")


if __name__ == "__main__":
    main()
