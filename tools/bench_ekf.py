"""Benchmark: one EKF predict + update (field and sun) of flightsw.ads.ekf.

python -m tools.bench_ekf

Three configurations: the report's six states; nine, with the residual dipole (whose
torque in the measured field enters the propagation); and the flight default's twelve,
with the centre of mass's offset too (the solar pressure's force about it).
"""

from __future__ import annotations

import time

import numpy as np

from flightsw.ads.ekf import EkfConfig, Mekf


def bench(config: EkfConfig, steps: int = 5000) -> np.ndarray:
    """Microseconds per predict + update, after 200 steps to settle."""
    ekf = Mekf(config)
    force = np.array([-3e-8, -6e-8, -2e-8])  # solar pressure on a 1U cube, N
    ekf.initialise(
        np.array([0.1, 0.2, 0.3, 0.927]) / np.linalg.norm([0.1, 0.2, 0.3, 0.927]),
        np.array([1e-4, -2e-4, 3e-4]),
    )
    b, s = np.array([0.3, -0.5, 0.81]), np.array([0.9, 0.1, 0.42])
    torque = np.array([1e-7, -2e-7, 5e-8])
    field_t = 30e-6 * b / np.linalg.norm(b)
    for _ in range(200):
        ekf.predict(1.0, torque, field_t, force)
        ekf.update(b, b, s, s)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        ekf.predict(1.0, torque, field_t, force)
        ekf.update(b, b, s, s)
        times.append(time.perf_counter() - t0)
    return np.array(times) * 1e6


def main() -> None:
    for label, config in (
        ("6 states (report)", EkfConfig()),
        ("9 states (with the residual dipole)", EkfConfig(estimate_residual_dipole=True)),
        (
            "12 states (and the centre of mass; flight default)",
            EkfConfig(estimate_residual_dipole=True, estimate_centre_of_mass=True),
        ),
    ):
        us = bench(config)
        print(
            f"EKF predict + update (field and sun), {label}: median {np.median(us):.0f} µs, "
            f"p95 {np.percentile(us, 95):.0f} µs over {len(us)} steps"
        )


if __name__ == "__main__":
    main()
