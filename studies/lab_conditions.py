"""The conservative controllers in the lab preset (``svdp_gym.task.conditions``) next to table 9.3.

For every laboratory test of thesis section 8.3 (controller, trajectory, start) this runs
``baselines.make("conservative", direction)`` through ``svdp_gym.protocol.rollout.rollout`` over
seeds 0..n-1 in: the ideal env, the env with ``sensor_noise=True``, the lab preset, and the
preset with one choice undone at a time (its air-release fluid option among them). Then, on
seed 0 and the six tests with lab figures, the preset with one model parameter changed
(candidate causes of the gap and what the fluid model would need, not a fit). It prints the
markdown tables of docs/lab.md.

    python -m studies.lab_conditions               # 10 seeds, ablations on 3
    python -m studies.lab_conditions --seeds 2 --ablation-seeds 1 --no-sensitivity
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

import gymnasium as gym
import numpy as np

import baselines
from svdp_gym.task import trajectories as tr
from svdp_gym.task.conditions import LAB, lab_env_kwargs
from svdp_gym.constants import ENV_IDS, PRESSURE_LIMIT_BAR
from svdp_gym.plant.parameters import NOMINAL
from svdp_gym.protocol.rollout import format_table, rollout
from svdp_gym.task.sensors import SensorConfig

ENV_ID = {direction: env_id for env_id, direction in ENV_IDS.items()}


@dataclasses.dataclass(frozen=True)
class LabTest:
    """One test of section 8.3 and what the thesis reports for it."""

    label: str
    direction: str
    kind: str
    start: str
    lab_velocity_mm_s: float | None
    lab_position_mm: float | None
    source: str

    def trajectory(self) -> tr.Trajectory:
        sign = 1 if self.direction == "positive" else -1
        build = tr.quintic if self.kind == "quintic" else tr.ramp
        return build(sign, start=self.start)


TESTS = (
    LabTest("cons+ quintic from 100 mm", "positive", "quintic", "100mm", 52.9, 4.95, "8.3.1, fig. 8.3"),
    LabTest("cons+ quintic from 650 mm", "positive", "quintic", "650mm", 19.0, 2.47, "8.3.1, fig. 8.4; table 9.3"),
    LabTest("cons+ ramp from 100 mm", "positive", "ramp", "100mm", 76.0, None, "8.3.1, fig. 8.5"),
    LabTest("cons+ ramp from 650 mm", "positive", "ramp", "650mm", 75.4, None, "table 9.3 (fig. 8.6, see text)"),
    LabTest("cons- quintic from 650 mm", "negative", "quintic", "650mm", 12.4, None, "8.3.2, fig. 8.7; table 9.3"),
    LabTest("cons- ramp from 650 mm", "negative", "ramp", "650mm", 46.1, None, "8.3.2, fig. 8.8; table 9.3"),
    LabTest("cons- quintic from 100 mm", "negative", "quintic", "100mm", None, None, "8.3.2: \"similar\""),
    LabTest("cons- ramp from 100 mm", "negative", "ramp", "100mm", None, None, "8.3.2: \"similar\""),
)


def conditions() -> dict[str, dict]:
    """Env kwargs of every condition compared (the preset, and the preset less one choice)."""
    lab = lab_env_kwargs()
    return {
        "ideal": {},
        "sensor_noise=True": {"sensor_noise": True},
        "lab": lab,
        "lab, constant air (no air release)": {**lab, "params": dataclasses.replace(LAB.params(), air_release=0.0)},
        "lab, unloaded servo": {"sensor_noise": LAB.sensor_config(), "params": dataclasses.replace(
            NOMINAL, air_release=1.0)},
        "lab, no filter (noise for unfiltered 5.8)": {**lab, "sensor_noise": SensorConfig()},
        "lab, filter on the unfiltered-5.8 noise": {
            **lab, "sensor_noise": dataclasses.replace(LAB.sensor_config(), position_noise_std_m=SensorConfig().position_noise_std_m)},
    }


SENSITIVITY = {
    "preset (air release, fitted)": {},
    "constant air 0.5 % (thesis fluid)": {"air_release": 0.0},
    "constant air 2 %": {"air_release": 0.0, "air_content_atm": 0.02},
    "constant air 5 %": {"air_release": 0.0, "air_content_atm": 0.05},
    "release: absorption 30 s": {"air_absorption_time_constant_s": 30.0},
    "release: 5 % below 2.5 bar": {"air_content_low_atm": 0.05},
    "release: 10 % below 2.5 bar": {"air_content_low_atm": 0.10},
    "release: 10 %, dissolved above 5 bar": {"air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 5e5},
    "release: 10 %, above 7 bar": {"air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 7e5},
    "release: 10 %, above 5 bar, absorption 30 s": {"air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 5e5,
                                                    "air_absorption_time_constant_s": 30.0},
    "release: 10 %, above 5 bar, absorption 30 s, release 2 s": {
        "air_content_low_atm": 0.10, "air_dissolution_pressure_pa": 5e5, "air_absorption_time_constant_s": 30.0,
        "air_release_time_constant_s": 2.0},
    "F_c x2": {"coulomb_friction_n": 2.0 * LAB.params().coulomb_friction_n},
    "B_v x0.5": {"viscous_friction_positive_n_s_m": 0.5 * LAB.params().viscous_friction_positive_n_s_m,
                 "viscous_friction_negative_n_s_m": 0.5 * LAB.params().viscous_friction_negative_n_s_m},
    "eta +2 / -2 %": {"efficiency_offset_piston": 0.02, "efficiency_offset_rod": -0.02},
    "eta -2 / +2 %": {"efficiency_offset_piston": -0.02, "efficiency_offset_rod": 0.02},
    "beta_F 10 000 bar": {"oil_bulk_modulus_pa": 1e9},
}
"""Model changes tried on top of the preset: the thesis' constant air content (figure 2.7's
0.5-2 % and past it), the air-release option's parameters past their fit (what the lab's
figures would need), section 2.2.2's friction, section 2.2.3's lower measured damping,
figure 2.14's +-2 % efficiencies and section 2.1.6's unfitted oil stiffness."""


PAIR = ("cons+ quintic from 100 mm", "cons+ quintic from 650 mm")
"""The pair of section 8.3.1's pressure effect (lab 52.9 / 19.0 mm/s)."""


