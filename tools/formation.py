"""``adcs formation``: a ring of satellites kept equally spaced by differential drag.

Nonlinear orbits (two-body and drag ``F = −u|v|v``, optionally J2, solar radiation
pressure, an exponential atmosphere and a density error) for N satellites, integrated
together by RK4; the controller of :mod:`flightsw.formation.controller` runs every
``--period`` seconds on filtered angles between neighbours (the difference of their
arguments of latitude).
"""

from __future__ import annotations

import math
import time

import numpy as np

from fakes.world.ephemeris import eclipse_fraction, sun_position_teme
from fakes.world.orbit import (
    EARTH_EQUATORIAL_RADIUS_M,
    MU_EARTH,
    NumericalOrbit,
    solar_radiation_acceleration,
)
from flightsw.formation import attitude as fa
from flightsw.formation import controller as fc
from tools.sim.harness import Progress

DAY = 86400.0
START_UNIX = 1_750_507_200.0  # 2025-06-21 12:00 UTC: where the Sun is when --srp is on


def initial_states(n: int, radius_m: float, start: str, rng) -> np.ndarray:
    v = math.sqrt(MU_EARTH / radius_m)
    inc = math.radians(97.8)
    if start == "same":
        phases = np.zeros(n)
    else:
        phases = np.sort(rng.uniform(0, 2 * math.pi, n))[::-1]
    states = np.zeros((n, 6))
    for i, ph in enumerate(phases):
        # satellite i ahead of i+1: phases decrease along the index
        r = radius_m * np.array(
            [math.cos(ph), math.sin(ph) * math.cos(inc), math.sin(ph) * math.sin(inc)]
        )
        vel = v * np.array(
            [-math.sin(ph), math.cos(ph) * math.cos(inc), math.cos(ph) * math.sin(inc)]
        )
        states[i] = np.concatenate([r, vel])
    return states


def neighbour_angles(states: np.ndarray) -> np.ndarray:
    """Angle by which satellite i leads satellite i+1, measured about their own orbit
    normal: J2 turns the orbital plane (about a degree a day), so no fixed frame will do."""
    r, v = states[:, :3], states[:, 3:]
    lead, follow = r[:-1], r[1:]
    normal = np.cross(lead, v[:-1])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    sine = np.einsum("ij,ij->i", np.cross(follow, lead), normal)
    cosine = np.einsum("ij,ij->i", follow, lead)
    return np.arctan2(sine, cosine)


