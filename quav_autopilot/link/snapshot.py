"""What the GCS side sees of the vehicle, and what it may ask of it (PX4's uORB idea, without threads).

The records are named tuples: immutable, and cheap enough to build at the GCS side's 250 Hz.

The autopilot publishes immutable records (`quav_autopilot/vehicle.py`); every GCS-side service reads
one `Snapshot` of them, taken when the GCS side runs (each `GcsLink.handle`/`tick`, and again after an
order), and nothing on the GCS side reaches into the autopilot. Orders go back through `Orders`, the one
narrow interface, executed at once (the same point of the step as the command that carries them).
"""
from __future__ import annotations

from typing import NamedTuple, Protocol

from ..estimation.state import VehicleState
from ..runtime.supervisor import Event, SupervisorStatus

#: PX4 SITL's Zurich home (lat, lon [deg], alt AMSL [m]): the default geodetic position of home.
DEFAULT_HOME_LLA = (47.397742, 8.545594, 488.0)


class ControlOutputs(NamedTuple):
    """What the controller did at its last step: rotor commands u in 0..1 (the wire's normalisation,
    omega = u * omega_max), collective thrust and its maximum [N], the desired attitude [rad], the
    reference position (NED), the tracking error, the estimated force and torque, and the plan's progress
    (elapsed [s], duration [s], fraction). `valid` is False until the controller has run."""

    u: tuple = (0.0, 0.0, 0.0, 0.0)
    thrust_n: float = 0.0
    thrust_max_n: float = 1.0
    eta_d: tuple = (0.0, 0.0, 0.0)
    ref_p: tuple | None = None
    pos_err: tuple = (0.0, 0.0, 0.0)
    f_hat: tuple = (0.0, 0.0, 0.0)
    tau_hat: tuple = (0.0, 0.0, 0.0)
    progress: tuple = (0.0, 0.0, 0.0)
    valid: bool = False


class BatteryReading(NamedTuple):
    """The plant's pack as its last BATTERY_STATUS over the HIL link reported it (voltage [V], current [A],
    remaining 0..1 or -1 unknown, charge used [mAh], energy [J], cell count and each cell [mV], its fault
    bits) and the battery failsafe's MAV_BATTERY_CHARGE_STATE (runtime/battery_failsafe.py)."""

    voltage_v: float
    current_a: float
    remaining: float
    used_mah: float
    energy_j: float
    cells: int
    cell_mv: tuple = ()
    charge_state: int = 0
    fault_bitmask: int = 0

    @classmethod
    def from_status(cls, m, charge_state: int = 0) -> BatteryReading:
        """From a quav_wire BatteryStatus record (unused cells are 65535)."""
        cells = tuple(v for v in m.voltages if v != 65535)
        return cls(sum(cells) / 1000.0, m.current_battery / 100.0, m.battery_remaining / 100.0,
                   float(m.current_consumed), m.energy_consumed * 100.0, len(cells), cells, charge_state,
                   m.fault_bitmask)


class ImuOffsets(NamedTuple):
    """The IMU calibration: raw minus offset is the calibrated sample (accel [m/s^2], gyro [rad/s])."""

    accel: tuple = (0.0, 0.0, 0.0)
    gyro: tuple = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, imu) -> ImuOffsets:
        """From the autopilot's [imu] section."""
        return cls(tuple(imu["accel_offset"]), tuple(imu["gyro_offset"]))


class Home(NamedTuple):
    """Home: geodetic (lat, lon [deg], alt AMSL [m]) and local NED [m] (the ground below the start)."""

    lla: tuple = DEFAULT_HOME_LLA
    ned: tuple = (0.0, 0.0, 0.0)


class Snapshot(NamedTuple):
    """One consistent view of the vehicle. state: the latest estimate (None before the first);
    imu: the latest raw HIL_SENSOR record (None before the first); battery: None without one."""

    state: VehicleState | None
    control: ControlOutputs
    status: SupervisorStatus
    imu: object
    imu_offsets: ImuOffsets
    home: Home
    battery: BatteryReading | None
    calibrating: bool


class Orders(Protocol):
    """What the GCS side may ask of the vehicle. Each returns (MAV_RESULT, reason) unless noted."""

    def snapshot(self) -> Snapshot: ...
    def take_events(self) -> list[Event]: ...           # supervisor events since the last call
    def arm(self, now: float, force: bool) -> tuple[int, str]: ...
    def disarm(self, now: float, force: bool) -> tuple[int, str]: ...
    def takeoff(self, now: float, alt: float | None) -> tuple[int, str]: ...
    def start_mission(self, now: float, first: int | None) -> tuple[int, str]: ...
    def hold(self, now: float) -> tuple[int, str]: ...
    def land(self, now: float) -> tuple[int, str]: ...
    def rtl(self, now: float) -> tuple[int, str]: ...
    def set_current(self, seq: int, now: float | None) -> bool: ...
    def load_plan(self, items: list) -> None: ...
    def load_fence(self, items: list) -> None: ...
    def say(self, text: str, severity: int) -> None: ...
    def gcs_heartbeat(self, now: float) -> None: ...     # a MAV_TYPE_GCS HEARTBEAT (link-loss failsafe)
    def calibrate(self, params, now: float) -> tuple[int, str]: ...
    def calibration_progress(self, now: float) -> tuple[int | None, int]: ...   # (final or None, 0..100)
    def inject_failure(self, params, now: float) -> tuple[int, str]: ...         # IN_PROGRESS: forwarded
    def failure_progress(self, now: float) -> tuple[int | None, int]: ...       # the plant's verdict
