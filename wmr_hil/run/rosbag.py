"""ROS 2 bags of a run (``--record DIR --format rosbag2``): the Recorder's rows as ROS 2
messages (ros2msg schemas, CDR) in a rosbag2 of MCAP storage, with its ``metadata.yaml``,
written with ``rosbags`` (types of ROS 2 Jazzy), so ``ros2 bag info``, rviz (through
``ros2 bag play``), Foxglove and PlotJuggler open it.

``DIR/<name>.rosbag2/`` holds (one message per row unless said):

- ``/tf`` (``tf2_msgs/msg/TFMessage``): world -> ``base_link`` (the true pose), world ->
  ``base_link_measured`` (the pose the controller received), world -> ``base_link_estimated``
  (the pose it acted on: the state estimator's), as in the Foxglove recording;
- ``/odom/true``, ``/odom/measured`` (``nav_msgs/msg/Odometry``): pose and body velocities;
  ``/odom/estimated``: the estimated pose with its variances on the covariance diagonal;
- ``/joint_states`` (``sensor_msgs/msg/JointState``): ``wheel_left``, ``wheel_right``, the
  measured wheel speeds [rad/s] and the applied torques [N m] (no positions);
- ``/reference`` (``geometry_msgs/msg/PoseStamped``): the reference pose, frame ``world``;
- ``/diagnostics`` (``diagnostic_msgs/msg/DiagnosticArray``, on events): the run's start
  (OK), each injected fault channel switching on (WARN) or off, and at the end the detection
  and isolation (WARN, from the run's result) and how the run ended (OK or ERROR).

Stamps (header and bag time): the run's start on the wall clock (epoch ns) plus the row's
run time. A killed run's bag has its messages but no ``metadata.yaml`` (rosbag2's own
``ros2 bag reindex`` rebuilds it).
"""

from __future__ import annotations

import math
import time
from operator import itemgetter
from pathlib import Path
from typing import Any, Sequence

from wmr_hil.run.foxglove import EVENT_COLUMNS, FRAMES, yaw_quaternion

