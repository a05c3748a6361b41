"""The autopilot process's configuration (package data autopilot.toml), with instance offsets."""
from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Mapping

from quav_config import ConfigError, Field, apply_overrides, load_toml, parse

SCHEMA = {
    "identity": {"sysid": Field("int", 1, lo=1, hi=255), "compid": Field("int", 1, lo=1, hi=255)},
    "hil": {
        "transport": Field("str", "udp", choices=("udp", "zenoh", "tcp")),
        "plant_host": Field("str", "127.0.0.1"),
        "plant_port": Field("int", 14600, lo=1, hi=65535),
        "tcp_port": Field("int", 4560, lo=1, hi=65535),
        "zenoh_endpoint": Field("str", "tcp/127.0.0.1:7447"),
        "lockstep": Field("bool", True),
        "state_source": Field("str", "odometry", choices=("odometry", "ground_truth", "ground_truth_imu")),
        "silence_timeout_s": Field("float", 10.0, lo=0.1, hi=3600.0),
        "position_smoothing": Field("float", 0.01, lo=1e-6, hi=1.0,
                                    doc="per-sample gain of the mocap position filter (1 = off)"),
    },
    "gcs": {
        "local_port": Field("int", 18570, lo=0, hi=65535),
        "remotes": Field("strs", ("127.0.0.1:14550", "127.0.0.1:14540"), doc="host:port where telemetry goes"),
        "home_lla": Field("floats", (47.397742, 8.545594, 488.0), length=3, lo=-1e4, hi=1e5),
        "allowed_sysids": Field("floats", (0.0, 0.0, 0.0, 0.0), length=4, lo=0.0, hi=255.0,
                                doc="MAV_GCS_ALLOW1..4: the system ids that may command (all 0: any)"),
    },
    "supervisor": {
        "takeoff_alt": Field("float", 2.0, lo=0.1, hi=1000.0),
        "climb_speed": Field("float", 0.5, lo=0.01, hi=20.0),
        "descent_speed": Field("float", 0.5, lo=0.01, hi=20.0),
        "cruise_speed": Field("float", 1.0, lo=0.01, hi=50.0),
        "rtl_alt": Field("float", 2.0, lo=0.1, hi=1000.0),
        "idle_command": Field("float", 0.1, lo=0.0, hi=0.5),
        "state_timeout_s": Field("float", 0.1, lo=0.001, hi=10.0),
        "fence_action": Field("int", 2, lo=0, hi=5, doc="PX4's GF_ACTION: 0 none, 1 warn, 2 hold, 3 RTL, "
                                                          "4 terminate, 5 land"),
        "fence_max_hor": Field("float", 0.0, lo=0.0, hi=100000.0, doc="m from home, 0 = off"),
        "fence_max_ver": Field("float", 0.0, lo=0.0, hi=100000.0, doc="m above home, 0 = off"),
    },
    "failsafe": {
        "state_action": Field("int", 0, lo=0, hi=1, doc="FS_STATE_ACT: 0 descend, 1 terminate"),
        "dl_loss_t": Field("float", 10.0, lo=0.1, hi=300.0, doc="COM_DL_LOSS_T: s without a GCS heartbeat"),
        "dll_action": Field("int", 0, lo=0, hi=5, doc="NAV_DLL_ACT: 0 off, 1 hold, 2 RTL, 3 land, 5 terminate"),
        "gps_timeout_s": Field("float", 1.0, lo=0.05, hi=60.0, doc="s without a 3D fix: GPS lost"),
        "odom_gate_m": Field("float", 1.0, lo=0.0, hi=1e3, doc="FS_ODOM_GATE: m an ODOMETRY position may lie "
                             "from its prediction before it is refused as a jump (0 off)"),
        "odom_stale_t": Field("float", 0.1, lo=0.0, hi=60.0, doc="FS_ODOM_STALE_T: s an ODOMETRY position may "
                              "stay the same while its velocity moves the vehicle (0 off)"),
    },
    "imu": {
        "gyro_offset": Field("floats", (0.0, 0.0, 0.0), length=3, lo=-1.0, hi=1.0, doc="rad/s FRD"),
        "accel_offset": Field("floats", (0.0, 0.0, 0.0), length=3, lo=-3.0, hi=3.0, doc="m/s^2 FRD"),
        "gyro_cal_s": Field("float", 2.0, lo=0.1, hi=60.0),
        "accel_cal_s": Field("float", 2.0, lo=0.1, hi=60.0),
    },
    "log": {"rate_hz": Field("float", 1000.0, lo=0.0, hi=10000.0)},
    "failure_injection": {
        "enabled": Field("bool", False, doc="SYS_FAILURE_EN: accept MAV_CMD_INJECT_FAILURE"),
        "answer_timeout_s": Field("float", 0.5, lo=0.01, hi=60.0, doc="vehicle s to wait for the plant"),
    },
    "battery": {        # runtime/battery_failsafe.py
        "low_thr": Field("float", 0.15, lo=0.0, hi=1.0, doc="BAT_LOW_THR: remaining charge, low"),
        "crit_thr": Field("float", 0.07, lo=0.0, hi=1.0, doc="BAT_CRIT_THR: remaining charge, critical"),
        "emergen_thr": Field("float", 0.05, lo=0.0, hi=1.0, doc="BAT_EMERGEN_THR: remaining charge, emergency"),
        "low_bat_act": Field("int", 0, lo=0, hi=3, doc="COM_LOW_BAT_ACT: 0 warning, 2 land, 3 RTL at critical "
                                                       "and land at emergency"),
    },
}


