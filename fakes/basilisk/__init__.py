"""A second truth world on Basilisk's physics (the ``basilisk`` extra)."""

from fakes.basilisk.world import BasiliskUnavailable, BasiliskWorld

__all__ = ["BasiliskUnavailable", "BasiliskWorld"]
