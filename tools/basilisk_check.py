"""Our world and Basilisk's at the same position and time: the sanity-check table.

    python -m tools.basilisk_check [--orbits 1] [--json PATH]

One orbit (or ``--orbits``) of a 2 pm sun-synchronous orbit in June 2026 (WMM2025's span),
torque-free so the attitudes can be compared, flown by both worlds side by side at 1 s
steps: the field (WMM's main field against our IGRF-14 of the same degree 12, no crustal
part), the Sun, the eclipse's entry and exit (the instants the sunlit fraction crosses
one half), the attitude at the end, and the albedo on each face (both on the CERES 1°
map, no weather). ``tests/test_basilisk.py`` asserts the goals on these figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np

from fakes.world import World, WorldConfig
from fakes.world.frames import calendar_unix
from fakes.world.orbit import make_tle
from fakes.world.spacecraft import Spacecraft
from tools.sim.harness import sun_plane_raan

START = calendar_unix(2026, 6, 21, 12, 45)
ORBIT_S = 5940
SAMPLE_S = 10  # the environment (Sun, albedo) every 10 s in both worlds, the field sampled


def config(**changes) -> WorldConfig:
    base = WorldConfig(
        start_unix=START,
        tle=make_tle(START, raan_rad=sun_plane_raan(START, 30.0)),  # eclipses every orbit
        q0=(0.1, 0.2, 0.3, math.sqrt(1 - 0.14)),
        w0_rad_s=(0.03, -0.02, 0.01),
        substep_s=1.0,
        environment_interval_s=float(SAMPLE_S),
        igrf_degree=12,  # WMM's degree
        field_error_nt=0.0,  # the main field only
        albedo_weather=0.0,
        gravity_gradient=False,
        solar_radiation=False,
        aerodynamic=False,
        spacecraft=Spacecraft(residual_dipole_am2=(0.0, 0.0, 0.0)),  # torque-free
    )
    return dataclasses.replace(base, **changes)


def crossings(fraction: np.ndarray, level: float = 0.5) -> list[float]:
    """Seconds (from the start) at which the sunlit fraction crosses ``level``."""
    out = []
    for i in np.nonzero(np.diff((fraction < level).astype(int)))[0]:
        out.append(float(i + 1 + (level - fraction[i]) / (fraction[i + 1] - fraction[i])))
    return out


def _angle_deg(q1: np.ndarray, q2: np.ndarray) -> float:
    return math.degrees(2 * math.acos(min(1.0, abs(float(q1 @ q2)))))


def compare(seconds: int = ORBIT_S) -> dict:
    """Fly both worlds ``seconds`` and return the figures of the table."""
    from fakes.basilisk import BasiliskWorld

    cfg = config()
    ours, theirs = World(cfg), BasiliskWorld(cfg)
    field_nt, sun_deg, light, albedo, distance = [], [], [], [], []
    a = b = None
    for k in range(1, seconds + 1):
        a, b = ours.step(1.0), theirs.step(1.0)
        sun_deg.append(math.degrees(math.acos(min(1.0, float(a.sun_eci @ b.sun_eci)))))
        light.append((a.eclipse_fraction, b.eclipse_fraction))
        distance.append(float(np.linalg.norm(a.r_eci_m - b.r_eci_m)))
        if k % SAMPLE_S == 0:
            ours_at_theirs = ours.field_eci_t(b.t, b.r_eci_m)
            field_nt.append(float(np.linalg.norm(b.b_eci_t - ours_at_theirs)) * 1e9)
            albedo.append((a.albedo_w_m2, b.albedo_w_m2))
    assert a is not None and b is not None
    light_a = np.array(light)
    ours_x, theirs_x = crossings(light_a[:, 0]), crossings(light_a[:, 1])
    field = np.array(field_nt)
    alb_ours = np.array([x for x, _ in albedo])
    alb_theirs = np.array([y for _, y in albedo])
    lit = alb_ours.sum(axis=1) > 10.0
    total = alb_theirs[lit].sum(axis=1) / alb_ours[lit].sum(axis=1)
    face = alb_ours > 5.0
    ratio = alb_theirs[face] / alb_ours[face]
    return {
        "seconds": seconds,
        "end_t": [a.t - START, b.t - START],
        "field_difference_nt": {
            "rms": float(np.sqrt(np.mean(field**2))),
            "max": float(field.max()),
            "samples": len(field),
        },
        "sun_difference_deg_max": max(sun_deg),
        "eclipse_crossings_s": {"ours": ours_x, "basilisk": theirs_x},
        "eclipse_crossing_difference_s_max": (
            max(abs(x - y) for x, y in zip(ours_x, theirs_x, strict=True))
            if len(ours_x) == len(theirs_x) and ours_x
            else None
        ),
        "position_difference_m_max": max(distance),
        "attitude_difference_deg": _angle_deg(a.q, b.q),
        "attitude_turned_deg": _angle_deg(a.q, np.array(cfg.q0)),
        "albedo": {
            "lit_samples": int(lit.sum()),
            "sum_ratio_min": float(total.min()),
            "sum_ratio_max": float(total.max()),
            "face_ratio_p5": float(np.percentile(ratio, 5)),
            "face_ratio_median": float(np.median(ratio)),
            "face_ratio_p95": float(np.percentile(ratio, 95)),
            "face_within_5_percent": float(np.mean(np.abs(ratio - 1) < 0.05)),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--orbits", type=float, default=1.0)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    result = compare(int(args.orbits * ORBIT_S))
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
