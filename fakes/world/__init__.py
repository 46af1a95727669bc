"""The truth world: orbit, Sun, eclipse, magnetic field, albedo, attitude dynamics.

More faithful than the on-board models it judges: precise Sun (ERFA), conical eclipse,
IGRF-14 to degree 13 plus optional crustal/external field error, albedo integrated over
the visible sunlit Earth, rigid-body dynamics with disturbance torques.
"""

from fakes.world.world import World, WorldConfig, WorldState

__all__ = ["World", "WorldConfig", "WorldState"]
