"""Benchmark: our closed loop beside a Basilisk simulation of the same scenario, in one
process tree, interleaved.

    python -m tools.bench_basilisk [--duration 3600] [--repeat 3] [--dt 0.1]
                                   [--basilisk-map 1|5] [--json F]

The shared scenario is the first hour of ``adcs sim mission`` (seed 0, 21 June 2026 for
WMM2025's span): the deployment tumble, B-dot detumbling, then sun pointing with the
magnetorquers; sensors and environment at 1 Hz, the same orbit (the TLE's state flown
with J2), the same CERES 1° albedo map.

* **ours**: ``tools.sim.closed_loop`` — the whole flight software (ADCS thread, ADS with
  its EKF, mode machine, housekeeping store), the emulated PIC with its control laws and
  its Appendix G codec, and our truth world (RK4 at 0.1 s, IGRF-14 with crustal and
  external field, CERES albedo with weather, thermal, J2 and drag);
* **Basilisk** (bsk): ``spacecraft`` with J2 gravity (RK4 at ``--dt``), ``magneticFieldWMM``,
  ``eclipse``, ``albedo`` on the CERES 1° map, six ``coarseSunSensor``\\ s with albedo, a
  ``magnetometer``, ``MtbEffector``; the Sun and the Earth's rotation written each second
  (there is no SPICE here: ``fakes.basilisk.ephemeris``, as our Basilisk world does); and a
  1 Hz Python module with a B-dot law then a sun-pointing law on the sun sensors, as a
  Basilisk user would write it. Basilisk runs its own scheduler.

``--basilisk-map 5`` gives Basilisk CERES' 5° map instead (what the issue first measured
it with): its albedo module's cost grows with the map's cells, ours does not (our world
integrates 2,880 cells of the visible cap over the 1° map, whatever the map).

Each side runs in a fresh subprocess (its imports and set-up timed apart from the flying),
alternately, ``--repeat`` times; the medians and the ratio of the simulation speeds are
printed. Without ``bsk`` installed the benchmark says so and exits with 0.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time

YEAR = 2026


def _setup(duration: float):
    from tools.sim.scenario import SCENARIOS, Setup, build

    return build(Setup(SCENARIOS["mission"], seed=0, duration_s=duration, year=YEAR))


def run_ours(duration: float) -> dict:
    started = time.perf_counter()
    from tools.sim import closed_loop

    imported = time.perf_counter()
    report = closed_loop.run("mission", seed=0, duration=duration, year=YEAR)
    done = time.perf_counter()
    return {
        "import_s": imported - started,
        "run_s": done - imported,  # set-up (ground's photo plan) and flying
        "modes_visited": report["modes_visited"],
    }


def run_basilisk(duration: float, dt: float, albedo_map=None) -> dict:
    started = time.perf_counter()
    try:
        from Basilisk.architecture import messaging, sysModel
        from Basilisk.simulation import (
            MtbEffector,
            albedo,
            coarseSunSensor,
            eclipse,
            magneticFieldWMM,
            magnetometer,
            spacecraft,
        )
        from Basilisk.utilities import RigidBodyKinematics as rbk
        from Basilisk.utilities import SimulationBaseClass, macros, simIncludeGravBody
    except ImportError as exc:
        return {"missing": str(exc)}
    import numpy as np

    from fakes.basilisk import ephemeris
    from fakes.basilisk.world import GRAVITY_FILE, WMM_FILE, BasiliskWorld
    from fakes.world.albedo import CERES_1DEG

    imported = time.perf_counter()
    built = _setup(duration)
    cfg = built.world
    craft = cfg.spacecraft
    start = cfg.start_unix

    sim = SimulationBaseClass.SimBaseClass()
    process = sim.CreateNewProcess("main")
    process.addTask(sim.CreateNewTask("environment", macros.sec2nano(1.0)), 30)
    process.addTask(sim.CreateNewTask("control", macros.sec2nano(1.0)), 20)
    process.addTask(sim.CreateNewTask("dynamics", macros.sec2nano(dt)), 10)

    sc = spacecraft.Spacecraft()
    sc.ModelTag = "cubesat"
    sc.hub.mHub = craft.mass_kg
    sc.hub.r_BcB_B = [[x] for x in craft.centre_of_mass_m]
    sc.hub.IHubPntBc_B = [list(row) for row in craft.inertia]
    r0, v0 = BasiliskWorld._state_at_start(cfg.tle, start)
    sc.hub.r_CN_NInit = [[x] for x in r0]
    sc.hub.v_CN_NInit = [[x] for x in v0]
    q0 = np.asarray(cfg.q0, dtype=float)  # scalar last
    sc.hub.sigma_BNInit = [[x] for x in rbk.EP2MRP([q0[3], q0[0], q0[1], q0[2]])]
    sc.hub.omega_BN_BInit = [[x] for x in cfg.w0_rad_s]

    sun_msg, earth_msg = messaging.SpicePlanetStateMsg(), messaging.SpicePlanetStateMsg()
    grav = simIncludeGravBody.gravBodyFactory()
    earth = grav.createEarth()
    earth.isCentralBody = True
    earth.useSphericalHarmonicsGravityModel(str(GRAVITY_FILE), 2)
    earth.planetBodyInMsg.subscribeTo(earth_msg)
    grav.addBodiesTo(sc)

    class Ephemeris(sysModel.SysModel):
        """The Sun and the Earth's rotation each second (what a SPICE module writes)."""

        def UpdateState(self, ns):
            t = start + ns * 1e-9
            sun = messaging.SpicePlanetStateMsgPayload()
            sun.PlanetName = "sun"
            sun.PositionVector = list(ephemeris.sun_teme_m(t))
            sun_msg.write(sun, ns)
            e = messaging.SpicePlanetStateMsgPayload()
            e.PlanetName = "earth"
            m, m_dot = ephemeris.earth_fixed_from_teme(t)
            e.J20002Pfix, e.J20002Pfix_dot = m.tolist(), m_dot.tolist()
            earth_msg.write(e, ns)

    bodies = Ephemeris()
    bodies.UpdateState(0)
    import datetime as dt_

    when = dt_.datetime.fromtimestamp(start, dt_.UTC)
    epoch = messaging.EpochMsgPayload()
    epoch.year, epoch.month, epoch.day = when.year, when.month, when.day
    epoch.hours, epoch.minutes, epoch.seconds = when.hour, when.minute, float(when.second)
    epoch_msg = messaging.EpochMsg().write(epoch)

    field = magneticFieldWMM.MagneticFieldWMM()
    field.ModelTag = "WMM"
    field.configureWMMFile(str(WMM_FILE))
    field.epochInMsg.subscribeTo(epoch_msg)
    field.planetPosInMsg.subscribeTo(earth_msg)
    field.addSpacecraftToModel(sc.scStateOutMsg)
    shadow = eclipse.Eclipse()
    shadow.sunInMsg.subscribeTo(sun_msg)
    shadow.addPlanetToModel(earth_msg)
    shadow.addSpacecraftToModel(sc.scStateOutMsg)
    alb = albedo.Albedo()
    alb.ModelTag = "albedo"
    alb.spacecraftStateInMsg.subscribeTo(sc.scStateOutMsg)
    alb.sunPositionInMsg.subscribeTo(sun_msg)
    path = CERES_1DEG if albedo_map is None else albedo_map
    alb.addPlanetandAlbedoDataModel(earth_msg, str(path.parent) + "/", path.name)
    normals = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    suns = []
    for i, n in enumerate(normals):
        css = coarseSunSensor.CoarseSunSensor()
        css.ModelTag = f"css{i + 1}"
        css.nHat_B = n
        css.fov = math.radians(80.0)
        css.scaleFactor = 1.0
        css.sunInMsg.subscribeTo(sun_msg)
        css.stateInMsg.subscribeTo(sc.scStateOutMsg)
        css.sunEclipseInMsg.subscribeTo(shadow.eclipseOutMsgs[0])
        alb.addInstrumentConfig(css.fov, css.nHat_B, [0.0, 0.0, 0.0])
        css.albedoInMsg.subscribeTo(alb.albOutMsgs[i])
        suns.append(css)
    tam = magnetometer.Magnetometer()
    tam.ModelTag = "tam"
    tam.scaleFactor = 1.0
    tam.senNoiseStd = [100e-9] * 3
    tam.stateInMsg.subscribeTo(sc.scStateOutMsg)
    tam.magInMsg.subscribeTo(field.envOutMsgs[0])

    mtb = MtbEffector.MtbEffector()
    mtb.ModelTag = "coils"
    params = messaging.MTBArrayConfigMsgPayload()
    params.numMTB = 3
    params.GtMatrix_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    params.maxMtbDipoles = [0.1, 0.1, 0.1]
    params_msg = messaging.MTBArrayConfigMsg().write(params)
    mtb.mtbParamsInMsg.subscribeTo(params_msg)
    mtb.magInMsg.subscribeTo(field.envOutMsgs[0])
    sc.addDynamicEffector(mtb)

    class Control(sysModel.SysModel):
        """B-dot (``m = -k dB/dt``) until the rate is below 0.5°/s, then the Sun corner to
        the Sun (a PD on the sun sensors' vector, ``m = B × τ / |B|²``); 0.1 A·m² a coil."""

        def __init__(self):
            super().__init__()
            self.command = messaging.MTBCmdMsg()
            self.previous = None
            self.pointing = False

        def UpdateState(self, ns):
            b = np.array(tam.tamDataOutMsg.read().tam_S)
            w = np.array(sc.scStateOutMsg.read().omega_BN_B)
            currents = np.array([c.cssDataOutMsg.read().OutputData for c in suns])
            m = np.zeros(3)
            if not self.pointing:
                if self.previous is not None:
                    m = -2.0e4 * (b - self.previous)
                self.pointing = float(np.linalg.norm(w)) < math.radians(0.5)
            elif currents.sum() > 0.1:
                s = np.asarray(normals, dtype=float).T @ currents
                s /= np.linalg.norm(s)
                corner = np.ones(3) / math.sqrt(3)
                torque = 2e-5 * np.cross(corner, s) - 2e-3 * w
                m = np.cross(b, torque) / max(float(b @ b), 1e-12)
            self.previous = b
            out = messaging.MTBCmdMsgPayload()
            out.mtbDipoleCmds = list(np.clip(m, -0.1, 0.1))
            self.command.write(out, ns)

    control = Control()
    mtb.mtbCmdInMsg.subscribeTo(control.command)
    for module in (bodies, field, shadow, alb, *suns, tam):
        sim.AddModelToTask("environment", module)
    sim.AddModelToTask("control", control)
    sim.AddModelToTask("dynamics", sc)
    sim.InitializeSimulation()
    ready = time.perf_counter()
    sim.ConfigureStopTime(macros.sec2nano(duration))
    sim.ExecuteSimulation()
    done = time.perf_counter()
    rate = np.linalg.norm(sc.scStateOutMsg.read().omega_BN_B)
    return {
        "import_s": imported - started,
        "setup_s": ready - imported,
        "run_s": done - ready,
        "pointing": control.pointing,
        "final_rate_deg_s": math.degrees(float(rate)),
    }


