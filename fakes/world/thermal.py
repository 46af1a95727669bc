"""Face temperatures: one lumped node per face, coupled to the body (the sun-sensor
temperatures of ADS §5.3). Heated by absorbed sunlight, albedo and Earth infrared,
cooled by radiation to space; explicit Euler is stable for the step sizes used here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STEFAN_BOLTZMANN = 5.670374419e-8
EARTH_IR_W_M2 = 237.0


@dataclass
class FaceThermalModel:
    face_area_m2: float = 0.01
    heat_capacity_j_k: float = 60.0  # panel, cells and sensor of one face
    absorptivity: float = 0.88
    emissivity: float = 0.85
    coupling_w_k: float = 0.4  # conduction between a face and the body
    body_heat_capacity_j_k: float = 400.0
    internal_power_w: float = 1.5
    temperatures_c: np.ndarray = field(default_factory=lambda: np.full(6, 15.0))
    body_temperature_c: float = 15.0

    def step(self, dt: float, absorbed_w_m2: np.ndarray, earth_view: np.ndarray) -> None:
        """``absorbed_w_m2``: sunlight + albedo on each face; ``earth_view``: view factor."""
        t_k = self.temperatures_c + 273.15
        heat_in = self.face_area_m2 * (
            self.absorptivity * absorbed_w_m2 + self.emissivity * EARTH_IR_W_M2 * earth_view
        )
        heat_out = self.face_area_m2 * self.emissivity * STEFAN_BOLTZMANN * t_k**4
        conduction = self.coupling_w_k * (self.body_temperature_c - self.temperatures_c)
        self.temperatures_c = self.temperatures_c + dt * (heat_in - heat_out + conduction) / (
            self.heat_capacity_j_k
        )
        body_in = self.internal_power_w - conduction.sum()
        self.body_temperature_c += dt * body_in / self.body_heat_capacity_j_k
