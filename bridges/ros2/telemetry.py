"""``--telemetry ros2``: a run's live state as ROS 2 messages, for rviz and ``ros2 topic echo``.

Topics (under ``/wmr_hil/<robot_id>``, every ``every_n_ticks`` ticks; frame ``odom``):

- ``odom/true`` ``nav_msgs/Odometry``, child frame ``<robot_id>/base_link_true``: the true
  pose (the reference minus the tracking error the loop scores);
- ``odom/estimated`` ``nav_msgs/Odometry``, child frame ``<robot_id>/base_link_estimated``:
  the pose the controller was given (the measurement, or the state estimate under real
  sensing), with the wheel-side v, omega as its twist;
- ``reference`` ``nav_msgs/Path``: the reference poses so far (the last ``PATH_KEEP``);
- ``wheel_torques`` ``std_msgs/Float64MultiArray``: [tau_left, tau_right] N m (the paper's wheels);
- ``/diagnostics`` ``diagnostic_msgs/DiagnosticArray``: ``wmr_hil/<robot_id>/fault_observer``
  (dv_hat, domega_hat; WARN once either passes ``DETECT``), and the run's end (its stop reason);
- ``/tf`` ``tf2_msgs/TFMessage`` (odom -> both child frames) where ``tf2_msgs`` can be
  imported (a sourced ROS 2); the registry's wheels have no tf2_msgs: ``self.tf`` is False
  and ``tf_note`` says so.

``session_config``: a ros2 link config (its domain, environment and DDS profile), or None:
the domain from ``$ROS_DOMAIN_ID`` (else 0), the loopback profiles.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError

from . import env as ros_env
from .config import QosSpec, load
from .mapping import seconds_to_ns, split_ns, yaw_quaternion

PATH_KEEP = 2000
#: |dv_hat| [m/s] or |domega_hat| [rad/s] above which the observer's status is WARN
DETECT = 0.025


class Ros2TelemetryPublisher:
    def __init__(self, session_config: str | Path | None = None, robot_id: str = "wmr1",
                 every_n_ticks: int = 10, listen: list[str] | None = None,
                 connect: list[str] | None = None):
        if not (isinstance(every_n_ticks, int) and every_n_ticks >= 1):
            raise ConfigError(f"telemetry.every_n_ticks: must be an integer >= 1, got {every_n_ticks!r}")
        if listen or connect:
            raise ConfigError("telemetry ros2: --telemetry-listen has no meaning on ROS 2 "
                              "(DDS discovers its peers; the domain is in the ros2 link config)")
        cfg = load(session_config)
        domain = cfg.domain_id if session_config is not None else int(os.environ.get("ROS_DOMAIN_ID", "0"))
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path as PathMsg
        from std_msgs.msg import Float64MultiArray
        from .node import RosNode
        self.robot_id = robot_id
        self.every_n_ticks = every_n_ticks
        self.domain_id = domain
        self.ns = f"/wmr_hil/{robot_id}"
        self.key = self.ns
        self.endpoint = f"ros2 domain {domain}"
        envd = ros_env.ros_environment(domain, cfg.fastdds_profile, system=cfg.environment == "system")
        self.rn = rn = RosNode("wmr_hil_telemetry", domain, envd)
        self.session = rn
        q = QosSpec("reliable", 10, "volatile")
        self._p_true = rn.publisher(Odometry, f"{self.ns}/odom/true", q)
        self._p_est = rn.publisher(Odometry, f"{self.ns}/odom/estimated", q)
        self._p_path = rn.publisher(PathMsg, f"{self.ns}/reference", q)
        self._p_tau = rn.publisher(Float64MultiArray, f"{self.ns}/wheel_torques", q)
        self._p_diag = rn.publisher(DiagnosticArray, "/diagnostics", q)
        self.topics = [f"{self.ns}/odom/true", f"{self.ns}/odom/estimated", f"{self.ns}/reference",
                       f"{self.ns}/wheel_torques", "/diagnostics"]
        try:
            from tf2_msgs.msg import TFMessage
            self._p_tf = rn.publisher(TFMessage, "/tf", q)
            self.tf, self.tf_note = True, "/tf published"
            self.topics.append("/tf")
        except ImportError:
            self._p_tf = None
            self.tf, self.tf_note = False, ("no /tf: tf2_msgs cannot be imported (not among "
                                            "the registry's ros-jazzy wheels; source a ROS 2)")
        self._path = PathMsg()
        self._path.header.frame_id = "odom"
        self._calls = 0
        self.published = 0

    # messages -----------------------------------------------------------------------------
    def _odom(self, stamp, child: str, x: float, y: float, th: float, v: float = 0.0, w: float = 0.0):
        from nav_msgs.msg import Odometry
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = stamp
        o.header.frame_id = "odom"
        o.child_frame_id = child
        o.pose.pose.position.x, o.pose.pose.position.y = float(x), float(y)
        _, _, o.pose.pose.orientation.z, o.pose.pose.orientation.w = yaw_quaternion(float(th))
        o.twist.twist.linear.x, o.twist.twist.angular.z = float(v), float(w)
        return o

    def _diag(self, stamp, name: str, level: int, message: str, values: dict[str, Any]):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        a = DiagnosticArray()
        a.header.stamp.sec, a.header.stamp.nanosec = stamp
        s = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                             hardware_id=self.robot_id)
        s.values = [KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v))
                    for k, v in values.items()]
        a.status = [s]
        return a

    def publish(self, t: float, pose: Any, errors: dict | None = None,
                fault_estimates: dict | None = None, timing: dict | None = None) -> bool:
        k = self._calls
        self._calls = k + 1
        if k % self.every_n_ticks:
            return False
        return self.send(k, t, pose, errors, fault_estimates, timing)

    def send(self, tick: int, t: float, pose: Any, errors: dict | None = None,
             fault_estimates: dict | None = None, timing: dict | None = None,
             **extra: Any) -> bool:
        if self.rn is None:
            return False
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Float64MultiArray
        stamp = split_ns(seconds_to_ns(max(float(t), 0.0)))
        name = f"wmr_hil/{self.robot_id}"
        if extra.get("final"):
            reason = extra.get("stop_reason")
            self._p_diag.publish(self._diag(stamp, f"{name}/run", 0 if extra.get("completed") else 2,
                                            f"run ended: {reason or 'completed'}",
                                            {"completed": extra.get("completed"), "ticks": tick}))
            self.published += 1
            return True
        if not isinstance(pose, dict):
            pose = {"x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2]}
        x, y, th = pose.get("x_m", 0.0), pose.get("y_m", 0.0), pose.get("theta_rad", 0.0)
        e = errors or {}
        est = self._odom(stamp, f"{self.robot_id}/base_link_estimated", x, y, th,
                         extra.get("v_mps", 0.0), extra.get("omega_radps", 0.0))
        self._p_est.publish(est)
        ref = extra.get("reference")
        if ref is not None:
            rx, ry, rth = ref
            tx, ty, tth = rx - e.get("ex_m", 0.0), ry - e.get("ey_m", 0.0), rth - e.get("etheta_rad", 0.0)
            true = self._odom(stamp, f"{self.robot_id}/base_link_true", tx, ty, tth)
            self._p_true.publish(true)
            ps = PoseStamped()
            ps.header.stamp.sec, ps.header.stamp.nanosec = stamp
            ps.header.frame_id = "odom"
            ps.pose.position.x, ps.pose.position.y = float(rx), float(ry)
            _, _, ps.pose.orientation.z, ps.pose.orientation.w = yaw_quaternion(float(rth))
            self._path.poses.append(ps)
            if len(self._path.poses) > PATH_KEEP:
                del self._path.poses[0]
            self._path.header.stamp = ps.header.stamp
            self._p_path.publish(self._path)
            if self._p_tf is not None:
                self._publish_tf(stamp, ((est.child_frame_id, x, y, th), (true.child_frame_id, tx, ty, tth)))
        tau = extra.get("tau_nm")
        if tau is not None:
            self._p_tau.publish(Float64MultiArray(data=[float(tau[0]), float(tau[1])]))
        fe = fault_estimates or {}
        dv, dw = float(fe.get("dv_hat_mps", 0.0)), float(fe.get("domega_hat_radps", 0.0))
        warn = abs(dv) > DETECT or abs(dw) > DETECT
        self._p_diag.publish(self._diag(
            stamp, f"{name}/fault_observer", 1 if warn else 0,
            "actuator fault detected" if warn else "no fault detected",
            {"dv_hat_mps": dv, "domega_hat_radps": dw, "t_s": float(t), **(extra.get("isolation") or {})}))
        self.published += 1
        return True

    def _publish_tf(self, stamp, frames) -> None:
        from geometry_msgs.msg import TransformStamped
        from tf2_msgs.msg import TFMessage
        out = []
        for child, x, y, th in frames:
            ts = TransformStamped()
            ts.header.stamp.sec, ts.header.stamp.nanosec = stamp
            ts.header.frame_id, ts.child_frame_id = "odom", child
            ts.transform.translation.x, ts.transform.translation.y = float(x), float(y)
            _, _, ts.transform.rotation.z, ts.transform.rotation.w = yaw_quaternion(float(th))
            out.append(ts)
        self._p_tf.publish(TFMessage(transforms=out))

    def close(self) -> None:
        rn, self.rn = self.rn, None
        self.session = None
        if rn is not None:
            rn.close()

    def __enter__(self) -> "Ros2TelemetryPublisher":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
