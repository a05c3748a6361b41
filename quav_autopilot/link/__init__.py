"""MAVLink-facing services of the autopilot (sans-IO protocol state machines).

The GCS side reads the vehicle only through one `snapshot.Snapshot` and acts on it only through
`snapshot.Orders` (implemented by `quav_autopilot/vehicle.py`); nothing here reaches into the autopilot.

    gcs               GcsLink: the router (identity, target filtering, counters, supervisor events out)
    commands          CommandServer: the command protocol (handler table, retransmissions, long jobs)
    vehicle_commands  the handlers that act on the vehicle (arm, takeoff, modes, mission, calibration)
    telemetry         the stream scheduler and the telemetry commands (message requests, intervals)
    streams           every telemetry message as a pure function of the snapshot; default rates
    mission_protocol  MissionServer: the mission microservice (upload, download, clear, set current)
    params            ParamTable: the default read-only parameter responder (quav_autopilot/params
                      holds the full parameter service)
    statustext        STATUSTEXT, chunked when long
    snapshot          the records the autopilot publishes and the Orders interface
    mavlink_ids       the MAVLink numbers, from pymavlink's common dialect
    modes             Supervisor modes <-> PX4 custom_mode
    mission_items, mission_encoding, mission_validation, fence_encoding
                      mission and fence items on the wire <-> guidance plans and geofences
"""
