"""The satellite as it was built: what the truth world flies, not what the flight software
believes.

Every number the flight software also has a belief about lives here as the truth's own:
the inertia tensor with its products, the centre of mass, the residual dipole, the faces'
optical and drag properties, and each sensor's gain, bias, mounting and non-orthogonality.
:func:`nominal` is the design of the ADS report (eq. 6.2, 6.3; the board's mounting of
:mod:`hal.icd.board`); :mod:`fakes.world.dispersions` draws an as-built one around it. The
flight software is configured from its own defaults and a stated ground calibration, never
from these.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fakes.world.vec import small_rotation

# ADS report eq. 6.2: the principal moments of the design (kg·m²) and eq. 6.3, the rotation
# of body vectors into the principal frame (printed to four decimals; orthonormalised here).
DESIGN_PRINCIPAL_INERTIA_KG_M2 = (1.983221309e-3, 2.100895792e-3, 1.882314372e-3)
DESIGN_BODY_TO_PRINCIPAL_PRINTED = (
    (0.9790, 0.2031, -0.0183),
    (-0.2031, 0.9791, 0.0001),
    (0.0179, 0.0037, 0.9998),
)
FACE_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)


def orthonormalised(m) -> np.ndarray:
    """The rotation nearest ``m`` (its polar factor)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=float))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def design_inertia_body() -> np.ndarray:
    a = orthonormalised(DESIGN_BODY_TO_PRINCIPAL_PRINTED)
    return a.T @ np.diag(DESIGN_PRINCIPAL_INERTIA_KG_M2) @ a


@dataclass(frozen=True)
class Face:
    """A flat plate: outward normal (SCB), area, centre (m from the body's geometric
    centre), and the fractions of the light it reflects specularly and diffusely (the rest
    is absorbed)."""

    normal: tuple[float, float, float]
    area_m2: float
    centre_m: tuple[float, float, float]
    specular: float = 0.05
    diffuse: float = 0.10


def box_faces(size_m=(0.1, 0.1, 0.1), specular=(0.05,) * 6, diffuse=(0.10,) * 6) -> tuple:
    """The six faces of a box, in the order of :data:`FACE_NORMALS`."""
    size = np.asarray(size_m, dtype=float)
    faces = []
    for i, n in enumerate(FACE_NORMALS):
        axis = int(np.argmax(np.abs(n)))
        others = [j for j in range(3) if j != axis]
        area = float(size[others[0]] * size[others[1]])
        faces.append(
            Face(tuple(n), area, tuple(n * size / 2), float(specular[i]), float(diffuse[i]))
        )
    return tuple(faces)


@dataclass(frozen=True)
class SensorTruth:
    """Each sensor as built (the flight software's calibration sees none of these).

    * sun sensors: gain against the data sheet, a small mounting rotation (rotation vector,
      rad) of the normal;
    * magnetometer: the scale of each axis, a misalignment and non-orthogonality (the matrix
      ``I + E`` acting on the field in the magnetometer frame), and a body-fixed field of
      the satellite's own (hard iron, T, magnetometer frame) that set/reset cannot remove;
    * thermistors: the chain's bias (°C; 1 °C is the report's prototype, §5.3.4);
    * coils: the dipole actually made against the design's turns × area × current.
    """

    sun_gain: tuple[float, ...] = (1.0,) * 6
    sun_mounting_rad: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * 6
    mag_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    mag_misalignment: tuple[tuple[float, float, float], ...] = ((0.0,) * 3,) * 3
    mag_bias_t: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thermistor_bias_c: tuple[float, ...] = (1.0,) * 6
    coil_gain: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def sun_normal(self, index: int, nominal: np.ndarray) -> np.ndarray:
        return small_rotation(self.sun_mounting_rad[index]) @ nominal

    def mag_matrix(self) -> np.ndarray:
        """Field in the magnetometer's nominal axes -> what the three bridges sense."""
        return np.diag(self.mag_scale) @ (np.eye(3) + np.asarray(self.mag_misalignment))


@dataclass(frozen=True)
class Spacecraft:
    inertia_kg_m2: tuple[tuple[float, float, float], ...] = field(
        default_factory=lambda: tuple(map(tuple, design_inertia_body()))
    )
    centre_of_mass_m: tuple[float, float, float] = (0.002, -0.003, 0.004)  # from the centre
    residual_dipole_am2: tuple[float, float, float] = (1e-3, -5e-4, 8e-4)
    faces: tuple[Face, ...] = field(default_factory=box_faces)
    drag_coefficient: float = 2.2
    mass_kg: float = 1.0
    sensors: SensorTruth = field(default_factory=SensorTruth)

    def __post_init__(self) -> None:
        j = np.asarray(self.inertia_kg_m2, dtype=float)
        if j.shape != (3, 3) or not np.allclose(j, j.T):
            raise ValueError("inertia must be a symmetric 3×3 tensor")
        moments = np.linalg.eigvalsh(j)
        if moments.min() <= 0 or 2 * moments.max() > moments.sum() + 1e-15:
            raise ValueError(f"inertia is not a rigid body's: principal moments {moments}")

    @property
    def inertia(self) -> np.ndarray:
        return np.asarray(self.inertia_kg_m2, dtype=float)


def nominal() -> Spacecraft:
    return Spacecraft()