@dataclass(frozen=True)
class AutopilotConfig:
    sysid: int
    compid: int
    transport: str
    plant_host: str
    plant_port: int
    tcp_port: int
    zenoh_endpoint: str
    lockstep: bool
    state_source: str
    silence_timeout_s: float
    position_smoothing: float
    gcs_local_port: int
    gcs_remotes: tuple[tuple[str, int], ...]
    home_lla: tuple[float, float, float]
    supervisor: Mapping[str, float]
    log_rate_hz: float
    instance: int
    imu: Mapping[str, Any]
    raw: Mapping[str, Any]
    failure_injection: Mapping[str, Any] = None
    failsafe: Mapping[str, Any] | None = None
    battery: Mapping[str, Any] = field(default_factory=dict)


def _remotes(value: Any, source: str) -> tuple[tuple[str, int], ...]:
    out = []
    for i, item in enumerate(value):
        host, sep, port = item.rpartition(":")
        if not sep or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(source, f"gcs.remotes[{i}]", f"expected host:port, got {item!r}")
        out.append((host, int(port)))
    return tuple(out)


def autopilot_config(data: Mapping[str, Any] | None = None, source: str = "autopilot.toml",
                     overrides: Mapping[str, Any] | None = None, instance: int = 0) -> AutopilotConfig:
    raw = load_toml(resources.files("quav_autopilot.data").joinpath("autopilot.toml")) if data is None else dict(data)
    if overrides:
        raw = apply_overrides(raw, overrides)
    c = parse(raw, SCHEMA, source)
    if c["failsafe"]["dll_action"] == 4:
        raise ConfigError(source, "failsafe.dll_action", "4 is not a NAV_DLL_ACT value (0, 1, 2, 3 or 5)")
    remotes = _remotes(c["gcs"]["remotes"], source)
    if not 0 <= instance <= 200:
        raise ConfigError(source, "instance", f"must be 0..200, got {instance}")
    n = instance
    # instance N: sysid N+1 unless set explicitly; every port offset by N (14550 is shared by all GCSs)
    sysid = c["identity"]["sysid"] + n
    remotes = tuple((h, p if p == 14550 else p + n) for h, p in remotes)
    endpoint = c["hil"]["zenoh_endpoint"]
    if n:
        head, _, port = endpoint.rpartition(":")
        endpoint = f"{head}:{int(port) + n}" if port.isdigit() else endpoint
    return AutopilotConfig(
        sysid=sysid, compid=c["identity"]["compid"], transport=c["hil"]["transport"],
        plant_host=c["hil"]["plant_host"], plant_port=c["hil"]["plant_port"] + n, tcp_port=c["hil"]["tcp_port"] + n, zenoh_endpoint=endpoint,
        lockstep=c["hil"]["lockstep"], state_source=c["hil"]["state_source"],
        silence_timeout_s=c["hil"]["silence_timeout_s"], position_smoothing=c["hil"]["position_smoothing"],
        gcs_local_port=c["gcs"]["local_port"] + n if c["gcs"]["local_port"] else 0,
        gcs_remotes=remotes, home_lla=c["gcs"]["home_lla"], supervisor=c["supervisor"],
        log_rate_hz=c["log"]["rate_hz"], instance=n, imu=c["imu"], raw=raw,
        failure_injection=c["failure_injection"], failsafe=c["failsafe"], battery=c["battery"],
    )
