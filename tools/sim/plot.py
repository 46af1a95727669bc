"""Figures of ``adcs sim`` (matplotlib, from the ``sim`` extra)."""

from __future__ import annotations

import numpy as np


def _shade_eclipses(ax, t: np.ndarray, sunlit: np.ndarray) -> None:
    dark = ~sunlit
    start = None
    for i, d in enumerate(dark):
        if d and start is None:
            start = t[i]
        if (not d or i == len(dark) - 1) and start is not None:
            ax.axvspan(start, t[i], color="0.85", lw=0)
            start = None


def plot_attitude(series: dict, result: dict, path: str) -> None:
    """Attitude and rate error against time, eclipses shaded (like figs. 10.6-11.8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(series["t"])
    sunlit = np.array(series["sunlit"], dtype=bool)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    _shade_eclipses(ax1, t, sunlit)
    _shade_eclipses(ax2, t, sunlit)
    ax1.plot(t, series["attitude_error_deg"], lw=0.8)
    ax1.set_ylabel("attitude error [°]")
    ax1.set_yscale("log")
    ax1.axhline(5.0, color="r", lw=0.5, ls="--")
    ax2.plot(t, series["rate_error_deg_s"], lw=0.8, color="C1")
    ax2.set_ylabel("rate error [°/s]")
    ax2.set_yscale("log")
    ax2.set_xlabel("time [s] (grey: eclipse)")
    conv = result.get("convergence_time_s")
    ax1.set_title(f"{result['scenario']}: convergence {conv if conv is None else round(conv)} s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
