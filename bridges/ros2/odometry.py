"""``pose = "estimator"``: the pose from the joint states alone, by the project's state
estimator (:class:`wmr_hil.sensing.estimator.PoseEstimator` with no pose source and no
gyro: nothing fused, its prediction alone, the midpoint-heading integration of the
wheel-side body velocities, trapezoid over the cycle), as the CAN drive profiles' wheel
odometry does (bridges/can/pose.py). It cannot see the paper's velocity losses."""

from __future__ import annotations

import math
from typing import Any

from wmr_hil.control.kinematics import Kinematics
from wmr_hil.sensing.sensors import Sensed

_NO_T = -math.inf


class WheelOdometry:
    def __init__(self, robot: Any, dt_s: float, initial: Any, wl_radps: float, wr_radps: float):
        from wmr_hil.sensing.estimator import PoseEstimator
        from wmr_hil.sensing.sensors import EncoderSpec, SensorSpec
        from wmr_hil.sensing.spec import EstimatorSpec
        sensors = SensorSpec("ros2 joint odometry", pose=None, encoders=EncoderSpec(), gyro=None,
                             ideal=False)
        self.est = PoseEstimator(EstimatorSpec(fault_states=False), sensors, robot, dt_s, initial)
        self.est.enc_avg = False
        self._body = Kinematics.of(robot).body
        self.t = 0.0
        self._step(wl_radps, wr_radps)

    def _step(self, wl: float, wr: float) -> tuple[float, float, float]:
        v, w = self._body(wl, wr)
        return self.est.step(Sensed(self.t, 0.0, 0.0, 0.0, v, w, wl, wr, _NO_T, 0.0, _NO_T), self.t, 0.0)

    def update(self, wl_radps: float, wr_radps: float, dt_s: float) -> tuple[float, float, float]:
        if not dt_s > 0.0:
            return self.est.x, self.est.y, self.est.th
        self.t += dt_s
        return self._step(wl_radps, wr_radps)
