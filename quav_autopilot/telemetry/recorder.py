"""What the autopilot writes to its MCAP log every control step (full rate, simulated time).

Channels (one per signal group; vectors in NED / FRD, SI units, rad):
  /autopilot/estimate   the state the controller used: p, v, q (w,x,y,z), omega, eta (roll, pitch, yaw)
  /autopilot/setpoint   the guidance reference: p, v, a, j, yaw, yaw_rate, yaw_acc, item
  /autopilot/errors     pos, vel (actual - desired), att, att_rate (roll, pitch, yaw; yaw shortest-angle)
  /autopilot/control    thrust u_T [N], tau [N m], omega [rad/s], u (0..1), sigma_pos, sigma_att,
                        eta_d, eta_dot_d, saturated
  /autopilot/estimator  f_e [N] (world), tau_e [N m] (generalised), mass [kg]
  /autopilot/reference_position  t, p (NED) of every control step's reference whatever the log rate,
                        packed float64 rows (quav_telemetry.BlockChannel, one message per 1000 steps):
                        the orchestrator scores the plant's true position against it
  /autopilot/pose       the estimate as foxglove.PoseInFrame (frame "ned", placed in a z-up world by /tf)
  /autopilot/reference_path  the planned path of each manoeuvre as foxglove.PosesInFrame, at its start
"""
from __future__ import annotations

from quav_telemetry import LogWriter

ESTIMATE = {"t": "float", "p": 3, "v": 3, "q": 4, "omega": 3, "eta": 3}
SETPOINT = {"t": "float", "p": 3, "v": 3, "a": 3, "j": 3, "yaw": "float", "yaw_rate": "float",
            "yaw_acc": "float", "item": "int"}
ERRORS = {"t": "float", "pos": 3, "vel": 3, "att": 3, "att_rate": 3}
CONTROL = {"t": "float", "thrust": "float", "tau": 3, "omega": 4, "u": 4, "sigma_pos": 3, "sigma_att": 3,
           "eta_d": 3, "eta_dot_d": 3, "saturated": "bool"}
ESTIMATOR = {"t": "float", "f_e": 3, "tau_e": 3, "mass": "float"}
REFERENCE_POSITION = {"t": "float", "p": 3}


class ControlRecorder:
    """Writes one sample per control step of a FlightController's inputs, internals and outputs."""

    def __init__(self, log: LogWriter):
        self.estimate = log.channel("/autopilot/estimate", ESTIMATE, description="state used by the controller")
        self.setpoint = log.channel("/autopilot/setpoint", SETPOINT, description="guidance reference")
        self.errors = log.channel("/autopilot/errors", ERRORS, description="tracking errors, actual - desired")
        self.control = log.channel("/autopilot/control", CONTROL, description="ISMC outputs and internals")
        self.estimator = log.channel("/autopilot/estimator", ESTIMATOR, description="wrench and mass estimates")
        self.pose = log.pose_channel("/autopilot/pose", description="estimated pose (foxglove.PoseInFrame, NED)")
        self.path = log.path_channel("/autopilot/reference_path", description="planned path of the manoeuvre")
        self.reference = log.block_channel("/autopilot/reference_position", REFERENCE_POSITION,
                                           description="reference position of every control step (packed float64)",
                                           units={"t": "s", "p": "m NED"})
        log.frame_transform(0.0)

    def record_path(self, t: float, plan, step_s: float = 0.1) -> None:
        """The whole planned path of a manoeuvre starting at t (sampled every step_s of its time)."""
        n = max(1, int(plan.duration / step_s))
        self.path.write(t, [plan.sample(min(plan.duration, k * step_s)).p for k in range(n + 1)])

    def record(self, t: float, state, ref, ctrl) -> None:
        self.estimate.write(t, (t, state.p, state.v, state.q, state.omega, ctrl.eta))
        self.pose.write(t, state.p, state.q)
        self.setpoint.write(t, (t, ref.p, ref.v, ref.a, ref.j, ref.yaw, ref.yaw_rate, ref.yaw_acc, ref.segment))
        outer, inner = ctrl.outer, ctrl.inner
        self.errors.write(t, (t, outer.error, outer.error_rate, inner.error, inner.error_rate))
        self.control.write(t, (t, ctrl.thrust, ctrl.tau, ctrl.omega_cmd, ctrl.commands, outer.sigma, inner.sigma,
                               ctrl.eta_d, ctrl.eta_dot_d, ctrl.mixer.saturated))
        est = ctrl.estimator
        self.estimator.write(t, (t, est.f_hat, est.tau_hat, est.mass_hat))
