"""The thesis controllers in the SvDP env against the thesis' simulated figures (acceptance table).

    python -m studies.thesis_acceptance                       # full table, runs/baselines/baselines.md + PNGs
    python -m studies.thesis_acceptance --out docs            # refresh docs/baselines.md (tables only) and its PNGs
    python -m studies.thesis_acceptance --quick --out /tmp/x  # the four directional quintic runs only

Every baseline runs the quintic and the ramp trajectory of its direction (conservative /
high-performance + on SvDP-Positive-v0, - on SvDP-Negative-v0; blended and the switched
"full" sets on SvDP-Full-v0). The table gives the env's episode metrics over the
direction's evaluation window next to the thesis' simulated figures (sections 7.1.3, 7.2.5,
7.3.2, 7.3.3; rounded in tables 9.2 / 10.1) with their ratio and a pass mark for the +-30 %
band. A full run also adds the section 8.2 lab finding (``--no-chatter`` skips it): every
directional set on its quintic with and without ``sensor_noise``, and the rms servo-command
chatter the noise causes.

The output folder defaults to ``runs/baselines`` (git-ignored). With ``--out docs`` the
tables are filled in between the markers of the hand-written docs/baselines.md.
"""
from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines import make
from baselines.designs import CONTROLLER_DESIGNS, discretise
from svdp_gym.constants import ENV_ID_OF, PRESSURE_LIMIT_BAR
from svdp_gym.protocol.rollout import RAD_S_TO_RPM, EvaluationResult, evaluate, format_table, plot_run
from svdp_gym.task.sensors import SA2Differentiator, SensorConfig

TOLERANCE = 0.30
"""Acceptance band against the thesis' simulated figures: |ours / thesis - 1| <= 30 %."""

DEFAULT_OUT = Path("runs") / "baselines"
"""Where a plain ``python -m studies.thesis_acceptance`` writes (git-ignored, never a tracked file)."""

# Thesis' simulated figures on the nonlinear model, (family, direction, trajectory) -> {metric key: value}:
# cons+ section 7.1.3 (figures 7.7, 7.8), cons- section 7.2.5 (figures 7.17, 7.18),
# HP+ section 7.3.2 (figures 7.23, 7.24), HP- section 7.3.3 (figure 7.28; the ramp is
# "not given": section 7.3.2 only says it saturates likewise). Tables 9.2 / 10.1 repeat the
# quintic velocity figures rounded (15.4, 8.0, 2.5, 1.3 mm/s).
THESIS: dict[tuple[str, str, str], dict[str, float]] = {
    ("conservative", "positive", "quintic"): {"rms_velocity_error_mm_s": 15.44, "max_velocity_error_mm_s": 38.0,
                                              "rms_position_error_mm": 2.68},
    ("conservative", "positive", "ramp"): {"rms_velocity_error_mm_s": 47.5, "rms_position_error_mm": 5.57},
    ("conservative", "negative", "quintic"): {"rms_velocity_error_mm_s": 8.00, "rms_position_error_mm": 0.97,
                                              "rms_p_piston_error_to_25bar_bar": 3.73},
    ("conservative", "negative", "ramp"): {"rms_velocity_error_mm_s": 34.59, "rms_position_error_mm": 2.46,
                                           "rms_p_piston_error_to_25bar_bar": 3.83},
    ("high_performance", "positive", "quintic"): {"rms_velocity_error_mm_s": 2.45, "rms_position_error_mm": 0.19},
    ("high_performance", "positive", "ramp"): {"rms_velocity_error_mm_s": 15.18, "rms_position_error_mm": 0.70},
    ("high_performance", "negative", "quintic"): {"rms_velocity_error_mm_s": 1.27, "max_velocity_error_mm_s": 4.0,
                                                  "rms_position_error_mm": 0.07},
}

SHORT = {"conservative": "cons", "high_performance": "HP", "blended": "blended"}
SIGN = {"positive": "+", "negative": "-", "full": " full"}


