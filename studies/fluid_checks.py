"""The plant's own checks with the air-release fluid option on (docs/lab.md, "Fluid model").

The same checks as for the thesis' fluid, run on ``SvdpParameters(air_release=1)`` next to the
default: plant speed on the closed-loop-like input of ``benchmarks/plant_speed.py``, the
switching-accuracy sweep of ``benchmarks/switching_accuracy.py`` (against the fast integrator
at a fiftieth of its error bounds, ``--reference tight``, or Radau), and the energy ledger's
residuals on the sweep's inputs. It also prints the low chamber's pressure over the two
step tests of section 2.2.3 (appendix B.4), the tests the option's dissolution pressure is
taken from.

    python -m studies.fluid_checks [--repeats 5] [--seeds 0 1 2 3 4] [--reference tight|radau]
    python -m studies.fluid_checks --free-air    # only the free air over the lab quintics

``--free-air`` prints, for the lab preset's quintic tests (seed 0), the mean free air of each
chamber over the evaluation window and at its start, with the fitted parameters and with the
10 % / 5 bar variants of docs/lab.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from svdp_gym import plant as pl
from svdp_gym.plant import analysis
from svdp_gym.plant.parameters import NOMINAL

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import plant_speed  # noqa: E402  (benchmarks/ is a folder of scripts, not a package)
import switching_accuracy  # noqa: E402

ON = dataclasses.replace(NOMINAL, air_release=1.0)
RPM = math.pi / 30.0
STEP_TESTS = ((0.750, 2250.0, 2.0), (0.620, 1000.0, 5.5))
"""Appendix B.4's step tests (rest position m, step rpm, duration s), as in tests/test_plant.py."""


def step_test_pressures() -> None:
    """Percentiles of the lower chamber pressure over the B.4 step tests, thesis fluid."""
    for start_m, rpm, duration_s in STEP_TESTS:
        w = rpm * RPM
        segments = [(0.5, [0.0, 0.0, 0.0]), (duration_s, [-w, 0.0, 0.0]), (duration_s, [w, 0.0, 0.0])]
        states = pl.simulate(pl.rest_state(start_m), analysis.segment_inputs(segments))
        low = np.minimum(states[:, pl.X_PP], states[:, pl.X_PR]) / 1e5
        print(f"B.4 +-{rpm:.0f} rpm: lower chamber 5 / 50 / 95 % percentiles "
              f"{' / '.join(f'{v:.2f}' for v in np.percentile(low, [5, 50, 95]))} bar")


def speed(repeats: int) -> None:
    """Steps per second of the three paths of benchmarks/plant_speed.py, option off and on."""
    for label, params in (("thesis fluid", NOMINAL), ("air release", ON)):
        model = pl.compile_model(params)
        inputs = plant_speed.closed_loop_like_inputs(params)
        x0 = pl.rest_state(0.65, model)
        rows = inputs.tolist()
        plant = pl.SvdpPlant(params)

        def via_simulate():
            pl.simulate(x0, inputs, model)

        def via_advance_period():
            plant.reset(state=x0)
            for a, b, c in rows:
                plant.advance_period(a, b, c)

        via_simulate()
        via_advance_period()
        n = inputs.shape[0]
        print(f"{label:<13} plant.simulate {plant_speed.best_rate(via_simulate, n, repeats):>9.0f} steps/s, "
              f"SvdpPlant.advance_period {plant_speed.best_rate(via_advance_period, n, repeats):>9.0f} steps/s")


