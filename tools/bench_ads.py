"""Benchmark: one ADS measurement-processing and on-board-models step.

    python -m tools.bench_ads

One step = decode nothing (the frame is given), process all sensors (temperatures,
calibration, temperature compensation, sun and field vectors), SGP4 position, TEME->ECEF,
IGRF-14 to degree 13, the Sun model, and the model albedo prediction for all six faces.
Prints the median and the 95th percentile over many steps.
"""

from __future__ import annotations

import time

import numpy as np

from fakes.simbus import SimBus
from fakes.world.orbit import make_tle
from flightsw.ads import processing
from flightsw.ads.config import ProcessingConfig
from flightsw.ads.models import albedo, frames, igrf, sun
from flightsw.ads.models.orbit import Orbit
from flightsw.ads.models.timescales import decimal_year
from flightsw.ads.quaternion import attitude_matrix
from flightsw.pic_client import PicClient
from flightsw.scheduler import SimulatedClock
from tools.sim.scenario import START_UNIX as START


def one_step(hk, config, orbit, t, a_body):
    r_km, _ = orbit.position_velocity(t)
    r_m = r_km * 1e3
    m = frames.teme_to_ecef(t)
    b_ecef = igrf.field_ecef(m @ r_m, decimal_year(t), 13)
    b_eci = m.T @ b_ecef
    s = sun.sun_direction(t)
    predicted = albedo.predicted_albedo_currents_a(r_m, s, a_body, config.albedo_reflectivity)
    measured = processing.process(
        hk, config, albedo_currents_a=predicted, model_field_t=float(np.linalg.norm(b_eci)) * 1e-9
    )
    return measured, b_eci, s


def main() -> None:
    clock = SimulatedClock()
    pic = PicClient(SimBus(clock=clock.now))
    clock.advance(2)
    hk = pic.read_housekeeping()
    config = ProcessingConfig()
    orbit = Orbit.from_tle(*make_tle(START))
    a_body = attitude_matrix(
        np.array([0.1, 0.2, 0.3, 0.927]) / np.linalg.norm([0.1, 0.2, 0.3, 0.927])
    )
    for _ in range(200):
        one_step(hk, config, orbit, START, a_body)
    times = []
    for i in range(3000):
        t0 = time.perf_counter()
        one_step(hk, config, orbit, START + i, a_body)
        times.append(time.perf_counter() - t0)
    us = np.array(times) * 1e6
    print(
        "ADS processing + models step (IGRF degree 13, albedo model): "
        f"median {np.median(us):.0f} µs, p95 {np.percentile(us, 95):.0f} µs over {len(us)} steps"
    )


if __name__ == "__main__":
    main()