@dataclass(frozen=True)
class Run:
    family: str
    direction: str
    trajectory: str

    @property
    def label(self) -> str:
        return f"{SHORT[self.family]}{SIGN[self.direction]}"

    @property
    def env_id(self) -> str:
        return ENV_ID_OF[self.direction]

    @property
    def slug(self) -> str:
        return f"{self.family}_{self.direction}_{self.trajectory}"


def runs(quick: bool = False) -> list[Run]:
    """All runs of the table (``quick``: the four directional sets on the quintic only)."""
    out = []
    trajectories = ("quintic",) if quick else ("quintic", "ramp")
    for traj in trajectories:
        for family in ("conservative", "high_performance"):
            for direction in ("positive", "negative"):
                out.append(Run(family, direction, traj))
    if not quick:
        for traj in trajectories:
            for family in ("blended", "conservative", "high_performance"):
                out.append(Run(family, "full", traj))
    return out


def ratio_and_mark(value: float, published: float | None) -> tuple[float, str]:
    """(ours / thesis, "pass" / "FAIL") or (nan, "") without a published figure."""
    if published is None or not math.isfinite(value):
        return math.nan, ""
    r = value / published
    return r, ("pass" if abs(r - 1.0) <= TOLERANCE else "FAIL")


def window_slice(env_id: str, trajectory: str, n_rows: int) -> slice:
    """Rows of a recorded trace inside the env's evaluation window (row i is period i + 1)."""
    import gymnasium as gym

    env = gym.make(env_id, trajectory=trajectory)
    start, stop = env.unwrapped.trajectory.evaluation_window
    env.close()
    return slice(max(start - 1, 0), min(stop - 1, n_rows))


def _first_pressurised_row(trace: dict[str, np.ndarray], rows: slice, threshold_bar: float) -> int | None:
    """Index within ``rows`` of the first sample with p_p >= the threshold (None if never)."""
    hit = np.nonzero(trace["p_piston_bar"][rows] >= threshold_bar)[0]
    return int(hit[0]) if hit.size else None


def pressurised_pp_error_bar(trace: dict[str, np.ndarray], rows: slice,
                             threshold_bar: float = PRESSURE_LIMIT_BAR) -> float:
    """RMS of p_p - 25 bar from the first time p_p reaches the threshold to the window end.

    The env's metric averages over the whole window, including the start of the negative
    stroke where p_p still sits near its rest value far below 25 bar before the flow
    imbalance pressurises the system; the thesis' 3.73 bar looks like the error while the
    pressure loop is working (figure 7.17, "held in the vicinity of the reference").
    """
    first = _first_pressurised_row(trace, rows, threshold_bar)
    if first is None:
        return math.nan
    p = trace["p_piston_bar"][rows]
    return float(np.sqrt(np.mean((p[first:] - PRESSURE_LIMIT_BAR) ** 2)))


def pressurisation_time_s(trace: dict[str, np.ndarray], rows: slice,
                          threshold_bar: float = PRESSURE_LIMIT_BAR) -> float:
    """Time from the window start until p_p first reaches the threshold (nan if never)."""
    first = _first_pressurised_row(trace, rows, threshold_bar)
    if first is None:
        return math.nan
    t = trace["time_s"][rows]
    return float(t[first] - t[0])


def table_row(run: Run, result: EvaluationResult) -> dict:
    m = result.mean()
    thesis = THESIS.get((run.family, run.direction, run.trajectory), {})
    row = {"run": run.label, "trajectory": run.trajectory,
           "terminated": "yes" if m.get("terminated", 0.0) > 0 else "no"}
    for key, short in (("rms_velocity_error_mm_s", "v"), ("rms_position_error_mm", "x"),
                       ("rms_p_piston_error_to_25bar_bar", "pp")):
        value = m.get(key, math.nan)
        ratio, mark = ratio_and_mark(value, thesis.get(key))
        row[f"{short}_rms"] = value
        row[f"{short}_thesis"] = thesis.get(key)
        row[f"{short}_ratio"] = ratio
        row[f"{short}_pass"] = mark
    row["v_max"] = m.get("max_velocity_error_mm_s", math.nan)
    row["v_max_thesis"] = thesis.get("max_velocity_error_mm_s")
    row["limit_time"] = m.get("time_above_limit_s", math.nan)
    row["limit_max"] = m.get("max_limit_excess_bar", math.nan)
    ep = result.episodes[0]
    if ep.trace is not None and run.direction == "negative":
        rows = window_slice(run.env_id, run.trajectory, len(ep.trace["time_s"]))
        row["pp_pressurised"] = pressurised_pp_error_bar(ep.trace, rows)
        row["pp_reached_s"] = pressurisation_time_s(ep.trace, rows)
    return row


