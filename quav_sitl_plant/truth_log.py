"""What the plant writes to its MCAP log (simulated time): the truth and what acts on the vehicle.

  /plant/truth    p, v (NED), q (w,x,y,z), omega (body), eta (roll, pitch, yaw)
  /plant/wrench   thrust [N], rotor torque [N m] (body), external force (world) and torque (body), rotors [rad/s]
  /plant/events   release, wrench on, touchdown, lift-off, faults (free-form)
"""
from __future__ import annotations

from quav_telemetry import LogWriter

TRUTH = {"t": "float", "p": 3, "v": 3, "q": 4, "omega": 3, "eta": 3}
WRENCH = {"t": "float", "thrust": "float", "torque": 3, "f_ext": 3, "tau_ext": 3, "rotors": 4, "on_ground": "bool"}


class TruthRecorder:
    def __init__(self, log: LogWriter):
        self.log = log
        self.truth = log.channel("/plant/truth", TRUTH, description="ground truth state")
        self.wrench = log.channel("/plant/wrench", WRENCH, description="forces and torques on the vehicle")
        # Foxglove / Lichtblick: the 3D panel draws this pose inside the z-up world of /tf
        self.pose = log.pose_channel("/plant/pose", description="ground-truth pose (foxglove.PoseInFrame, NED)")
        log.frame_transform(0.0)
        self._ground = None
        self._held = None

    def record(self, plant) -> None:
        t = plant.t
        self.truth.write(t, (t, plant.position, plant.velocity, plant.quaternion, plant.body_rates, plant.euler))
        self.wrench.write(t, (t, plant.thrust, plant.rotor_torque, plant.external_force_world,
                              plant.external_torque_body, plant.rotor_speeds, plant.on_ground))
        self.pose.write(t, plant.position, plant.quaternion)
        if plant.on_ground != self._ground:
            if self._ground is not None:
                self.event(t, "touchdown" if plant.on_ground else "lift-off")
            self._ground = plant.on_ground
        if plant.held != self._held:
            if self._held is not None and not plant.held:
                # stamped when it took effect (the step it was released at), not when it was seen
                released = plant.release_time
                self.event(t if released is None else released, "release")
            self._held = plant.held

    def event(self, t: float, kind: str, **detail) -> None:
        self.log.event("/plant/events", t, {"kind": kind, **detail})