def run(test: LabTest, kwargs: dict, seeds: range) -> dict[str, np.ndarray]:
    """Metrics per seed, plus the trace-based pressure levels of section 8.3."""
    env = gym.make(ENV_ID[test.direction], trajectory=test.trajectory(), **kwargs)
    start, stop = env.unwrapped.trajectory.evaluation_window
    rows = slice(start - 1, stop - 1)  # trace row i holds the state after period i + 1
    out: dict[str, list[float]] = {"v": [], "x": [], "p_low": [], "p_p_held": [], "terminated": []}
    policy = baselines.make("conservative", test.direction)
    for seed in seeds:
        result = rollout(policy, env, seed, record=True)
        trace = result.trace
        p_low = np.minimum(trace["p_piston_bar"], trace["p_rod_bar"])[rows]
        p_p = trace["p_piston_bar"][rows]
        above = np.flatnonzero(p_p >= PRESSURE_LIMIT_BAR)
        out["v"].append(result.metrics["rms_velocity_error_mm_s"])
        out["x"].append(result.metrics["rms_position_error_mm"])
        out["p_low"].append(float(np.mean(p_low)))
        out["p_p_held"].append(float(np.mean(p_p[above[0]:])) if above.size else math.nan)
        out["terminated"].append(float(result.terminated))
    env.close()
    return {k: np.array(v) for k, v in out.items()}