COLUMNS = [
    ("run", "set"), ("trajectory", "traj"),
    ("v_rms", "v rms mm/s"), ("v_thesis", "thesis"), ("v_ratio", "ratio"), ("v_pass", "+-30%"),
    ("v_max", "v max mm/s"), ("v_max_thesis", "thesis"),
    ("x_rms", "x rms mm"), ("x_thesis", "thesis"), ("x_ratio", "ratio"), ("x_pass", "+-30%"),
    ("pp_rms", "p_p-25 rms bar"), ("pp_thesis", "thesis"), ("pp_ratio", "ratio"), ("pp_pass", "+-30%"),
    ("pp_pressurised", "p_p-25 rms once >=25 bar"), ("pp_reached_s", "p_p >=25 bar after s"),
    ("limit_time", "t >25 bar s"), ("limit_max", "max excess bar"), ("terminated", "term."),
]
FORMATS = {"v_rms": ".2f", "v_thesis": ".2f", "v_ratio": ".2f", "v_max": ".1f", "v_max_thesis": ".0f",
           "x_rms": ".3f", "x_thesis": ".2f", "x_ratio": ".2f", "pp_rms": ".2f", "pp_thesis": ".2f",
           "pp_ratio": ".2f", "pp_pressurised": ".2f", "pp_reached_s": ".2f", "limit_time": ".3f",
           "limit_max": ".2f"}


# --------------------------------------------------------------------------------------
# Section 8.2: servo chatter with the noisy SA2 velocity estimate
# --------------------------------------------------------------------------------------

def highpass_rms(signal: np.ndarray, window: int = 25) -> float:
    """RMS of ``signal`` minus its centred ``window``-sample moving average (edges dropped)."""
    kernel = np.ones(window) / window
    smooth = np.convolve(signal, kernel, mode="valid")
    half = window // 2
    return float(np.sqrt(np.mean((signal[half:half + smooth.size] - smooth) ** 2)))


