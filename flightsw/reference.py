"""Reference attitudes per mode, and the error the PIC's control law is fed (module 2).

* PS (ADS report §3.2, fig. 3.2): the corner shared by three solar-panel faces points at the
  Sun. Panels sit on every face but +X (the camera face); this project uses the corner of
  −X, +Y and +Z, the body direction ``(−1, +1, +1)/√3``. A direction alone leaves the
  rotation about it free; the second constraint is that the body +Z axis lies as close as
  it can to the orbit normal, which keeps the attitude inertially fixed over an orbit.
  The power does not depend on that rotation, so the magnetorquer laws hold it with a
  lower priority than the pointing (``hal.pic.control.prioritised_torque``).
* PS's slew: far from the Sun (the Sun's return after an eclipse shows how far the estimate
  drifted through it), the smallest turn that puts the Sun corner on the Sun, with the
  rotation about the Sun line left where the estimate has it (:func:`smallest_turn_onto`);
  the OBC flies it stiffer than PS's hold (:mod:`flightsw.guidance`).
* CAM (§3.2): the camera axis +X points from the satellite to the target site on the
  ground. The rotation about the camera axis does not matter for the photo, so it is left
  where the body has it: the second constraint is body +Z as near as it can be to where
  the estimate has it now, and the reference is the smallest turn that puts the camera on
  the target. (The first version held +Z towards the orbit normal here too. Following
  that roll as the line of sight turns needs torque about the camera axis, and the field
  on this pass lies within 15–40° of that axis. Magnetorquers cannot make that torque, so
  the roll error grew by the line of sight's 0.33°/s. Its torque demand then crowded out
  the pointing torque: 42° RMS over the photo window.)

The error sent to the PIC is the body attitude relative to the reference,
``δq = q ⊗ q_ref⁻¹`` (scalar last, ``δq₄ ≥ 0``), and the body rate relative to the
reference rate (inertial references: zero).
"""

from __future__ import annotations

import math

import numpy as np

from flightsw.ads.deterministic import quaternion_from_matrix, triad
from flightsw.ads.models import frames
from flightsw.ads.quaternion import attitude_matrix, conjugate, multiply, vector_angle
from flightsw.constants import EARTH_RADIUS_M
from flightsw.vec import cross3, norm
from hal.icd.pointing import CAMERA_AXIS_BODY, SUN_CORNER_BODY
from hal.icd.protocol import Reference

Z_BODY = np.array([0.0, 0.0, 1.0])


def orbit_normal(r_eci: np.ndarray, v_eci: np.ndarray) -> np.ndarray:
    h = cross3(r_eci, v_eci)
    return h / norm(h)


def point_and_constrain(
    axis_body: np.ndarray, target_eci: np.ndarray, normal_eci: np.ndarray
) -> np.ndarray:
    """The attitude putting ``axis_body`` on ``target_eci`` exactly and body +Z as near the
    orbit normal as that allows (TRIAD on the two pairs)."""
    return triad(axis_body, Z_BODY, target_eci / norm(target_eci), normal_eci)


def power_save_reference(sun_eci: np.ndarray, r_eci: np.ndarray, v_eci: np.ndarray) -> np.ndarray:
    return point_and_constrain(SUN_CORNER_BODY, sun_eci, orbit_normal(r_eci, v_eci))


def smallest_turn_onto(
    a_est: np.ndarray, axis_body: np.ndarray, target_eci: np.ndarray
) -> tuple[np.ndarray, float]:
    """The attitude (quaternion) nearest the estimate's (``a_est``, its attitude matrix)
    that puts ``axis_body`` on ``target_eci``, and the angle of that turn (rad): the
    rotation about the target is left where it is. ``R`` turns the target's direction in
    the body onto the axis about their cross product (Rodrigues), ``A_ref = R A_est``."""
    seen = a_est @ (target_eci / norm(target_eci))
    angle = vector_angle(seen, axis_body)
    k = cross3(seen, axis_body)
    n = float(norm(k))
    if n < 1e-12:  # on the axis, or opposite it: any axis across it turns it the same
        k = cross3(axis_body, np.array([1.0, 0.0, 0.0]))
        if float(norm(k)) < 1e-6:
            k = cross3(axis_body, np.array([0.0, 1.0, 0.0]))
        n = float(norm(k))
    k = k / n
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    turn = np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)
    return quaternion_from_matrix(turn @ a_est), angle


def site_eci_m(latitude_deg: float, longitude_deg: float, unix_time: float) -> np.ndarray:
    """A site on a spherical Earth, in TEME."""
    lat, lon = math.radians(latitude_deg), math.radians(longitude_deg)
    ecef = EARTH_RADIUS_M * np.array(
        [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]
    )
    return frames.ecef_to_teme(unix_time) @ ecef


def camera_reference(
    latitude_deg: float,
    longitude_deg: float,
    unix_time: float,
    r_eci: np.ndarray,
    z_eci: np.ndarray,
) -> np.ndarray:
    """The camera on the line of sight to the site, body +Z as near ``z_eci`` as that
    allows. The OBC passes the current estimate's +Z, so the roll about the camera axis
    is left where it is."""
    line_of_sight = site_eci_m(latitude_deg, longitude_deg, unix_time) - r_eci
    return point_and_constrain(CAMERA_AXIS_BODY, line_of_sight, z_eci)


def reference_rate(q_ref: np.ndarray, q_ref_next: np.ndarray, dt: float) -> np.ndarray:
    """Angular rate of a moving reference frame, in that frame, from two samples ``dt``
    apart: the rotation vector of ``q_ref_next ⊗ q_ref⁻¹`` over ``dt``."""
    d = multiply(q_ref_next, conjugate(q_ref))
    if d[3] < 0:
        d = -d
    s = float(norm(d[:3]))
    if s == 0.0:
        return np.zeros(3)
    angle = 2.0 * math.atan2(s, float(d[3]))
    return d[:3] / s * angle / dt


def error_reference(
    q: np.ndarray,
    w: np.ndarray | None,
    q_ref: np.ndarray,
    w_ref: np.ndarray | None = None,
) -> Reference:
    """Module 2 payload: ``δq = q ⊗ q_ref⁻¹`` and the body rate relative to the
    reference's, ``δω = ω − A(δq) ω_ref`` (``w_ref`` in the reference frame; None: an
    inertial reference)."""
    dq = multiply(q, conjugate(q_ref))
    dq = dq / norm(dq)
    if dq[3] < 0:
        dq = -dq
    rate = np.zeros(3) if w is None else np.asarray(w, dtype=float)
    if w_ref is not None:
        rate = rate - attitude_matrix(dq) @ np.asarray(w_ref, dtype=float)
    return Reference(tuple(dq), (float(rate[0]), float(rate[1]), float(rate[2])))
