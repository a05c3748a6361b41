"""MAVLink-facing services of the autopilot (sans-IO protocol state machines)."""
