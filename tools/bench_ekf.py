"""Benchmark: one EKF predict + update (field and sun) of flightsw.ads.ekf.

python -m tools.bench_ekf
"""

from __future__ import annotations

import time

import numpy as np

from flightsw.ads.ekf import Mekf


def main() -> None:
    ekf = Mekf()
    ekf.initialise(
        np.array([0.1, 0.2, 0.3, 0.927]) / np.linalg.norm([0.1, 0.2, 0.3, 0.927]),
        np.array([1e-4, -2e-4, 3e-4]),
    )
    b, s = np.array([0.3, -0.5, 0.81]), np.array([0.9, 0.1, 0.42])
    torque = np.array([1e-7, -2e-7, 5e-8])
    for _ in range(200):
        ekf.predict(1.0, torque)
        ekf.update(b, b, s, s)
    times = []
    for _ in range(5000):
        t0 = time.perf_counter()
        ekf.predict(1.0, torque)
        ekf.update(b, b, s, s)
        times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    print(
        f"EKF predict + update (field and sun): median {np.median(us):.0f} µs, "
        f"p95 {np.percentile(us, 95):.0f} µs over {len(us)} steps"
    )


if __name__ == "__main__":
    main()
