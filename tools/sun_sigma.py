"""The sun vector's direction error that a mounting tolerance leaves, for ``sun_sigma_deg``.

Ground knows the tolerance each sun sensor is mounted to (±1° about each axis), not the
mounting itself. Each face reads the cosine of the Sun on its own, slightly turned,
normal (turned as the truth world turns it, ``fakes.world.vec.small_rotation``); the
on-board S3.6 (``processing.sun_vector_body``) forms the vector, each component from the
lit face of its pair (without albedo the other reads 0, as ``sun_lit_faces_only`` makes
it), so a turned normal turns the vector. This draws mountings
uniformly within the tolerance and Sun directions uniformly over the sphere, and prints
the RMS and p95 of the angle between the vector so read and the Sun, and that RMS beside
the response and noise measured with the sensors as designed (0.31° over TS5.3c),
combined in quadrature: the 1σ the EKF and the deterministic weights are given.

    python -m tools.sun_sigma [--tolerance-deg 1.0] [--samples 20000] [--seed 1]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from fakes.world.vec import small_rotation
from flightsw.ads import processing
from flightsw.ads.quaternion import vector_angle
from hal.icd import board as hw

# The sun vector's direction error with the sensors mounted as designed (the board's
# response and noise after the cosine-error inversion and the albedo correction): 0.31°
# RMS over TS5.3c with table 11.1's satellite.
DESIGN_RMS_DEG = 0.31


def mounting_error_deg(tolerance_deg: float, samples: int, seed: int) -> np.ndarray:
    """The sun vector's direction error (°) over ``samples`` draws of the six mountings and
    the Sun's direction."""
    rng = np.random.default_rng(seed)
    normals = np.asarray(hw.SUN_SENSOR_NORMALS_SCB, dtype=float)
    read_all = np.ones(6, dtype=bool)
    errors = np.empty(samples)
    for n in range(samples):
        sun = rng.normal(size=3)
        sun /= np.linalg.norm(sun)
        turns = np.radians(rng.uniform(-tolerance_deg, tolerance_deg, (6, 3)))
        # each face as the truth mounts it; without albedo a face turned from the Sun reads 0
        cosines = [
            float(small_rotation(t) @ n_ @ sun) for t, n_ in zip(turns, normals, strict=True)
        ]
        read = np.maximum(0.0, cosines)
        vector = processing.sun_vector_body(read, read_all, 1.0).vector  # S3.6, as on board
        errors[n] = math.degrees(vector_angle(vector, sun))
    return errors


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerance-deg", type=float, default=1.0)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    errors = mounting_error_deg(a.tolerance_deg, a.samples, a.seed)
    rms = float(np.sqrt(np.mean(errors**2)))
    print(f"mounting ±{a.tolerance_deg}°: RMS {rms:.2f}°, p95 {np.percentile(errors, 95):.2f}°")
    print(
        f"with the design's {DESIGN_RMS_DEG}° in quadrature: {math.hypot(rms, DESIGN_RMS_DEG):.2f}°"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