#: topic -> ROS 2 message type
TOPICS = {"/tf": "tf2_msgs/msg/TFMessage", "/odom/true": "nav_msgs/msg/Odometry",
          "/odom/measured": "nav_msgs/msg/Odometry", "/odom/estimated": "nav_msgs/msg/Odometry",
          "/joint_states": "sensor_msgs/msg/JointState", "/reference": "geometry_msgs/msg/PoseStamped",
          "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
_SOURCES = {"true": ("x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps"),
            "measured": ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps"),
            "estimated": ("x_hat_m", "y_hat_m", "theta_hat_rad", "v_mps", "omega_radps")}


class RosbagSink:
    """A Recorder sink: the rows as a rosbag2 (MCAP storage) in the folder ``path``."""

    def __init__(self, path: str | Path, columns: Sequence[str], meta: dict[str, Any]):
        try:
            import numpy as np
            from rosbags.rosbag2 import StoragePlugin, Writer
            from rosbags.typesys import Stores, get_typestore
        except ImportError as exc:
            from wmr_hil.exceptions import ConfigError
            raise ConfigError(f"--format rosbag2: needs rosbags (pip install 'wmr-hil[rosbag]'): "
                              f"{exc}") from None
        self.np = np
        self.path = Path(path)
        if self.path.exists():  # a rerun of the same recording name replaces it, as the CSV
            import shutil
            shutil.rmtree(self.path)
        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.T = self.ts.types
        self._w = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._w.open()
        self.conn = {t: self._w.add_connection(t, ty, typestore=self.ts) for t, ty in TOPICS.items()}
        idx = {c: i for i, c in enumerate(columns)}
        self._it = idx["t_s"]
        self._src = {s: itemgetter(*(idx[c] for c in cols)) for s, cols in _SOURCES.items()}
        self._var = itemgetter(idx["var_x_hat_m2"], idx["var_y_hat_m2"], idx["var_theta_hat_rad2"])
        self._ref = itemgetter(idx["ref_x_m"], idx["ref_y_m"], idx["ref_theta_rad"])
        self._wheels = itemgetter(idx["wheel_left_radps"], idx["wheel_right_radps"],
                                  idx["tau_left_applied_nm"], idx["tau_right_applied_nm"])
        self._faults = tuple((f, idx[f], what) for f, what in EVENT_COLUMNS if f in idx)
        self._on = {f: False for f, _, _ in self._faults}
        self.start_ns = time.time_ns()
        self.last_t = 0.0
        self.closed = False
        self._diag(0.0, [("wmr-hil: run", 0, "run started", {"scenario": str(
            (meta.get("scenario") or {}).get("name", "")), "controller": str(
            (meta.get("controller") or {}).get("name", ""))})])

    # -- message parts
    def _stamp(self, ns: int) -> Any:
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _header(self, ns: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self._stamp(ns), frame_id=frame)

    def _pose(self, x: float, y: float, th: float) -> Any:
        T = self.T
        qx, qy, qz, qw = yaw_quaternion(th)
        return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                           orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))

    def _put(self, topic: str, ns: int, msg: Any) -> None:
        self._w.write(self.conn[topic], ns, self.ts.serialize_cdr(msg, TOPICS[topic]))

    def _diag(self, t_s: float, statuses: list[tuple[str, int, str, dict[str, str]]]) -> None:
        T = self.T
        ns = self.start_ns + max(0, int(round(t_s * 1e9)))
        st = [T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level, name=name, message=text, hardware_id="wmr-hil",
            values=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in kv.items()])
            for name, level, text, kv in statuses]
        self._put("/diagnostics", ns, T["diagnostic_msgs/msg/DiagnosticArray"](
            header=self._header(ns, ""), status=st))

    # -- rows
    def write(self, row: Sequence[float]) -> None:
        T, np = self.T, self.np
        t = row[self._it]
        self.last_t = t
        ns = self.start_ns + max(0, int(round(t * 1e9)))
        tfs = []
        zero36 = np.zeros(36)
        for src, get in self._src.items():
            x, y, th, v, w = get(row)
            pose = self._pose(x, y, th)
            tfs.append(T["geometry_msgs/msg/TransformStamped"](
                header=self._header(ns, "world"), child_frame_id=FRAMES[src],
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                    rotation=pose.orientation)))
            cov = zero36
            if src == "estimated":
                cov = np.zeros(36)
                cov[0], cov[7], cov[35] = self._var(row)
            odom = T["nav_msgs/msg/Odometry"](
                header=self._header(ns, "world"), child_frame_id=FRAMES[src],
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=v, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=w)), covariance=zero36))
            self._put(f"/odom/{src}", ns, odom)
        self._put("/tf", ns, T["tf2_msgs/msg/TFMessage"](transforms=tfs))
        wl, wr, tl, tr = self._wheels(row)
        self._put("/joint_states", ns, T["sensor_msgs/msg/JointState"](
            header=self._header(ns, ""), name=["wheel_left", "wheel_right"],
            position=np.zeros(0), velocity=np.array([wl, wr]), effort=np.array([tl, tr])))
        rx, ry, rth = self._ref(row)
        self._put("/reference", ns, T["geometry_msgs/msg/PoseStamped"](
            header=self._header(ns, "world"), pose=self._pose(rx, ry, rth)))
        for f, i, what in self._faults:
            on = row[i] != 0.0
            if on != self._on[f]:
                self._on[f] = on
                self._diag(t, [(f"wmr-hil: {what} {f}", 1 if on and what == "fault" else 0,
                                f"{what} {f} {'on' if on else 'off'} at t = {t:.3f} s",
                                {"t_s": repr(t), "value": repr(row[i])})])

    def flush(self) -> None:
        """Nothing to do: the MCAP storage writes its chunks as they fill."""

    def close(self, result: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            res = result or {}
            obs = res.get("observer") or {}
            det = obs.get("fault_detection_time_s")
            if det is not None and math.isfinite(det):
                self._diag(det, [("wmr-hil: detection", 1, f"fault detected at t = {det:.3f} s",
                                  {"t_s": repr(det), "onset_s": repr(obs.get("fault_onset_s"))})])
            iso, iso_t = obs.get("isolation_channel"), obs.get("isolation_time_s")
            if iso and iso_t is not None:
                self._diag(iso_t, [("wmr-hil: isolation", 1, f"fault isolated: {iso}",
                                    {"t_s": repr(iso_t), "channel": str(iso)})])
            if result is not None:
                ok = bool(result.get("completed"))
                self._diag(self.last_t, [("wmr-hil: run", 0 if ok else 2,
                                          f"run {'completed' if ok else 'stopped'}: "
                                          f"{result.get('stop_reason') or 'end'}", {})])
        finally:
            self._w.close()
