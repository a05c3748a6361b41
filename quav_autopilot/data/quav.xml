<?xml version="1.0"?>
<mavlink>
  <!-- QUAV SITL dialect: how the paper's mission (helix and line primitives) travels in mission
       items. It adds NO messages and NO MAV_CMD entries: the two primitives use common.xml's
       MAV_CMD_USER_1 (31010) and MAV_CMD_USER_2 (31011), which have no location, so GCSs and
       MAVProxy ("wp load") pass x/y through as integers. Redefining 31010/31011 in MAV_CMD would
       make mavgen fail ("Duplicate enum values"), so the encoding is documented in the enum
       QUAV_MISSION_CMD below, whose entries carry the same values.

       Sequence convention: PX4 style, seq 0 is the first item to fly (no home item).
       Code: quav_autopilot/link/mission_encoding.py (module docstring has the same table).
       include: common.xml is resolved relative to this file's folder; copy pymavlink's
       dialects/v20/common.xml, standard.xml and minimal.xml next to it to generate. -->
  <include>common.xml</include>
  <enums>
    <enum name="QUAV_MISSION_CMD">
      <description>Mission item commands understood by the QUAV autopilot and what their fields
        mean. Values are MAV_CMD ids (send them in MISSION_ITEM_INT.command). Any other command
        is answered MAV_MISSION_UNSUPPORTED, a frame not listed MAV_MISSION_UNSUPPORTED_FRAME, a
        bad value MAV_MISSION_INVALID_PARAM1..7. Yaw "NaN = keep" leaves the yaw where the
        previous item put it. Every motion follows the paper's 7th-order rest-to-rest time law
        (peak path speed 2.1875 d / T).</description>
      <entry value="31010" name="QUAV_MISSION_CMD_HELIX">
        <description>Paper helix (= MAV_CMD_USER_1), frame MAV_FRAME_MISSION (2). Starts where
          the vehicle is; its centre is radius away along the axis' default centre direction
          (x: +y, y: +z, z: +x, NED); it turns right-handedly about the axis by the swept angle
          while advancing along it. Only the three coordinate axes are encodable.</description>
        <param index="1" label="Duration" units="s" minValue="0">Motion time (greater than 0).</param>
        <param index="2" label="Hold" units="s" minValue="0">Dead time at rest after the motion.</param>
        <param index="3" label="Yaw" units="rad">Final yaw, unwrapped (NaN = keep the previous yaw).</param>
        <param index="4" label="Radius" units="m" minValue="0">Helix radius.</param>
        <param index="5" label="Axis" enum="QUAV_HELIX_AXIS">Axis code (integer in x).</param>
        <param index="6" label="Angle">Swept angle in micro-radians, signed int32 in y (6 pi = 3 turns = 18849556).</param>
        <param index="7" label="Advance" units="m">Travel along the axis (NED: -1.5 about z is a 1.5 m climb).</param>
      </entry>
      <entry value="31011" name="QUAV_MISSION_CMD_LINE">
        <description>Paper line (= MAV_CMD_USER_2), frame MAV_FRAME_LOCAL_NED (1): straight line
          from where the vehicle is to the target.</description>
        <param index="1" label="Duration" units="s" minValue="0">Motion time (greater than 0).</param>
        <param index="2" label="Hold" units="s" minValue="0">Dead time at rest after the motion.</param>
        <param index="3" label="Yaw" units="rad">Final yaw, unwrapped (NaN = keep the previous yaw).</param>
        <param index="4" label="Mode" enum="QUAV_LINE_MODE">0: absolute target, 1: relative (delta from the segment start).</param>
        <param index="5" label="North">North, int32 in x, metres x 1e4 (0.1 mm units).</param>
        <param index="6" label="East">East, int32 in y, metres x 1e4 (0.1 mm units).</param>
        <param index="7" label="Down" units="m">Down (NED z).</param>
      </entry>
      <entry value="19" name="QUAV_MISSION_CMD_HOLD">
        <description>Hold (= MAV_CMD_NAV_LOITER_TIME): dead time where the vehicle is. Frame
          MAV_FRAME_MISSION (2) or any local frame; position fields ignored.</description>
        <param index="1" label="Time" units="s" minValue="0">Dead time (greater than 0).</param>
        <param index="2" reserved="true" default="NaN"/>
        <param index="3" reserved="true" default="NaN"/>
        <param index="4" reserved="true" default="NaN"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="16" name="QUAV_MISSION_CMD_WAYPOINT">
        <description>Waypoint (= MAV_CMD_NAV_WAYPOINT): a line from the previous point. Frame
          MAV_FRAME_LOCAL_NED (1), or MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (3, 6) converted to
          local NED about home. Duration max(1 s, 2.1875 d / cruise speed).</description>
        <param index="1" label="Hold" units="s" minValue="0">Dead time at rest after the motion.</param>
        <param index="2" label="Accept Radius" units="m">Ignored.</param>
        <param index="3" label="Pass Radius" units="m">Ignored.</param>
        <param index="4" label="Yaw" units="deg">Heading reached by the shortest turn (NaN = keep).</param>
        <param index="5" label="Latitude / North">Global: latitude degE7; local: north, metres x 1e4.</param>
        <param index="6" label="Longitude / East">Global: longitude degE7; local: east, metres x 1e4.</param>
        <param index="7" label="Altitude / Down" units="m">Global: altitude above home (up); local: NED down.</param>
      </entry>
      <entry value="22" name="QUAV_MISSION_CMD_TAKEOFF">
        <description>Takeoff (= MAV_CMD_NAV_TAKEOFF): vertical climb from where the vehicle is.
          Frame 1, 3 or 6. Duration max(1 s, 2.1875 climb / climb speed).</description>
        <param index="1" label="Pitch" units="deg">Ignored.</param>
        <param index="2" reserved="true" default="NaN"/>
        <param index="3" reserved="true" default="NaN"/>
        <param index="4" label="Yaw" units="deg">Heading reached by the shortest turn (NaN = keep).</param>
        <param index="5" label="Latitude">Ignored (the climb is vertical).</param>
        <param index="6" label="Longitude">Ignored (the climb is vertical).</param>
        <param index="7" label="Altitude" units="m">Target altitude above home: LOCAL_NED NED down (-2 = 2 m up); global frames up (2 = 2 m up). Must be above home.</param>
      </entry>
      <entry value="21" name="QUAV_MISSION_CMD_LAND">
        <description>Land (= MAV_CMD_NAV_LAND): vertical descent to the ground (NED z = 0),
          then touchdown detection and disarm. Frame 1, 2, 3 or 6. Duration max(1 s, 2.1875
          height / descent speed). Must be the last item.</description>
        <param index="1" label="Abort Alt" units="m">Ignored.</param>
        <param index="2" label="Land Mode">Ignored.</param>
        <param index="3" reserved="true" default="NaN"/>
        <param index="4" label="Yaw" units="deg">Heading reached by the shortest turn (NaN = keep).</param>
        <param index="5" label="Latitude">Ignored (the descent is vertical).</param>
        <param index="6" label="Longitude">Ignored (the descent is vertical).</param>
        <param index="7" label="Altitude" units="m">Ignored.</param>
      </entry>
    </enum>
    <enum name="QUAV_HELIX_AXIS">
      <description>Axis code of QUAV_MISSION_CMD_HELIX (x field), NED.</description>
      <entry value="1" name="QUAV_HELIX_AXIS_X">
        <description>About north (x); centre direction +y (east).</description>
      </entry>
      <entry value="2" name="QUAV_HELIX_AXIS_Y">
        <description>About east (y); centre direction +z (down).</description>
      </entry>
      <entry value="3" name="QUAV_HELIX_AXIS_Z">
        <description>About down (z); centre direction +x (north).</description>
      </entry>
    </enum>
    <enum name="QUAV_LINE_MODE">
      <description>Target mode of QUAV_MISSION_CMD_LINE (param4).</description>
      <entry value="0" name="QUAV_LINE_MODE_ABSOLUTE">
        <description>x, y, z are the end point (local NED).</description>
      </entry>
      <entry value="1" name="QUAV_LINE_MODE_RELATIVE">
        <description>x, y, z are the displacement from the segment start.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <!-- no new messages -->
  </messages>
</mavlink>
