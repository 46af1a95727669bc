"""TS4.4, the albedo correction (ADS report §8.2.2).

Set-up as the report's: 21 June 2003, the satellite held inertially at q_CAM (camera away
from the Sun) or q_PS (a corner of three panels towards it) of eq. 8.6, one orbit. The
sun sensors see the truth world's albedo; the sun vector the OBC measures is rotated into
ECI with the known attitude and compared with the Sun:

* ``none``: the measured vector against the true Sun;
* ``report``: the measured vector against the report's corrected reference (the sun model
  plus 30 % of nadir, §8.2.2), which is the pair attitude determination would use;
* ``model``: the vector measured after the predicted albedo currents are removed, against
  the true Sun. The prediction uses the on-board orbit and sun models and the attitude (in
  this test the known one, as in the report's; the ``model_attitude_error_5deg`` extra
  shows the cost of a 5° wrong attitude).

RMS over the seconds in full sunlight while albedo reaches the sensors (the report's
"interval when the sun sensors are exposed to albedo"). The orbit is noon-midnight
(β ≈ 0), the case with the most albedo; ``--raan-deg`` moves it.

``--truth table`` flies the report's uniform Earth (reflectivity 0.30) against the model at
the same uniform 0.30: the model tested against itself. ``--truth dispersed`` flies the
CERES 1° map with a day's weather (``--clouds``, default ±0.12) against the on-board model
over its 5° map (``albedo_map``): the honest case.
"""

from __future__ import annotations

import math
import time

import numpy as np

from fakes.world import WorldConfig
from fakes.world.albedo import CERES_1DEG
from fakes.world.orbit import make_tle
from fakes.world.spacecraft import Spacecraft
from flightsw.ads import processing
from flightsw.ads.config import AlbedoCorrection, ProcessingConfig
from flightsw.ads.models import albedo, frames, sun
from flightsw.ads.models.orbit import Orbit
from flightsw.ads.quaternion import attitude_matrix, from_axis_angle, multiply, vector_angle
from tools.sim.harness import Loop, Progress, rms, sun_plane_raan
from tools.sim.scenario import start_unix
from tools.sim.ts5 import DISPERSED_WEATHER

ATTITUDES = {
    "cam": from_axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(270.0)),  # eq. 8.6
    "ps": from_axis_angle(np.array([0.0, 0.0, 1.0]), math.radians(225.0)),
}


def run(
    duration_s: float | None = None,
    seed: int = 0,
    raan_deg: float | None = None,
    clouds: float | None = None,
    reflectivity: float = 0.30,
    truth: str = "table",
    world: str = "own",
    year: int | None = None,
) -> dict:
    wall = time.perf_counter()
    if truth not in ("table", "dispersed"):
        raise ValueError(f"truth must be 'table' or 'dispersed', got {truth!r}")
    honest = truth == "dispersed"
    if clouds is None:
        clouds = DISPERSED_WEATHER if honest else 0.0
    start = start_unix(year, world)
    if raan_deg is None:
        raan = sun_plane_raan(start)  # noon-midnight
    else:
        raan = math.radians(raan_deg)
    tle = make_tle(start, raan_rad=raan)
    period = 2 * math.pi / (float(tle[1][52:63]) * 2 * math.pi / 86400.0)
    duration = duration_s if duration_s is not None else period
    onboard = Orbit.from_tle(*tle)
    rng = np.random.default_rng(seed)
    wrong = from_axis_angle(rng.normal(size=3), math.radians(5.0))
    result: dict = {
        "scenario": "ts4.4",
        "duration_s": duration,
        "sun_vector_error_deg": {},
        "samples": {},
        "extras": {},
    }
    for name, q in ATTITUDES.items():
        config = WorldConfig(
            start_unix=start,
            tle=tle,
            q0=tuple(q),
            w0_rad_s=(0.0, 0.0, 0.0),
            gravity_gradient=False,
            solar_radiation=False,
            aerodynamic=False,
            spacecraft=Spacecraft(residual_dipole_am2=(0.0, 0.0, 0.0)),
            albedo_map=CERES_1DEG if honest else None,  # None: the report's uniform Earth
            albedo_reflectivity=reflectivity,
            albedo_weather=clouds,
            seed=seed,
            engine=world,
        )
        loop = Loop.build(config, seed=seed)
        errors: dict[str, list[float]] = {"none": [], "report": [], "model": [], "model_5deg": []}
        progress = Progress(f"ts4.4 {name}", duration)
        cfg_off = ProcessingConfig(albedo_correction=AlbedoCorrection.OFF)
        # table 11.1: the report's S3.6 difference of opposite faces; a drawn truth: the
        # flight default, the face the Sun is on
        cfg_model = ProcessingConfig(
            albedo_correction=AlbedoCorrection.MODEL, sun_lit_faces_only=honest
        )
        a_true = attitude_matrix(q)
        a_wrong = attitude_matrix(multiply(wrong, q))
        while loop.elapsed < duration:
            state = loop.advance(1.0)
            progress.update(loop.elapsed)
            hk = loop.pic.read_housekeeping()
            if state.eclipse_fraction < 1.0 or float(np.max(state.albedo_w_m2)) < 1.0:
                continue
            t = state.t
            r_km, _ = onboard.position_velocity(t)
            r_m = r_km * 1e3
            s_model = sun.sun_direction(t)
            plain = processing.process(hk, cfg_off)
            if not plain.sun.valid:
                continue
            measured_eci = a_true.T @ plain.sun.vector
            errors["none"].append(math.degrees(vector_angle(measured_eci, state.sun_eci)))
            reference = albedo.report_correction(s_model, r_m, 0.30)
            errors["report"].append(math.degrees(vector_angle(measured_eci, reference)))
            for key, a_believed in (("model", a_true), ("model_5deg", a_wrong)):
                rho = (
                    albedo.map_reflectivity(frames.teme_to_ecef(t))
                    if honest
                    else cfg_model.albedo_reflectivity
                )
                predicted = albedo.predicted_albedo_currents_a(r_m, s_model, a_believed, rho)
                corrected = processing.process(hk, cfg_model, albedo_currents_a=predicted)
                if corrected.sun.valid:
                    v = a_true.T @ corrected.sun.vector
                    errors[key].append(math.degrees(vector_angle(v, state.sun_eci)))
        progress.close()
        result["sun_vector_error_deg"][name] = {
            k: rms(errors[k]) for k in ("none", "report", "model")
        }
        result["samples"][name] = len(errors["none"])
        result["extras"].setdefault("p95_deg", {})[name] = {
            k: (float(np.percentile(v, 95)) if v else None) for k, v in errors.items()
        }
        result["extras"].setdefault("model_attitude_error_5deg", {})[name] = rms(
            errors["model_5deg"]
        )
        result["extras"].setdefault("max_deg", {})[name] = {
            k: (max(v) if v else None) for k, v in errors.items()
        }
    result["extras"]["truth_reflectivity"] = reflectivity
    result["extras"]["truth_cloud_variation"] = clouds
    result["conditions"] = {
        "truth": truth,
        "truth_albedo": "CERES 2018 1° map + weather" if honest else f"uniform {reflectivity}",
        "onboard_albedo": "CERES 2018 5° map" if honest else f"uniform {reflectivity}",
        "weather": clouds,
        "seed": seed,
        "world": world,
        "start_unix": start,
    }
    result["wall_s"] = time.perf_counter() - wall
    return result