def _spread(values: np.ndarray, digits: int = 1) -> str:
    if values.size == 1:
        return f"{values[0]:.{digits}f}"
    return f"{values.mean():.{digits}f} +- {values.std(ddof=1):.{digits}f} ({values.min():.{digits}f}-{values.max():.{digits}f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.lab_conditions", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds of the noisy conditions (default 10)")
    parser.add_argument("--ablation-seeds", type=int, default=3, help="seeds of the ablations (default 3)")
    parser.add_argument("--no-sensitivity", action="store_true", help="skip the model-parameter table")
    args = parser.parse_args(argv)
    began = time.time()
    results: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    for name, kwargs in conditions().items():
        many = ("lab", "sensor_noise=True", "lab, constant air (no air release)")
        seeds = range(1) if name == "ideal" else range(args.seeds if name in many else args.ablation_seeds)
        for test in TESTS:
            results[(name, test.label)] = run(test, kwargs, seeds)
    rows = []
    for test in TESTS:
        lab = results[("lab", test.label)]
        rows.append({
            "test": test.label, "lab v": "-" if test.lab_velocity_mm_s is None else f"{test.lab_velocity_mm_s:.1f}",
            "preset v": _spread(lab["v"]), "preset/lab": "-" if test.lab_velocity_mm_s is None
            else f"{lab['v'].mean() / test.lab_velocity_mm_s:.2f}",
            "noise v": _spread(results[("sensor_noise=True", test.label)]["v"]),
            "without air release v": _spread(results[("lab, constant air (no air release)", test.label)]["v"]),
            "ideal v": _spread(results[("ideal", test.label)]["v"]),
            "lab x": "-" if test.lab_position_mm is None else f"{test.lab_position_mm:.2f}",
            "preset x": _spread(lab["x"], 2),
            "preset p_low bar": _spread(lab["p_low"]),
            "preset p_p once >= 25 bar": _spread(lab["p_p_held"]) if np.all(np.isfinite(lab["p_p_held"])) else "-",
            "term.": f"{int(lab['terminated'].sum())}/{lab['terminated'].size}",
            "source": test.source,
        })
    columns = [(k, k) for k in rows[0]]
    print(f"seeds: {args.seeds} (lab with and without air release, sensor_noise=True), {args.ablation_seeds} "
          "(ablations), 1 (ideal)\n")
    print(format_table(rows, columns))
    ablation_rows = []
    for test in TESTS:
        row = {"test": test.label}
        for name in conditions():
            row[name] = f"{results[(name, test.label)]['v'].mean():.1f}"
        ablation_rows.append(row)
    print("\nrms velocity error, mean over seeds (mm/s)\n")
    print(format_table(ablation_rows, [(k, k) for k in ablation_rows[0]]))
    if not args.no_sensitivity:
        quintics = [t for t in TESTS if t.lab_velocity_mm_s is not None]
        sensitivity_rows = []
        for name, change in SENSITIVITY.items():
            kwargs = {**lab_env_kwargs(), "params": dataclasses.replace(LAB.params(), **change)}
            row = {"preset with": name}
            velocity = {}
            for test in quintics:
                r = run(test, kwargs, range(1))
                velocity[test.label] = r["v"][0]
                row[test.label] = f"{r['v'][0]:.1f} (p_low {r['p_low'][0]:.1f})"
            row["100 / 650 mm"] = f"{velocity[PAIR[0]] / velocity[PAIR[1]]:.2f}"
            row["within 30 %"] = str(sum(abs(velocity[t.label] / t.lab_velocity_mm_s - 1.0) <= 0.3 for t in quintics))
            sensitivity_rows.append(row)
        lab_row = {"preset with": "lab (table 9.3, section 8.3)"}
        lab_row.update({t.label: f"{t.lab_velocity_mm_s:.1f}" for t in quintics})
        lab_row["100 / 650 mm"] = f"{52.9 / 19.0:.2f}"
        lab_row["within 30 %"] = str(len(quintics))
        sensitivity_rows.append(lab_row)
        print("\nrms velocity error mm/s (mean lowest chamber pressure bar), seed 0\n")
        print(format_table(sensitivity_rows, [(k, k) for k in sensitivity_rows[0]]))
    print(f"\n({time.time() - began:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
