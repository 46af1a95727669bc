"""``adcs hk --plot``: mode, error vector and raw samples against time (matplotlib)."""

from __future__ import annotations

import numpy as np


def plot_housekeeping(rows, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r.t for r in rows])
    t = t - t[0] if len(t) else t
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    modes = ["OFF", "INIT", "FS", "DT", "PS", "CAM"]
    axes[0].step(t, [modes.index(r.mode) for r in rows], where="post")
    axes[0].set_yticks(range(len(modes)), modes)
    axes[0].set_ylabel("mode")
    for name in ("mag_x", "mag_y", "mag_z"):
        axes[1].plot(t, [r.samples[name] if r.samples else np.nan for r in rows], label=name)
    axes[1].legend(loc="upper right")
    axes[1].set_ylabel("magnetometer [counts]")
    for i in range(1, 7):
        axes[2].plot(t, [r.samples[f"sun_{i}"] if r.samples else np.nan for r in rows], lw=0.8)
    axes[2].set_ylabel("sun sensors [counts]")
    axes[2].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
