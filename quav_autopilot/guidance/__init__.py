"""Guidance: the paper's 7th-order time law, path primitives (line, helix) and missions.

Pure numerics (plus the mission file loader); everything is in world NED, SI units.
"""
from .mission import (HelixItem, HoldItem, Item, LineItem, Mission, load_mission, mission_from_dict,
                      paper_mission)
from .primitives import AXES, Helix, Line, chain, helix_frame
from .reference import Reference
from .time_law import S_DOT_PEAK, septic, time_law

__all__ = [
    "AXES", "Helix", "HelixItem", "HoldItem", "Item", "Line", "LineItem", "Mission", "Reference",
    "S_DOT_PEAK", "chain", "helix_frame", "load_mission", "mission_from_dict", "paper_mission",
    "septic", "time_law",
]
