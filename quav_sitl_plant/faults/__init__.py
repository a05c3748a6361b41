"""Faults the plant can inject into a flight: one model, three ways in (scenario timeline, Zenoh, MAVLink).

- catalogue.py: every kind, its targets and parameters; `parse_fault` checks a request of any origin
- schedule.py:  `FaultSchedule`, which faults act at each plant step, and the events of their transitions
- effects.py:   what rotor and wrench faults do to the physics
- wind.py:      mean wind + Dryden gusts, and the drag model they act through
- channels.py:  what sensor and link faults do to a stream of samples or frames
"""
from .catalogue import KINDS, Fault, FaultError, parse_fault
from .schedule import FaultSchedule

__all__ = ["KINDS", "Fault", "FaultError", "FaultSchedule", "parse_fault"]
