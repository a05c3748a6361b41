"""The autopilot fed HIL_SENSOR + ODOMETRY at 1 kHz with no plant: the flight the odometry-check tests
(test_position_watch.py, test_position_gate.py) share. Times are simulated; nothing reads a clock."""
import dataclasses

from quav_autopilot.config import autopilot_config
from quav_autopilot.control.config import controller_config
from quav_autopilot.runtime.supervisor import Mode

DT = 1e-3


def odometry_flight(failsafe: dict, sample, seconds: float):
    """A still IMU, ODOMETRY from sample(t) -> (position, velocity) in NED, armed in HOLD at 0.2 s, with
    the autopilot's failsafe config overridden by `failsafe`. The failsafe events and the autopilot."""
    from quav_autopilot.app import Autopilot
    from quav_wire import Encoder
    cfg = autopilot_config()
    cfg = dataclasses.replace(cfg, failsafe={**cfg.failsafe, **failsafe})
    ap = Autopilot(cfg, controller_config())
    enc = Encoder(1, 200)
    events = []
    for k in range(1, int(seconds / DT) + 1):
        p, v = sample(k * DT)
        d = enc.hil_sensor(k * 1000, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 960.0, 0.0, 490.0, 25.0,
                           0x1FFF, 0)
        d += enc.odometry(k * 1000, 1, 1, *p, (1.0, 0.0, 0.0, 0.0), *v, 0.0, 0.0, 0.0)
        assert ap.on_hil(d) is not None
        ap.after_step(ap.clock.now)
        if k == 200:
            assert ap.supervisor.arm(ap.clock.now, ap.state)[0] == 0 and ap.supervisor.mode == Mode.HOLD
        events += [e.value for e in ap.vehicle.take_events() if e.kind == "failsafe"]
    return events, ap
