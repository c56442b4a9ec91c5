"""The world's geometry and queries live in :mod:`apfcli.engine.world`; this module keeps the import path
that planners and scripts written against apf 0.1 use."""

from apfcli.engine.geometry import point_segment_distance, segment_segment_distance
from apfcli.engine.world import WALL_NAMES, MovingDiscs, StaticGeometry, Sweep, SweepMany, World

__all__ = [
    "WALL_NAMES",
    "MovingDiscs",
    "StaticGeometry",
    "Sweep",
    "SweepMany",
    "World",
    "point_segment_distance",
    "segment_segment_distance",
]