def chatter(family: str, direction: str, trajectory: str = "quintic", seed: int = 0) -> dict:
    """Velocity errors and servo-command chatter of one set with and without sensor noise.

    chatter_rpm: rms of (noisy-run command - noise-free-run command) over the evaluation
    window; highpass_rpm: rms of the noisy command above ~40 Hz (25 ms moving average
    removed); the noise-free command's own high-pass rms is reported too.
    estimate_error_mm_s: rms of SA2 estimate - true velocity inside the noisy closed loop;
    open_loop_*: SA2 on the noise-free run's position plus noise, and K_p times its error
    (the thesis' back-of-envelope 166 rpm = 3000 rad/s/(m/s) x 5.8 mm/s).
    """
    env_id = ENV_ID_OF[direction]
    clean = evaluate(make(family, direction), env_id, {"trajectory": trajectory}, seed=seed, record_first=True)
    noisy = evaluate(make(family, direction), env_id, {"trajectory": trajectory, "sensor_noise": True},
                     seed=seed, record_first=True)
    tc, tn = clean.episodes[0].trace, noisy.episodes[0].trace
    n = min(len(tc["time_s"]), len(tn["time_s"]))
    rows = window_slice(env_id, trajectory, n)
    uc, un = tc["servo_command_rpm"][rows], tn["servo_command_rpm"][rows]
    est = tn["measured_velocity_m_s"][rows] - tn["piston_velocity_m_s"][rows]
    mc, mn = clean.mean(), noisy.mean()
    # open loop, as the thesis' 166 rpm: SA2 fed the noise-free run's position plus the
    # calibrated noise, its error times the velocity controller's proportional gain
    sensor = SensorConfig()
    sa2 = SA2Differentiator(sensor, float(tc["piston_position_m"][0]))
    noise = np.random.default_rng(seed).standard_normal(n) * sensor.position_noise_std_m
    est_ol = np.array([sa2.update(x) for x in (tc["piston_position_m"][:n] + noise).tolist()])
    e_ol = float(np.sqrt(np.mean((est_ol[rows] - tc["piston_velocity_m_s"][rows]) ** 2)))
    kp = discretise(CONTROLLER_DESIGNS[f"{family}_{direction}"]).proportional
    return {
        "set": f"{SHORT[family]}{SIGN[direction]}",
        "v_clean": mc["rms_velocity_error_mm_s"], "v_noisy": mn["rms_velocity_error_mm_s"],
        "v_ratio": mn["rms_velocity_error_mm_s"] / mc["rms_velocity_error_mm_s"],
        "x_clean": mc["rms_position_error_mm"], "x_noisy": mn["rms_position_error_mm"],
        "estimate_error_mm_s": 1e3 * float(np.sqrt(np.mean(est ** 2))),
        "open_loop_estimate_mm_s": 1e3 * e_ol, "open_loop_chatter_rpm": kp * e_ol * RAD_S_TO_RPM,
        "chatter_rpm": float(np.sqrt(np.mean((un - uc) ** 2))),
        "highpass_noisy_rpm": highpass_rms(un), "highpass_clean_rpm": highpass_rms(uc),
        "terminated": "yes" if noisy.episodes[0].terminated else "no",
    }


