"""``adcs hk --plot``: stored housekeeping in engineering units against UTC (matplotlib).

One page: the OBC's and the PIC's modes, the attitude (quaternion), the body rate (°/s),
the field (µT), the sun sensors' photocurrents (mA), their temperatures (°C), and the flags
(error bits set, sun and field valid, measurements found implausible), eclipse shaded
grey on every panel; the title names the database and the UTC span.
"""

from __future__ import annotations

import numpy as np

from flightsw.telemetry import engineering, utc_iso

MODES = ["OFF", "INIT", "FS", "DT", "PS", "CAM"]


def _shade(ax, t: np.ndarray, dark: np.ndarray) -> None:
    start = None
    for i, d in enumerate(dark):
        if d and start is None:
            start = t[i]
        if start is not None and (not d or i == len(dark) - 1):
            ax.axvspan(start, t[i], color="0.88", lw=0)
            start = None


def plot_housekeeping(rows, path: str, database: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        raise ValueError("no housekeeping records to plot")
    t0 = rows[0].t
    t = (np.array([r.t for r in rows]) - t0) / 60.0
    eng = [engineering(r.samples) for r in rows]

    def series(key: str, n: int) -> np.ndarray:
        return np.array(
            [[np.nan if e.get(key) is None or e[key][i] is None else e[key][i] for i in range(n)]
             for e in eng]
        )  # fmt: skip

    dark = np.array([bool(r.validity.get("eclipse")) for r in rows])
    fig, axes = plt.subplots(7, 1, figsize=(11, 15), sharex=True)
    ax = axes[0]
    ax.step(t, [MODES.index(r.mode) if r.mode in MODES else np.nan for r in rows],
            where="post", label="OBC mode")  # fmt: skip
    pic = [MODES.index(r.pic_mode) if r.pic_mode in MODES else np.nan for r in rows]
    ax.step(t, pic, where="post", ls="--", label="PIC mode")
    ax.set_yticks(range(len(MODES)), MODES)
    ax.set_ylabel("mode")
    q = np.array([r.q if r.q is not None else [np.nan] * 4 for r in rows])
    for i in range(4):
        axes[1].plot(t, q[:, i], lw=0.8, label=f"q{i + 1}")
    axes[1].set_ylabel("attitude, ECI → SCB [–]")
    w = np.degrees(np.array([r.w if r.w is not None else [np.nan] * 3 for r in rows]))
    for i, axis in enumerate("xyz"):
        axes[2].plot(t, w[:, i], lw=0.8, label=f"ω{axis}")
    axes[2].plot(t, np.linalg.norm(w, axis=1), lw=1.0, color="k", label="|ω|")
    axes[2].set_ylabel("body rate [°/s]")
    b = series("field_body_ut", 3)
    for i, axis in enumerate("xyz"):
        axes[3].plot(t, b[:, i], lw=0.8, label=f"B{axis}")
    axes[3].plot(t, np.linalg.norm(b, axis=1), lw=1.0, color="k", label="|B|")
    axes[3].set_ylabel("field, SCB [µT]")
    sun = series("sun_current_ma", 6)
    temp = series("temperature_c", 6)
    for i in range(6):
        axes[4].plot(t, sun[:, i], lw=0.8, label=f"sun{i + 1}")
        axes[5].plot(t, temp[:, i], lw=0.8, label=f"sun{i + 1}")
    axes[4].set_ylabel("sun sensors [mA]")
    axes[5].set_ylabel("sun-sensor temperature [°C]")
    flags = axes[6]
    # Each flag on a row of its own: up (0.6 above its row) when it holds.
    rows_of = {
        "error bits set": [bool(r.error) for r in rows],
        "sun valid": [bool(r.validity.get("sun")) for r in rows],
        "field valid": [bool(r.validity.get("field")) for r in rows],
        "implausible": [bool(r.validity.get("implausible")) for r in rows],
    }
    for k, (name, values) in enumerate(rows_of.items()):
        flags.step(t, k + 0.6 * np.array(values, dtype=float), where="post", label=name)
    flags.set_yticks([k + 0.3 for k in range(len(rows_of))], list(rows_of))
    flags.set_ylim(-0.2, len(rows_of))
    flags.set_ylabel("flags")
    flags.set_xlabel(f"minutes from {utc_iso(t0)} (grey: eclipse)")
    for a in axes:
        _shade(a, t, dark)
        if a is not flags:  # the flags are named on their axis
            a.legend(loc="upper right", fontsize=7, ncol=3)
    span = f"UTC {utc_iso(t0)} – {utc_iso(rows[-1].t)}"
    fig.suptitle(f"housekeeping {database}: {len(rows)} records, {span}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