def ledger(seeds: tuple[int, ...]) -> None:
    """Largest hydraulic / mechanical ledger residual over the sweep's inputs, option on."""
    worst = [0.0, 0.0]
    runs = 0
    for start_m in switching_accuracy.SWEEP_STARTS_M:
        for period_ms in switching_accuracy.SWEEP_PERIODS_MS:
            for valve in (False, True):
                for seed in seeds:
                    plant = pl.SvdpPlant(ON)
                    plant.reset(position_m=start_m)
                    segments = analysis.bang_bang_segments(period_ms, valve, seed, ON.servo_speed_limit_rad_s, 1.0)
                    for row in analysis.segment_inputs(segments):
                        plant.advance_period(*row)
                    e = dict(zip(pl.ENERGY_NAMES, plant.energy_j.tolist()))
                    hydraulic = e["pump_hydraulic_energy_j"] - sum(
                        v for k, v in e.items() if k not in ("pump_hydraulic_energy_j", "friction_energy_j",
                                                             "end_stop_energy_j", "potential_energy_j",
                                                             "kinetic_energy_j"))
                    mechanical_terms = ("friction_energy_j", "end_stop_energy_j", "potential_energy_j",
                                        "kinetic_energy_j")
                    mechanical = e["piston_work_j"] - sum(e[k] for k in mechanical_terms)
                    gross = abs(e["piston_work_j"]) + sum(abs(e[k]) for k in mechanical_terms)
                    worst[0] = max(worst[0], abs(hydraulic) / abs(e["pump_hydraulic_energy_j"]))
                    worst[1] = max(worst[1], abs(mechanical) / gross)
                    runs += 1
    print(f"ledger, air release, {runs} sweep runs: hydraulic residual <= {worst[0]:.1e} of the pump energy, "
          f"mechanical <= {worst[1]:.1e} of its gross terms")


FREE_AIR_VARIANTS = {
    "fitted": {},
    "10 %, 5 bar, absorption 5 s": {"air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 5e5},
    "10 %, 5 bar, absorption 30 s": {"air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 5e5,
                                     "air_absorption_time_constant_s": 30.0},
}


def free_air_in_windows() -> None:
    """Mean free air (%) of the piston / rod chamber over each lab quintic's evaluation window."""
    import gymnasium as gym

    import baselines
    from studies.lab_conditions import ENV_ID, TESTS
    from svdp_gym.protocol.rollout import rollout
    from svdp_gym.task.conditions import LAB, lab_env_kwargs

    class Recorder(gym.Wrapper):
        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self.states: list[np.ndarray] = []

        def step(self, action):
            out = self.env.step(action)
            self.states.append(self.env.unwrapped.plant.state.copy())
            return out

    for name, change in FREE_AIR_VARIANTS.items():
        for test in (t for t in TESTS if t.kind == "quintic"):
            env = Recorder(gym.make(ENV_ID[test.direction], trajectory=test.trajectory(),
                                    **{**lab_env_kwargs(), "params": dataclasses.replace(LAB.params(), **change)}))
            result = rollout(baselines.make("conservative", test.direction), env, 0)
            start, stop = env.unwrapped.trajectory.evaluation_window
            window = np.array(env.states)[start - 1:stop - 1]
            mean = 100.0 * window[:, [pl.X_EP, pl.X_ER]].mean(axis=0)
            first = 100.0 * window[0, [pl.X_EP, pl.X_ER]]
            print(f"{name:<29} {test.label:<26} v {result.metrics['rms_velocity_error_mm_s']:5.1f} mm/s, free air "
                  f"piston / rod {mean[0]:.2f} / {mean[1]:.2f} % (window start {first[0]:.2f} / {first[1]:.2f}), "
                  f"mean p_r {window[:, pl.X_PR].mean() / 1e5:.1f} bar")
            env.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.fluid_checks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timing repeats (best of)")
    parser.add_argument("--seeds", type=int, nargs="*", default=list(switching_accuracy.SWEEP_SEEDS))
    parser.add_argument("--reference", choices=("tight", "radau"), default="tight")
    parser.add_argument("--free-air", action="store_true", help="only the free air over the lab quintics")
    args = parser.parse_args(argv)
    began = time.time()
    if args.free_air:
        free_air_in_windows()
        return 0
    step_test_pressures()
    speed(args.repeats)
    ledger(tuple(args.seeds))
    print(f"switching sweep, air release, reference {args.reference}:")
    model = pl.compile_model(ON)
    switching_accuracy.print_sweep(switching_accuracy.sweep(model, tuple(args.seeds), None,
                                                            reference=args.reference), model)
    print(f"({time.time() - began:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
