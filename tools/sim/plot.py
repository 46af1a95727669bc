"""Figures of ``adcs sim`` (matplotlib, from the ``sim`` extra)."""

from __future__ import annotations

import numpy as np


def _seconds(value, reason: str | None = None) -> str:
    """A time in a title: ``1234 s``, or what it means when there is none."""
    if value is None:
        return f"none ({reason})" if reason else "not reached"
    return f"{value:.0f} s"


def _why(result: dict, key: str) -> str | None:
    return result.get("null_reasons", {}).get(key)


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
    ax1.plot(t, series["attitude_error_deg"], lw=0.8, label="attitude error (estimate to truth)")
    ax1.set_ylabel("attitude error [°]")
    ax1.set_yscale("log")
    ax1.axhline(5.0, color="r", lw=0.5, ls="--", label="5°: converged below")
    window = result.get("window", {}).get("from_s")
    if window is not None:
        ax1.axvline(window, color="k", lw=0.5, ls=":", label=f"statistics from {window:.0f} s")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, series["rate_error_deg_s"], lw=0.8, color="C1", label="rate error")
    ax2.set_ylabel("rate error [°/s]")
    ax2.set_yscale("log")
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_xlabel("time [s] (grey: eclipse)")
    conv = result.get("convergence_time_s")
    ax1.set_title(f"{result['scenario']}: convergence {_seconds(conv)}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


MODES = ["OFF", "INIT", "FS", "DT", "PS", "CAM"]


def plot_mission(series: dict, result: dict, path: str) -> None:
    """Closed loop: body rate, pointing error of the mode, mode timeline; eclipses shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(series["t"]) / 3600.0
    sunlit = np.array(series["sunlit"], dtype=bool)
    mode = np.array(series["mode"])
    fig, (ax1, ax2, ax3) = plt.subplots(
        3, 1, figsize=(11, 7.5), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]}
    )
    for ax in (ax1, ax2, ax3):
        _shade_eclipses(ax, t, sunlit)
    ax1.plot(t, series["rate_deg_s"], lw=0.7, label="body rate (truth)")
    ax1.axhline(0.5, color="r", lw=0.5, ls="--", label="0.5 °/s: detumbled below")
    ax1.set_yscale("log")
    ax1.set_ylabel("body rate [°/s]")
    ax1.legend(loc="upper right", fontsize=8)
    sun = np.where(mode == "PS", series["sun_pointing_error_deg"], np.nan)
    cam = np.where(mode == "CAM", series["camera_error_deg"], np.nan)
    ax2.plot(t, sun, lw=0.7, label="PS: Sun corner to Sun")
    ax2.plot(t, cam, lw=0.9, color="C3", label="CAM: camera axis to target")
    ax2.plot(t, series["knowledge_error_deg"], lw=0.5, color="0.4", label="knowledge (ADS)")
    ax2.axhline(5.0, color="r", lw=0.5, ls="--", label="5°")
    ax2.set_yscale("log")
    ax2.set_ylabel("error [°]")
    ax2.legend(loc="upper right", fontsize=8)
    ax3.step(t, [MODES.index(m) for m in mode], where="post", lw=1.0, label="OBC mode")
    ax3.set_yticks(range(len(MODES)), MODES)
    ax3.set_ylabel("OBC mode")
    ax3.set_xlabel("time [h] (grey: eclipse)")
    cond = result.get("conditions", {})
    ax1.set_title(
        f"{result['scenario']} (law {cond.get('law')}, seed {cond.get('seed')}): "
        f"detumble {_seconds(result.get('detumble_time_s'), _why(result, 'detumble_time_s'))}, "
        f"{result.get('speed_x', 0):.0f}× real time"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