def _map(degrees: int):
    """The CERES map Basilisk integrates: the truth world's 1° map, or the 5° one (the
    copy the flight software carries: here only Basilisk reads it)."""
    if degrees == 1:
        return None
    from flightsw.ads.models.albedo import REFLECTIVITY_MAP

    return REFLECTIVITY_MAP


def _child(side: str, duration: float, dt: float, degrees: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "tools.bench_basilisk", "--side", side, "--duration",
         str(duration), "--dt", str(dt), "--basilisk-map", str(degrees)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_basilisk", description=__doc__)
    ap.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each side, alternately")
    ap.add_argument("--dt", type=float, default=0.1, help="Basilisk's integration step, s")
    ap.add_argument("--basilisk-map", type=int, choices=(1, 5), default=1,
                    help="the CERES map Basilisk's albedo integrates, degrees")  # fmt: skip
    ap.add_argument("--json", metavar="F", help="write the figures as JSON")
    ap.add_argument("--side", choices=("ours", "basilisk"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.side == "ours":
        print(json.dumps(run_ours(args.duration)))
        return 0
    if args.side == "basilisk":
        print(json.dumps(run_basilisk(args.duration, args.dt, _map(args.basilisk_map))))
        return 0
    try:
        import Basilisk  # noqa: F401
    except ImportError:
        print("tools.bench_basilisk: skipped: bsk is not installed (pip install "
              "'aau-adcs[basilisk]')", file=sys.stderr)  # fmt: skip
        return 0
    runs: dict[str, list[dict]] = {"ours": [], "basilisk": []}
    for k in range(args.repeat):
        for side in ("ours", "basilisk") if k % 2 == 0 else ("basilisk", "ours"):
            runs[side].append(_child(side, args.duration, args.dt, args.basilisk_map))
            r = runs[side][-1]
            print(f"{side:9s} run {k + 1}: {r['run_s']:.2f} s flying", file=sys.stderr)
    ours = statistics.median(r["run_s"] for r in runs["ours"])
    theirs = statistics.median(r["run_s"] for r in runs["basilisk"])
    out = {
        "scenario": f"mission seed 0, first {args.duration:.0f} s, June {YEAR}",
        "basilisk_dt_s": args.dt,
        "albedo_maps": f"ours CERES 1°, Basilisk CERES {args.basilisk_map}°",
        "ours_median_s": round(ours, 2),
        "basilisk_median_s": round(theirs, 2),
        "ours_x_real_time": round(args.duration / ours, 1),
        "basilisk_x_real_time": round(args.duration / theirs, 1),
        "our_speed_over_basilisks": round(theirs / ours, 2),
        "runs": runs,
    }
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            f.write(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
