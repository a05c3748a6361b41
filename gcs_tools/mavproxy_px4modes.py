"""A MAVProxy module that makes `mode NAME` work for PX4 vehicles (this autopilot is one).

MAVProxy 1.8's `mode` command hands pymavlink's PX4 table entry for the name - a (base mode, main mode,
sub mode) tuple - to `set_mode`, which tries to pack the tuple as one float and fails before anything is
sent (so does a mode name typed as a command). This module registers `mode` again (MAVProxy keeps the last
registration) and sends MAV_CMD_DO_SET_MODE with the three numbers, as QGroundControl does; a bare mode
name typed as a command works too. Other autopilots go through pymavlink's own `set_mode` unchanged.

    mavproxy.py --master=udpin:127.0.0.1:14550 --load-module=gcs_tools.mavproxy_px4modes
    mode LOITER        # or MISSION, RTL, LAND, TAKEOFF, ...; `mode` alone lists them
"""
from __future__ import annotations

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

MAV_CMD_DO_SET_MODE = 176


class Px4ModesModule(mp_module.MPModule):
    def __init__(self, mpstate):
        super().__init__(mpstate, "px4modes", "mode NAME for PX4 vehicles", public=True)
        self._register()

    def _register(self) -> None:
        self.add_command("mode", self.cmd_mode, "mode change (PX4 mode names)", ["(MODE)"])

    def idle_task(self) -> None:
        # --load-module runs before the default modules, whose `mode` would then replace ours
        if self.mpstate.command_map.get("mode", (None,))[0] != self.cmd_mode:
            self._register()

    def _px4(self) -> bool:
        return self.master is not None and \
            self.master.field("HEARTBEAT", "autopilot", None) == mavutil.mavlink.MAV_AUTOPILOT_PX4

    def set_mode(self, name: str) -> bool:
        """DO_SET_MODE for a mode name; False when the vehicle has no such mode."""
        mapping = self.master.mode_mapping() if self.master is not None else None
        if not mapping or name.upper() not in mapping:
            return False
        entry = mapping[name.upper()]
        if not self._px4() or not isinstance(entry, tuple):
            self.master.set_mode(entry)
            return True
        base, main, sub = entry
        self.master.mav.command_long_send(self.target_system, self.target_component, MAV_CMD_DO_SET_MODE, 0,
                                          base, main, sub, 0, 0, 0, 0)
        return True

    def cmd_mode(self, args) -> None:
        mapping = self.master.mode_mapping() if self.master is not None else None
        if not mapping:
            print("No mode mapping available")
        elif len(args) != 1:
            print("Available modes: ", ", ".join(mapping))
        elif not self.set_mode(args[0]):
            print(f"Unknown mode {args[0]}")

    def unknown_command(self, args) -> bool:
        return bool(args) and self.set_mode(args[0])


def init(mpstate):
    return Px4ModesModule(mpstate)
