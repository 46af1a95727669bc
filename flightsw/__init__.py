"""Flight software of the AAU CubeSat ADCS: everything that runs on the OBC."""

__version__ = "0.1.0"