CHATTER_COLUMNS = [
    ("set", "set"), ("v_clean", "v rms ideal mm/s"), ("v_noisy", "v rms noisy mm/s"), ("v_ratio", "noisy/ideal"),
    ("x_clean", "x rms ideal mm"), ("x_noisy", "x rms noisy mm"), ("open_loop_estimate_mm_s", "SA2 error open loop mm/s"),
    ("open_loop_chatter_rpm", "K_p x SA2 error rpm"), ("estimate_error_mm_s", "SA2 error closed loop mm/s"),
    ("chatter_rpm", "chatter rms rpm"), ("highpass_noisy_rpm", "high-pass noisy rpm"),
    ("highpass_clean_rpm", "high-pass ideal rpm"), ("terminated", "term."),
]
CHATTER_FORMATS = {"v_clean": ".2f", "v_noisy": ".2f", "v_ratio": ".2f", "x_clean": ".3f", "x_noisy": ".3f",
                   "estimate_error_mm_s": ".2f", "open_loop_estimate_mm_s": ".2f",
                   "open_loop_chatter_rpm": ".0f", "chatter_rpm": ".0f", "highpass_noisy_rpm": ".0f",
                   "highpass_clean_rpm": ".1f"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.thesis_acceptance", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=1, help="episodes per run (seeds 0..n-1), default 1")
    parser.add_argument("--out", default=str(DEFAULT_OUT),
                        help=f"folder for baselines.md and the PNGs (default {DEFAULT_OUT}; "
                             "--out docs refreshes the tables of docs/baselines.md)")
    parser.add_argument("--sensor-noise", action="store_true", help="evaluate with the noisy SA2 velocity")
    parser.add_argument("--randomize", action="store_true", help="randomise plant parameters per episode")
    parser.add_argument("--quick", action="store_true", help="only the four directional quintic runs")
    parser.add_argument("--no-chatter", action="store_true", help="skip the section 8.2 noise/chatter table")
    parser.add_argument("--no-plots", action="store_true", help="write no PNGs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    out = Path(args.out)
    markers = [MARKER_TABLE] + ([] if args.no_chatter or args.quick else [MARKER_CHATTER])
    try:
        check_markdown_target(out / "baselines.md", markers)
    except ValueError as err:
        parser.error(str(err))
    out.mkdir(parents=True, exist_ok=True)
    given = list(sys.argv[1:] if argv is None else argv)
    command = " ".join(["python -m studies.thesis_acceptance", *(shlex.quote(a) for a in given)])
    t0 = time.time()
    rows = []
    for run in runs(args.quick):
        kwargs = {"trajectory": run.trajectory}
        if args.sensor_noise:
            kwargs["sensor_noise"] = True
        if args.randomize:
            kwargs["randomize"] = True
        result = evaluate(make(run.family, run.direction), run.env_id, kwargs, n_episodes=args.episodes,
                          seed=args.seed, record_first=True)
        rows.append(table_row(run, result))
        if not args.no_plots:
            ep = result.episodes[0]
            png = out / f"baseline_{run.slug}.png"
            plot_run(ep.trace, png, f"{run.label} on {run.env_id.split('/')[-1]}, {run.trajectory} "
                     f"(rms v error {ep.metrics['rms_velocity_error_mm_s']:.2f} mm/s)")
            rows[-1]["png"] = png.name
        print(f"  {run.label:>8} {run.trajectory:<8} done ({time.time() - t0:.0f} s)", file=sys.stderr)
    table = format_table(rows, COLUMNS, FORMATS)
    print(table)
    chatter_table = None
    if not args.no_chatter and not args.quick:
        crow = [chatter(f, d, seed=args.seed) for f in ("conservative", "high_performance")
                for d in ("positive", "negative")]
        chatter_table = format_table(crow, CHATTER_COLUMNS, CHATTER_FORMATS)
        print()
        print(chatter_table)
    write_markdown(out / "baselines.md", command, table, chatter_table, rows, args)
    print(f"wrote {out / 'baselines.md'} ({time.time() - t0:.0f} s)", file=sys.stderr)
    return 0


MARKER_TABLE = "<!-- TABLE -->"
MARKER_CHATTER = "<!-- CHATTER -->"


def _marker_lines(lines: list[str], marker: str) -> list[int]:
    return [i for i, line in enumerate(lines) if line.rstrip("\n") == marker]


def check_markdown_target(path: Path, markers: list[str]) -> None:
    """Raise ValueError unless ``path`` is absent or has each marker on exactly two lines of its own."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    for marker in markers:
        found = len(_marker_lines(lines, marker))
        if found != 2:
            raise ValueError(f"{path} has {found} lines '{marker}', needs 2 around the generated block; "
                             "not overwriting it (pick another --out)")


def write_markdown(path: Path, command: str, table: str, chatter_table: str | None, rows: list[dict], args) -> None:
    """Fill the generated tables into ``path``: between the marker lines if the file exists (so
    the hand-written text around them survives a rerun), else a fresh file."""
    generated = (f"Produced by `{command}`"
                 f" (episodes {args.episodes}, seed {args.seed}, sensor_noise {args.sensor_noise},"
                 f" randomize {args.randomize}).\n\n{table}\n")
    plots = [f"- `{r['png']}`: {r['run']} {r['trajectory']}" for r in rows if "png" in r]
    if plots:
        generated += "\nPlots (position, velocity with reference, pressures with the 25 bar line, servo command):\n\n" \
                     + "\n".join(plots) + "\n"
    blocks = {MARKER_TABLE: generated}
    if chatter_table is not None:
        blocks[MARKER_CHATTER] = (f"Produced by `{command}` (quintic, seed {args.seed}).\n\n{chatter_table}\n")
    check_markdown_target(path, list(blocks))
    if path.exists():
        lines = path.read_text().splitlines(keepends=True)
        for marker, body in blocks.items():
            first, second = _marker_lines(lines, marker)
            lines = lines[:first + 1] + [body] + lines[second:]
        text = "".join(lines)
    else:
        text = "# Thesis baselines in the SvDP env\n\n"
        for marker, body in blocks.items():
            text += f"{marker}\n{body}{marker}\n\n"
    path.write_text(text)


if __name__ == "__main__":
    raise SystemExit(main())
