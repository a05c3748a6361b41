"""Drives a Plant's physics from a FaultSchedule: called once before every step.

Rotor faults are handed to the plant when the active set changes. The fault wrench is re-evaluated
every step while anything in it varies (a ramp, a sine, wind drag on the current airspeed, a payload's
weight lever on the current attitude) and held otherwise; the plant applies it over the step (zero-order
hold, as it does its own wrench). With no fault active nothing is computed at all.

The terms of a step depend only on the plant's time, state and release and on the schedule, all known
once the step before has been integrated: the HIL link sets them right after it sends a sample, while the
autopilot computes its answer, not on the answer's path (hil.py: prepare). `ready_for(plant)` says whether
they still hold; a step's wind is drawn once, so setting its terms again gives the same numbers.

The disturbance it makes, in the estimator's frames, is kept for the truth log: `force_world` [N] (world
NED, with drag) and `torque_body` [N m] (body FRD); the rotors' share is Plant.rotor_deficit.
"""
from __future__ import annotations

from ..rotation import to_body, to_world
from .schedule import FaultSchedule
from .wind import drag_force_body


class PlantFaults:
    def __init__(self, schedule: FaultSchedule, vehicle):
        self.schedule = schedule
        self.c_lin, self.c_quad = vehicle.drag_linear, vehicle.drag_quadratic
        self.g = vehicle.g
        self._dynamic = False
        self._com_on = False            # a payload off the centre of mass: its weight's lever
        self._version = schedule.version
        self.force_world = (0.0, 0.0, 0.0)
        self.torque_body = (0.0, 0.0, 0.0)
        self.drag_body = (0.0, 0.0, 0.0)
        self.wind = (0.0, 0.0, 0.0)
        self._wind_step = -1            # the step self.wind was drawn for, and from which model
        self._wind_model = None
        self._ready_k = -1              # the step the terms were set for, and with what: whether the
        self._ready_held = True         # plant was held (the release moves the timeline's onsets) and
        self._ready_rev = -1            # the schedule's revision (any request or change)

    def ready_for(self, plant) -> bool:
        """True when the plant's fault terms are set for the step that begins now and nothing they depend
        on has changed since (no request, no release)."""
        return (self._ready_k == plant.step_count and self._ready_rev == self.schedule.revision
                and self._ready_held == plant.held)

    def before_step(self, plant) -> bool:
        """Switch faults for the step that begins now and set the plant's fault terms; True when the
        active set changed since the last step, by the timeline or by a request (its events are in
        schedule.drain_events()). Called again for the same step it only takes in what changed."""
        changed = self._switch(plant)
        self._ready_k, self._ready_held, self._ready_rev = plant.step_count, plant.held, self.schedule.revision
        return changed

    def _switch(self, plant) -> bool:
        sch = self.schedule
        if not sch.pending and not sch.active and not self._dynamic and sch.version == self._version:
            return False
        t = plant.t
        changed = sch.advance(t, plant.release_time, plant.rotor_speeds) or sch.version != self._version
        if changed:
            self._version = sch.version
            plant.set_rotor_faults(sch.rotor if sch.active else None)
            w = sch.wrench
            self._com_on = w.com_moment != (0.0, 0.0, 0.0)
            self._dynamic = sch.wind is not None or not w.constant or self._com_on
            if not self._dynamic:
                self.wind, self.drag_body = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
                self._set_wrench(plant, w.at(t), None)
        if self._dynamic:
            self._set_wrench(plant, sch.wrench.at(t), plant)
        return changed

    def _set_wrench(self, plant, wrench, moving) -> None:
        (fx, fy, fz), (tx, ty, tz) = wrench
        sch = self.schedule
        if moving is not None:
            x = moving.state
            qw, qx, qy, qz = x[6], x[7], x[8], x[9]
            if self._com_on:
                px, py, pz = sch.wrench.payload_torque_body(to_body(qw, qx, qy, qz, 0.0, 0.0, self.g))
                tx, ty, tz = tx + px, ty + py, tz + pz
            wind = sch.wind
            if wind is not None:
                k = moving.step_count
                if k != self._wind_step or wind is not self._wind_model:
                    self.wind, self._wind_step, self._wind_model = wind.step(), k, wind
                wn, we, wd = self.wind
                vb = to_body(qw, qx, qy, qz, x[3] - wn, x[4] - we, x[5] - wd)
                self.drag_body = db = drag_force_body(vb, self.c_lin, self.c_quad)
                dx, dy, dz = to_world(qw, qx, qy, qz, db[0], db[1], db[2])
                fx, fy, fz = fx + dx, fy + dy, fz + dz
        self.force_world, self.torque_body = (fx, fy, fz), (tx, ty, tz)
        plant.set_fault_wrench(self.force_world, self.torque_body, sch.wrench.mass_kg)
