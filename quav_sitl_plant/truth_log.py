"""What the plant writes to its MCAP log (simulated time): the truth and what acts on the vehicle.

  /plant/truth    p, v (NED), q (w,x,y,z), omega (body), eta (roll, pitch, yaw)
  /plant/truth_position  t, p (NED) of every physics step whatever the log rate, packed float64 rows
                  (quav_telemetry.BlockChannel, one message per 1000 steps): what the orchestrator scores
                  against the autopilot's /autopilot/reference_position (gcs_tools/truth_score.py)
  /plant/wrench   thrust [N], rotor torque [N m] (body), external force (world) and torque (body) with the
                  faults' wrenches and drag, rotors [rad/s], and what faulted rotors withhold (thrust [N],
                  torque [N m] body), and the rotor speeds the autopilot commanded for the step just taken
                  (`commanded`): the disturbance the wrench estimator sees is f_ext, tau_ext plus the rotors'
                  wrench at `commanded` minus the delivered one (thrust, torque); the mass [kg] (a payload's
                  included)
  /plant/battery  the pack at each BATTERY_STATUS it sends (battery.report_hz): terminal voltage [V],
                  load current [A], remaining (what it reports, 0..1), charge (by charge counted), used
                  [mAh], energy [J], live cells
  /plant/events   release, wrench on, touchdown, lift-off (free-form)
  /plant/faults   each fault injected, cleared, expired or cancelled, at the step it took effect (a link
                  fault's end says how many frames it touched: `frames`)
  /plant/sensor_faults/<unit>  from a sensor fault's first sample on, every sample of that faulted unit
                  (accel, gyro, mag, baro, gps, odometry), packed float64 rows (a block channel: the gyro's are
                  1000 a second): what it would have reported without the fault (`clean`, its configured
                  noise included) and what the plant sent (`sent`: accel m/s^2, gyro rad/s, mag G, baro (hPa,
                  pressure altitude m, deg C), gps and odometry NED m; NaN when nothing went out), `fresh`
                  (1: a new sample, its fields_updated bits, a HIL_GPS or ODOMETRY sent; 0: none), and GPS's
                  fix_type and satellites (-1 for the others)
"""
from __future__ import annotations

from quav_telemetry import LogWriter

TRUTH = {"t": "float", "p": 3, "v": 3, "q": 4, "omega": 3, "eta": 3}
WRENCH = {"t": "float", "thrust": "float", "torque": 3, "f_ext": 3, "tau_ext": 3, "rotors": 4, "on_ground": "bool",
          "deficit_thrust": "float", "deficit_torque": 3, "commanded": 4, "mass": "float"}
TRUTH_POSITION = {"t": "float", "p": 3}
SENSOR_FAULTS = {"t": "float", "clean": 3, "sent": 3, "fresh": "float", "fix_type": "float", "satellites": "float"}
BATTERY = {"t": "float", "voltage_v": "float", "current_a": "float", "remaining": "float", "charge": "float",
           "used_mah": "float", "energy_j": "float", "live_cells": "int"}
_NO_DEFICIT = (0.0, (0.0, 0.0, 0.0))


class TruthRecorder:
    def __init__(self, log: LogWriter):
        self.log = log
        self.truth = log.channel("/plant/truth", TRUTH, description="ground truth state")
        self.wrench = log.channel("/plant/wrench", WRENCH, description="forces and torques on the vehicle")
        self.pack = log.channel("/plant/battery", BATTERY, description="the battery pack, as reported",
                                units={"t": "s", "voltage_v": "V", "current_a": "A", "used_mah": "mAh",
                                       "energy_j": "J"})
        # Foxglove / Lichtblick: the 3D panel draws this pose inside the z-up world of /tf
        self.pose = log.pose_channel("/plant/pose", description="ground-truth pose (foxglove.PoseInFrame, NED)")
        self.positions = log.block_channel("/plant/truth_position", TRUTH_POSITION,
                                           description="true position at every physics step (packed float64)",
                                           units={"t": "s", "p": "m NED"})
        log.frame_transform(0.0)
        self._ground = None
        self._held = None
        self._sensor_faults: dict = {}      # unit -> its /plant/sensor_faults/<unit> channel's add

    def record(self, plant, commanded=None) -> None:
        """One sample; commanded: the rotor speeds [rad/s] the autopilot asked for over the step just
        taken (the HIL link's latest command; absent: the rotor speeds themselves)."""
        t = plant.t
        self.truth.write(t, (t, plant.position, plant.velocity, plant.quaternion, plant.body_rates, plant.euler))
        dth, dtau = plant.rotor_deficit if plant.rotor_faults_active else _NO_DEFICIT
        self.wrench.write(t, (t, plant.thrust, plant.rotor_torque, plant.external_force_world,
                              plant.external_torque_body, plant.rotor_speeds, plant.on_ground, dth, dtau,
                              plant.rotor_speeds if commanded is None else commanded, plant.mass))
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

    def sensor_faults(self, samples) -> None:
        """The faulted units' samples of one step (SensorSuite.fault_samples: (t, unit, clean, sent,
        fresh, fix_type, satellites)). A unit's channel is declared on its first, so a run without sensor
        faults has none; rows are appended (one message per 1000), as a faulted gyro gives one a step."""
        chans = self._sensor_faults
        for t, unit, clean, sent, fresh, fix, sats in samples:
            add = chans.get(unit)
            if add is None:
                add = chans[unit] = self.log.block_channel(
                    f"/plant/sensor_faults/{unit}", SENSOR_FAULTS,
                    description=f"faulted {unit} samples, clean and as sent", units={"t": "s"}).add
            add(t, clean[0], clean[1], clean[2], sent[0], sent[1], sent[2], fresh, fix, sats)

    def battery(self, t: float, pack) -> None:
        self.pack.write(t, (t, pack.voltage_v, pack.current_a, pack.remaining, pack.charge, pack.used_mah,
                            pack.energy_j, pack.live_cells))

    def event(self, t: float, kind: str, **detail) -> None:
        self.log.event("/plant/events", t, {"kind": kind, **detail})