def run(
    sats: int = 2,
    spacing_deg: float = 60.0,
    algorithm: str = "global",
    days: float = 230.0,
    start: str = "same",
    j2: bool = False,
    density_error: float = 0.0,
    seed: int = 0,
    step_s: float = 60.0,
    period_s: float = 600.0,
    derivative_factor: float = 1.0,
    exponential_atmosphere: bool = False,
    plan_share: float | None = None,
    srp: bool = False,
    keep_series: bool = False,
    progress: bool = True,
) -> dict:
    wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    cfg = fc.FormationConfig(
        spacing_deg=spacing_deg,
        derivative_factor=derivative_factor,
        period_s=period_s,
        plan_share=plan_share,
    )
    gain = cfg.gain()
    radius = cfg.radius_m
    states = initial_states(sats, radius, start, rng)
    u = np.full(sats, cfg.u_min if algorithm == "global" else cfg.u_medium)
    density_scale = 1.0 + density_error  # the truth's density against the model's
    rho0_alt = radius - EARTH_EQUATORIAL_RADIUS_M

    def drag_u(t, s):
        if not exponential_atmosphere:
            return u * density_scale
        alt = np.linalg.norm(s[:, :3], axis=1) - EARTH_EQUATORIAL_RADIUS_M
        return u * density_scale * np.exp(-(alt - rho0_alt) / 71.835e3)

    sun, sun_distance = sun_position_teme(START_UNIX)  # moved once per control period

    def radiation(t, s):
        """Eq. 4.6 on the area each satellite shows for its drag command (the box shows
        the Sun an area of the same size), by the visible fraction of the solar disk."""
        lit = [eclipse_fraction(r, sun, sun_distance) for r in s[:, :3]]
        return solar_radiation_acceleration(sun, fa.area_for_drag(u), cfg.mass_kg, lit=lit)

    orbit = NumericalOrbit(
        states, mass_kg=cfg.mass_kg, j2=j2, drag_u=drag_u, srp=radiation if srp else None
    )
    filters = [
        (fc.LowPass2(cfg.cutoff_hz, period_s), fc.LowPass2(cfg.cutoff_hz, period_s))
        for _ in range(sats - 1)
    ]
    ref = math.radians(spacing_deg)
    duration = days * DAY
    steps_per_control = max(1, round(period_s / step_s))
    h = period_s / steps_per_control
    times, angles, commands = [], [], []
    saturated = 0
    controls = 0
    previous = None
    plans = None  # one planned path per neighbour pair, from the first measured angles
    bar = Progress(f"formation {sats} sats {algorithm}", duration) if progress else None
    while orbit.t < duration:
        if srp:
            sun, sun_distance = sun_position_teme(START_UNIX + orbit.t)
        theta = neighbour_angles(orbit.states)  # i ahead of i+1
        if start == "same" and previous is None:
            theta = np.zeros(sats - 1)
        if previous is not None:
            step = np.mod(theta - previous + math.pi, 2 * math.pi) - math.pi
            theta = previous + step  # unwrap
        previous = theta
        measured_rate = []
        filtered = []
        for k, (f_theta, _) in enumerate(filters):
            value = f_theta.update(float(theta[k]))
            filtered.append(value)
            measured_rate.append(f_theta.rate)
        filtered = np.array(filtered)
        rate = np.array([fr.update(mr) for (_, fr), mr in zip(filters, measured_rate, strict=True)])
        if cfg.plan_share is None:
            path, path_rate, path_accel = np.full(sats - 1, ref), 0.0, 0.0
        else:
            if plans is None:
                a = cfg.plan_acceleration(sats)
                plans = [fc.plan_angle(float(x), ref, orbit.t, a) for x in filtered]
            path, path_rate, path_accel = np.array([p.at(orbit.t) for p in plans]).T
        # u_{i+1} − u_i: satellite i+1 behind i; more drag on i+1 makes it gain on i,
        # closing θ_i — the sign of eq. 4.21 (θ̈ = C(u₂ − u₁)) for θ measured as i ahead;
        # the path's acceleration is flown by feedforward, θ̈ = −C (u_{i+1} − u_i)
        differences = -fc.neighbour_law(gain, filtered - path, rate - path_rate)
        differences -= path_accel / cfg.c
        # "wanted": the same allocation without the drag limits, to count saturation
        if algorithm == "global":
            wanted = fc.global_allocation(differences, cfg.u_min, math.inf)
            u[:] = fc.global_allocation(differences, cfg.u_min, cfg.u_max)
        else:
            wanted = fc.distributed_allocation(differences, cfg.u_medium, -math.inf, math.inf)
            u[:] = fc.distributed_allocation(differences, cfg.u_medium, cfg.u_min, cfg.u_max)
        controls += 1
        saturated += int(np.any(np.abs(wanted - u) > 1e-3 * cfg.u_min))
        times.append(orbit.t)
        angles.append(np.degrees(theta))
        commands.append(u.copy())
        for _ in range(steps_per_control):
            orbit.step(h)
        if bar:
            bar.update(orbit.t)
    if bar:
        bar.close()
    t = np.array(times)
    angles = np.array(angles)
    commands = np.array(commands)
    band = 0.02 * spacing_deg
    settling = []
    for k in range(sats - 1):
        outside = np.nonzero(np.abs(angles[:, k] - spacing_deg) > band)[0]
        if len(outside) == 0:
            settling.append(0.0)
        elif outside[-1] + 1 < len(t):
            settling.append(float(t[outside[-1] + 1] / DAY))
        else:
            settling.append(None)
    final = angles[-1] - spacing_deg
    result = {
        "sats": sats,
        "spacing_deg": spacing_deg,
        "algorithm": algorithm,
        "days": days,
        "start": start,
        "j2": j2,
        "srp": srp,
        "density_error": density_error,
        "step_s": step_s,
        "derivative_factor": derivative_factor,
        "plan_share": plan_share,
        "plan_days": [p.duration_s / DAY for p in plans] if plans else None,
        "settling_time_days": settling,
        "final_error_deg": {
            "max": float(np.max(np.abs(final))),
            "rms": float(np.sqrt(np.mean(final**2))),
        },
        "overshoot_deg": overshoot_deg(angles, spacing_deg),
        "saturated_fraction": saturated / max(1, controls),
        "u_final_kg_m": [float(x) for x in commands[-1]],  # ½ ρ C_D A of each satellite
        "wall_s": time.perf_counter() - wall,
    }
    if keep_series:
        result["series"] = {"t": t, "angles": angles, "u": commands}
    return result


def overshoot_deg(angles: np.ndarray, reference_deg: float) -> float:
    """How far an angle went past its reference, on the far side from where it started
    (0 when none crossed it): the overshoot of a step response, never negative."""
    start = angles[0] - reference_deg
    past = -np.sign(start)[None, :] * (angles - reference_deg)  # > 0: beyond the reference
    return float(max(0.0, np.max(past)))


def plot(series: dict, result: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    days = series["t"] / DAY
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    a1.plot(days, series["angles"], lw=0.8)
    a1.axhline(result["spacing_deg"], color="k", ls="--", lw=0.5)
    a1.set_ylabel("angle to the next satellite [°]")
    reference = "step to the reference"
    if result.get("plan_share"):
        reference = f"planned path asking {result['plan_share']:g} of the differential drag"
    a1.set_title(f"{result['sats']} satellites, {result['algorithm']} algorithm, {reference}")
    a2.plot(days, series["u"], lw=0.8)
    a2.set_ylabel("drag command u [kg/m]")
    a2.set_xlabel("time [days]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
