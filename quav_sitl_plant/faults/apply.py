"""Drives a Plant's physics from a FaultSchedule: called once before every step.

Rotor faults are handed to the plant when the active set changes. The fault wrench is re-evaluated
every step while anything in it varies (a ramp, a sine, wind drag on the current airspeed, a payload's
weight lever on the current attitude) and held otherwise; the plant applies it over the step (zero-order
hold, as it does its own wrench). With no fault active nothing is computed at all.

The disturbance it makes, in the estimator's frames, is kept for the truth log: `force_world` [N] (world
NED, with drag) and `torque_body` [N m] (body FRD); the rotors' share is Plant.rotor_deficit.
"""
from __future__ import annotations

from .schedule import FaultSchedule
from .wind import drag_force_body


class PlantFaults:
    def __init__(self, schedule: FaultSchedule, vehicle):
        self.schedule = schedule
        self.c_lin, self.c_quad = vehicle.drag_linear, vehicle.drag_quadratic
        self.g = vehicle.g
        self._dynamic = False
        self.force_world = (0.0, 0.0, 0.0)
        self.torque_body = (0.0, 0.0, 0.0)
        self.drag_body = (0.0, 0.0, 0.0)
        self.wind = (0.0, 0.0, 0.0)

    def before_step(self, plant) -> bool:
        """Switch faults for the step that begins now and set the plant's fault terms; True when the
        active set changed (its events are in schedule.drain_events())."""
        sch = self.schedule
        if not sch.pending and not sch.active and not self._dynamic:
            return False
        changed = sch.advance(plant.t, plant.release_time, plant.rotor_speeds)
        if changed:
            plant.set_rotor_faults(sch.rotor if sch.active else None)
            w = sch.wrench
            self._dynamic = sch.wind is not None or not w.constant or w.com_moment != (0.0, 0.0, 0.0)
            if not self._dynamic:
                self.wind, self.drag_body = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
                self._set_wrench(plant, w.at(plant.t), None)
        if self._dynamic:
            self._set_wrench(plant, sch.wrench.at(plant.t), plant)
        return changed

    def _set_wrench(self, plant, wrench, moving) -> None:
        (fx, fy, fz), (tx, ty, tz) = wrench
        sch = self.schedule
        if moving is not None:
            x = moving.state
            qw, qx, qy, qz = x[6], x[7], x[8], x[9]
            # rows of R(q), body -> NED
            r00, r01, r02 = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)
            r10, r11, r12 = 2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)
            r20, r21, r22 = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
            if sch.wrench.com_moment != (0.0, 0.0, 0.0):
                g = self.g
                px, py, pz = sch.wrench.payload_torque_body((r20 * g, r21 * g, r22 * g))
                tx, ty, tz = tx + px, ty + py, tz + pz
            if sch.wind is not None:
                wn, we, wd = self.wind = sch.wind.step()
                ux, uy, uz = x[3] - wn, x[4] - we, x[5] - wd
                vb = (r00 * ux + r10 * uy + r20 * uz, r01 * ux + r11 * uy + r21 * uz, r02 * ux + r12 * uy + r22 * uz)
                bx, by, bz = self.drag_body = drag_force_body(vb, self.c_lin, self.c_quad)
                fx += r00 * bx + r01 * by + r02 * bz
                fy += r10 * bx + r11 * by + r12 * bz
                fz += r20 * bx + r21 * by + r22 * bz
        self.force_world, self.torque_body = (fx, fy, fz), (tx, ty, tz)
        plant.set_fault_wrench(self.force_world, self.torque_body, sch.wrench.mass_kg)
