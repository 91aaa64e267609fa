"""A run's learning curve: the periodic evaluation's validation ratio against agent steps and wall time.

:func:`plot_learning_curve` reads the run folder's ``evaluations.csv``
(:class:`agents.periodic_evaluation.PeriodicEvaluation`) and writes ``learning_curve.png``, so
that the curve is the CSV's figures and can be redrawn from any run folder (Ray trials too).
"""
from __future__ import annotations

import csv
from pathlib import Path

FILE_NAME = "learning_curve.png"


def read_curve(evaluations_csv: str | Path) -> dict[str, list[float]]:
    """The columns the curves need (this plot, tools/learning_curves.py's tables): ``timesteps``,
    ``wall_s``, ``ratio``, ``time_above_limit_s`` and ``best`` (0 / 1)."""
    with open(evaluations_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    return {"timesteps": [int(r["timesteps"]) for r in rows], "wall_s": [float(r["wall_s"]) for r in rows],
            "ratio": [float(r["rms_velocity_error_ratio"]) for r in rows],
            "time_above_limit_s": [float(r["time_above_limit_s"]) for r in rows], "best": [int(r["best"]) for r in rows]}


def plot_learning_curve(evaluations_csv: str | Path, png: str | Path | None = None, title: str = "") -> Path:
    """``learning_curve.png`` beside ``evaluations_csv`` (or at ``png``): the rms velocity error ratio
    to the conservative set on the validation sample, against agent steps (left) and wall time
    since the start of training (right); the checkpoints kept as ``best_model.zip`` ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = read_curve(evaluations_csv)
    if not curve["timesteps"]:
        raise ValueError(f"evaluations_csv {evaluations_csv} has no evaluation row yet")
    png = Path(png) if png is not None else Path(evaluations_csv).with_name(FILE_NAME)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, key, label in ((axes[0], "timesteps", "agent steps"), (axes[1], "wall_s", "wall time since start [s]")):
        x = curve[key]
        ax.plot(x, curve["ratio"], "o-", color="tab:blue", label="validation sample")
        best = [i for i, b in enumerate(curve["best"]) if b]
        ax.plot([x[i] for i in best], [curve["ratio"][i] for i in best], "o", mfc="none", mec="tab:red", ms=11,
                label="kept as best_model.zip")
        ax.axhline(1.0, color="0.5", ls="--", lw=1, label="conservative set")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("rms velocity error / conservative")
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png
