"""On-board reference models (S4): time scales, frames, orbit, Sun, IGRF, albedo.

Each module is usable on its own; the truth world in ``fakes`` uses the same IGRF and
frame code at higher degree, so the two differ only where the flight model is simplified.
"""
