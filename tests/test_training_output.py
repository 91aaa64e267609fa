"""What a training run prints and writes besides the model: one line per evaluation (SB3's tables
behind --verbose), learning_curve.png, TensorBoard's rollout/* and time/fps in a short run."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from agents.learning_curve import plot_learning_curve, read_curve

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ["timesteps", "wall_s", "rms_velocity_error_ratio", "time_above_limit_s", "best"]


def _csv(path: Path, rows: list[list]) -> Path:
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([COLUMNS, *rows])
    return path


def test_learning_curve_is_drawn_from_the_evaluations_csv(tmp_path):
    path = _csv(tmp_path / "evaluations.csv", [[512, 10.5, 1.8, 0.0, 1], [1024, 21.0, 0.7, 0.0, 1],
                                                [1536, 30.2, 0.9, 0.25, 0]])
    assert read_curve(path) == {"timesteps": [512, 1024, 1536], "wall_s": [10.5, 21.0, 30.2],
                                "ratio": [1.8, 0.7, 0.9], "time_above_limit_s": [0.0, 0.0, 0.25], "best": [1, 1, 0]}
    png = plot_learning_curve(path)
    assert png == tmp_path / "learning_curve.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="evaluations_csv .* no evaluation row"):
        plot_learning_curve(_csv(tmp_path / "empty.csv", []))


def test_sb3_tables_only_when_verbose(tmp_path):
    from stable_baselines3.common.logger import HumanOutputFormat

    from agents.learner import make_logger

    (tmp_path / "v").mkdir()
    quiet, verbose = make_logger(tmp_path), make_logger(tmp_path / "v", verbose=True)
    assert not any(isinstance(f, HumanOutputFormat) for f in quiet.output_formats)
    assert any(isinstance(f, HumanOutputFormat) for f in verbose.output_formats)
    assert (tmp_path / "progress.csv").exists()


@pytest.mark.slow
def test_short_run_prints_one_line_per_evaluation_and_logs_rollout_and_fps(tmp_path):
    """600 steps on the quintic stroke (574 agent steps at 10 ms: one training episode ends), two
    evaluations: two lines with the best so far and no SB3 table on stdout; learning_curve.png;
    rollout/* and time/fps in the TensorBoard event file."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, str(ROOT / "train.py"), "--timesteps", "600", "--eval-freq", "300",
                           "--env-kwargs", "trajectory=quintic", "--no-compare", "--no-progress-bar",
                           "--out", str(out), "--tensorboard", str(tmp_path / "tb")],
                          cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("eval at ")]
    assert [line.split(" steps:")[0] for line in lines] == ["eval at 300", "eval at 600"]
    assert all("rms v err / conservative" in line and "best so far" in line for line in lines)
    assert "time/" not in proc.stdout and "Using cpu device" not in proc.stdout  # SB3's tables: --verbose
    assert (out / "learning_curve.png").is_file()
    assert [r["timesteps"] for r in csv.DictReader(open(out / "evaluations.csv"))] == ["300", "600"]
    events = EventAccumulator(str(tmp_path / "tb" / "run"))
    events.Reload()
    assert {"rollout/ep_rew_mean", "rollout/ep_len_mean", "time/fps", "eval/rms_velocity_error_ratio"} <= set(
        events.Tags()["scalars"])
    assert [e.step for e in events.Scalars("time/fps")][-1] == 600


def test_learning_curve_table_marks_the_limit_and_takes_the_median(tmp_path):
    """tools/learning_curves.py: one row per step, a star where the sample went above 25 bar."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("learning_curves", ROOT / "tools" / "learning_curves.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    a = _csv(tmp_path / "seed_0.csv", [[500, 10.0, 2.0, 0.0, 1], [1000, 20.0, 0.5, 0.3, 0]])
    b = _csv(tmp_path / "seed_1.csv", [[500, 12.0, 4.0, 0.0, 1], [1000, 22.0, 1.5, 0.0, 1]])
    rows = tool.table("SAC", [str(a), str(b)], points=8).splitlines()
    assert rows[0] == "| SAC: agent steps | wall s (mean) | seed_0 | seed_1 | median |"
    assert rows[2:] == ["| 500 | 11 | 2.000 | 4.000 | 3.000 |", "| 1,000 | 21 | 0.500* | 1.500 | 1.000 |"]
