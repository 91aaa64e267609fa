"""The two figures of docs/hp_noise.md (``python -m studies.hp_noise --plots``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .hp_noise_episodes import FFT_WINDOW_S, err_mm_s, sa2_describing_function

DOCS = Path(__file__).resolve().parents[1] / "docs"


def plot_compare(low: dict, high: dict, s_lo: int, s_hi: int, start: float, specs: dict) -> None:
    """docs/hp_noise_modes.png: a low- and a high-mode seed, the high mode's cycle, their spectra."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 1)
    for run, s, c in ((low, s_lo, "C0"), (high, s_hi, "C3")):
        ax[0].plot(run["t"], err_mm_s(run), c, lw=0.5, label=f"seed {s}")
    ax[0].set_ylabel("v_ref - v [mm/s]")
    ax[0].set_xlabel("time [s]")
    ax[0].legend(fontsize=7, loc="upper left")
    m = (high["t"] >= start) & (high["t"] < start + 0.15)
    ax[1].plot(high["t"][m], 1e3 * high["v"][m], "C3", lw=1, label="true velocity")
    ax[1].plot(high["t"][m], 1e3 * high["v_meas"][m], "k--", lw=1, label="SA2 estimate")
    ax1b = ax[1].twinx()
    ax1b.plot(high["t"][m], high["cmd_rpm"][m], "C2", lw=0.8, label="servo command")
    ax1b.set_ylabel("servo [rpm]")
    ax[1].set_ylabel("velocity [mm/s]")
    ax[1].set_xlabel(f"time [s], seed {s_hi} (high mode)")
    ax[1].legend(fontsize=7, loc="upper left")
    ax1b.legend(fontsize=7, loc="upper right")
    for (s, label), sp in specs.items():
        if label == "velocity error":
            ax[2].semilogy(sp["f"], sp["p"], "C0" if s == s_lo else "C3", lw=0.8, label=f"seed {s}")
    ax[2].set_xlim(0, 150)
    ax[2].set_ylim(bottom=1e-1)
    ax[2].set_xlabel(f"frequency [Hz] (velocity error, {start:.2f}-{start + FFT_WINDOW_S:.2f} s)")
    ax[2].set_ylabel("power")
    ax[2].legend(fontsize=7)
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.savefig(DOCS / "hp_noise_modes.png", dpi=80)
    print(f"wrote {DOCS / 'hp_noise_modes.png'}")


def plot_mechanism(noise: dict, critical: dict) -> None:
    """docs/hp_noise_mechanism.png: SA2's lag against the amplitude, the high-mode fraction against the noise."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.6), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_df, ax_n = fig.subplots(1, 2)
    amps = np.array([2, 5, 10, 15, 20, 25, 30, 40, 50, 75, 100, 150])
    for delta, c in ((1.0, "C1"), (2.0, "C3"), (4.0, "C2"), (8.0, "C0")):
        lag_ms = [-np.angle(sa2_describing_function(a * 1e-3, 20.0, delta)) / (2 * np.pi * 20.0) * 1e3 for a in amps]
        ax_df.plot(amps, lag_ms, "o-", color=c, ms=3, label=f"SA2 delta {delta:g}")
    tau = critical.get("positive thesis quintic")
    if tau is not None:
        ax_df.axhline(1e3 * tau[0], color="k", ls="--", lw=0.8, label="delay that destabilises HP+")
    ax_df.set_xscale("log")
    ax_df.set_xlabel("velocity amplitude at 20 Hz [mm/s]")
    ax_df.set_ylabel("SA2 first-harmonic lag [ms]")
    ax_df.legend(fontsize=7)
    for direction, c in (("positive", "C3"), ("negative", "C0")):
        pts = sorted((k[1], v[0]) for k, v in noise.items() if k[0] == direction)
        ax_n.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=c, ms=3, label=f"HP {direction}: high-mode fraction")
    pts = sorted((k[1], np.mean([r["standstill_rms"] for r in v[1]])) for k, v in noise.items() if k[0] == "positive")
    ax_s = ax_n.twinx()
    ax_s.plot([p[0] for p in pts], [p[1] for p in pts], "s:", color="C7", ms=3, label="HP+ standstill rms")
    ax_s.set_ylabel("standstill rms error [mm/s]")
    ax_n.set_xlabel("position noise / 9.4 um")
    ax_n.set_ylabel("fraction of seeds in the high mode")
    ax_n.legend(fontsize=7, loc="center right")
    ax_s.legend(fontsize=7, loc="lower right")
    for a in (ax_df, ax_n):
        a.grid(True, alpha=0.3)
    fig.savefig(DOCS / "hp_noise_mechanism.png", dpi=80)
    print(f"wrote {DOCS / 'hp_noise_mechanism.png'}")
