"""Foxglove views of a run (``--record DIR --format foxglove``, ``--live``): the Recorder's rows
as Foxglove's well-known schemas (protobuf, through ``foxglove-sdk``), beside the numeric
JSON channels of :mod:`wmr_hil.run.mcap_record`, into an MCAP file and/or a WebSocket server.

Frames: ``world`` (the reference's plane), and one robot frame per source, each a
``FrameTransform`` world -> child on ``/tf``: ``base_link`` (the true pose, what the plant
did), ``base_link_measured`` (what the controller received), ``base_link_estimated`` (the
pose the controller acted on: the state estimator's). Channels:

- ``/tf`` (``foxglove.FrameTransforms``): the three transforms of a row;
- ``/pose/true_frame``, ``/pose/measured_frame``, ``/pose/estimated_frame``,
  ``/reference/pose`` (``foxglove.PoseInFrame``, frame ``world``);
- ``/scene`` (``foxglove.SceneUpdate``): the robot (body and wheels, frame-locked to
  ``base_link``), the reference path and the true path so far (sent again every
  :data:`SCENE_EVERY_S` of run time, so a live viewer joining late sees them);
- ``/joint_states`` (``foxglove.JointStates``): the wheels ``wheel_left``, ``wheel_right``:
  velocity = the measured wheel speed [rad/s], effort = the applied torque [N m];
- ``/events`` (``foxglove.Log``): each injected fault channel switching on or off, and at the
  end the detection and isolation (times from the run's result), and how the run ended;
- the numeric channels of :data:`~wmr_hil.run.mcap_record.CHANNELS` (JSON, ``t_s`` first),
  and ``/errors`` (JSON): the true pose's tracking errors, for plots.

``configs/foxglove/wmr_hil_layout.json`` is a Foxglove layout for these channels.

Times: ``log_time`` and every well-known message's ``timestamp`` are the run's start on the
wall clock (epoch ns, taken when the sink opens) plus the row's run time ``t_s``; the run's
own time is ``t_s`` in every JSON message, and the start is in the ``wmr-hil`` metadata
record (``start_wall_ns``). The MCAP header's profile is :data:`PROFILE`.
"""

from __future__ import annotations

import json
import math
import time
from operator import itemgetter
from pathlib import Path
from typing import Any, Sequence

from wmr_hil.run.mcap_record import CHANNELS, json_template, json_with_nulls, jsonable

#: the MCAP header's profile: a custom profile name (the MCAP spec reserves ros1/ros2 only)
PROFILE = "wmr-hil-foxglove"
#: run time between two scene updates (path so far, robot) [s]
SCENE_EVERY_S = 0.5
#: path points kept per second of run time (the scene's lines)
PATH_POINTS_PER_S = 20.0
#: child frame of each pose source
FRAMES = {"true": "base_link", "measured": "base_link_measured", "estimated": "base_link_estimated"}
_POSE_COLUMNS = {"true": ("x_true_m", "y_true_m", "theta_true_rad"),
                 "measured": ("x_m", "y_m", "theta_rad"),
                 "estimated": ("x_hat_m", "y_hat_m", "theta_hat_rad")}
#: the injected channels whose switching on or off is an event: (column, what it is); the
#: true Δv, Δω follow from the loss fractions and are not events of their own
EVENT_COLUMNS = (("delta_mass_kg", "model error"), ("delta_inertia_kgm2", "model error"),
                 ("v_loss_frac", "fault"), ("omega_loss_frac", "fault"))
#: ``/errors``: the tracking errors of the true pose (what the metrics score)
ERROR_FIELDS = ("t_s", "x_error_m", "y_error_m", "heading_error_rad", "position_error_m")


def need_foxglove(what: str = "--format foxglove") -> Any:
    try:
        import foxglove  # noqa: F401
    except ImportError as exc:
        from wmr_hil.exceptions import ConfigError
        raise ConfigError(f"{what}: needs foxglove-sdk (pip install 'wmr-hil[foxglove]'): "
                          f"{exc}") from None
    return foxglove


def _find(d: Any, key: str, default: float) -> float:
    """The first value of ``key`` anywhere in the nested dict ``d`` (the robot's size)."""
    if isinstance(d, dict):
        if isinstance(d.get(key), (int, float)):
            return float(d[key])
        for v in d.values():
            r = _find(v, key, math.nan)
            if r == r:
                return r
    return default


def yaw_quaternion(theta: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``theta`` [rad] about z."""
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


class FoxgloveStream:
    """The channels of one run on a ``foxglove.Context``; :meth:`write` publishes a row to
    whatever sinks the context has (an MCAP writer, a WebSocket server)."""

    def __init__(self, columns: Sequence[str], meta: dict[str, Any], context: Any = None,
                 start_wall_ns: int | None = None):
        fg = need_foxglove()
        from foxglove import channels as ch
        from foxglove import messages as msg
        self.fg, self.msg = fg, msg
        self.ctx = context if context is not None else fg.Context()
        self.columns = tuple(columns)
        idx = {c: i for i, c in enumerate(self.columns)}
        self.start_ns = time.time_ns() if start_wall_ns is None else int(start_wall_ns)
        c = self.ctx
        self.tf = ch.FrameTransformsChannel("/tf", context=c)
        self.poses = {src: ch.PoseInFrameChannel(f"/pose/{src}_frame", context=c) for src in FRAMES}
        self.ref_pose = ch.PoseInFrameChannel("/reference/pose", context=c)
        self.scene = ch.SceneUpdateChannel("/scene", context=c)
        self.joints = ch.JointStatesChannel("/joint_states", context=c)
        self.events = ch.LogChannel("/events", context=c)
        self.numeric = []
        for topic, cols in CHANNELS.items():
            cols = tuple(x for x in cols if x in idx)
            if not cols:
                continue
            fields = ("t_s", *cols)
            schema = {"title": f"wmr_hil{topic.replace('/', '.')}", "type": "object",
                      "properties": {f: {"type": ["number", "null"]} for f in fields}}
            chan = fg.Channel(topic, schema=schema, context=c)
            tmpl = json_template(fields)
            self.numeric.append((chan.base, itemgetter(*(idx[f] for f in fields)), fields, tmpl))
        self.errors = fg.Channel("/errors", context=c, schema={
            "title": "wmr_hil.errors", "type": "object",
            "properties": {f: {"type": ["number", "null"]} for f in ERROR_FIELDS}})
        self._it = idx["t_s"]
        self._pose = {s: itemgetter(*(idx[k] for k in cols)) for s, cols in _POSE_COLUMNS.items()
                      if all(k in idx for k in cols)}
        self._ref = itemgetter(idx["ref_x_m"], idx["ref_y_m"], idx["ref_theta_rad"])
        self._wheels = itemgetter(idx["wheel_left_radps"], idx["wheel_right_radps"],
                                  idx["tau_left_applied_nm"], idx["tau_right_applied_nm"])
        self._faults = tuple((f, idx[f], what) for f, what in EVENT_COLUMNS if f in idx)
        self._fault_on = {f: False for f, _, _ in self._faults}
        self.wheel_radius_m = _find(meta, "wheel_radius_m", 0.1)
        self.half_track_m = _find(meta, "half_track_m", 0.5)
        self.ref_path: list[tuple[float, float]] = []
        self.true_path: list[tuple[float, float]] = []
        self._path_dt = 1.0 / PATH_POINTS_PER_S
        self._next_path = -math.inf
        self._next_scene = -math.inf
        self.rows = 0
        self.last_t = 0.0

    # -- helpers
    def stamp(self, t_s: float) -> int:
        return self.start_ns + max(0, int(round(t_s * 1e9)))

    def _ts(self, ns: int) -> Any:
        from foxglove.messages import Timestamp
        return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def _pose_msg(self, x: float, y: float, th: float) -> Any:
        m = self.msg
        qx, qy, qz, qw = yaw_quaternion(th)
        return m.Pose(position=m.Vector3(x=x, y=y, z=0.0),
                      orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))

    def log_event(self, t_s: float, text: str, level: str = "Warning") -> None:
        ns = self.stamp(t_s)
        m = self.msg
        self.events.log(m.Log(timestamp=self._ts(ns), level=getattr(m.LogLevel, level),
                              message=text, name="wmr-hil"), log_time=ns)

    def _scene_msg(self, ns: int) -> Any:
        m = self.msg
        ts = self._ts(ns)
        r, R = self.wheel_radius_m, self.half_track_m
        body = m.CubePrimitive(pose=m.Pose(position=m.Vector3(x=0.0, y=0.0, z=r),
                                           orientation=m.Quaternion(w=1.0)),
                               size=m.Vector3(x=1.2 * R, y=1.6 * R, z=r),
                               color=m.Color(r=0.2, g=0.45, b=0.85, a=0.9))
        # a wheel: a cylinder (axis z) turned 90 degrees about x so its axis is the axle (y)
        s = math.sqrt(0.5)
        wheels = [m.CylinderPrimitive(
            pose=m.Pose(position=m.Vector3(x=0.0, y=side * R, z=r),
                        orientation=m.Quaternion(x=s, w=s)),
            size=m.Vector3(x=2 * r, y=2 * r, z=0.4 * r), bottom_scale=1.0, top_scale=1.0,
            color=m.Color(r=0.1, g=0.1, b=0.1, a=1.0)) for side in (1.0, -1.0)]
        robot = m.SceneEntity(timestamp=ts, frame_id=FRAMES["true"], id="robot", frame_locked=True,
                              cubes=[body], cylinders=wheels)

        def line(name: str, pts: list, color: Any) -> Any:
            return m.SceneEntity(timestamp=ts, frame_id="world", id=name, lines=[m.LinePrimitive(
                type=m.LinePrimitiveLineType.LineStrip, thickness=2.0, scale_invariant=True,
                points=[m.Point3(x=x, y=y, z=0.0) for x, y in pts], color=color)])
        return m.SceneUpdate(entities=[
            robot, line("reference_path", self.ref_path, m.Color(r=0.0, g=0.0, b=0.0, a=1.0)),
            line("true_path", self.true_path, m.Color(r=0.85, g=0.3, b=0.1, a=1.0))])

    # -- rows
    def write(self, row: Sequence[float]) -> None:
        t = row[self._it]
        ns = self.stamp(t)
        ts = self._ts(ns)
        m = self.msg
        self.rows += 1
        self.last_t = t
        for chan, get, fields, tmpl in self.numeric:
            vals = get(row)
            s = sum(vals)
            if s - s == 0.0:  # all finite (one test for any NaN or infinity)
                chan.log((tmpl % vals).encode(), ns)
            else:  # a faulted sensor's NaN
                chan.log(json_with_nulls(fields, vals), ns)
        tfs = []
        for src, get in self._pose.items():
            x, y, th = get(row)
            qx, qy, qz, qw = yaw_quaternion(th)
            pos, rot = m.Vector3(x=x, y=y, z=0.0), m.Quaternion(x=qx, y=qy, z=qz, w=qw)
            self.poses[src].log(m.PoseInFrame(timestamp=ts, frame_id="world",
                                              pose=m.Pose(position=pos, orientation=rot)),
                                log_time=ns)
            tfs.append(m.FrameTransform(timestamp=ts, parent_frame_id="world",
                                        child_frame_id=FRAMES[src], translation=pos,
                                        rotation=rot))
        self.tf.log(m.FrameTransforms(transforms=tfs), log_time=ns)
        rx, ry, rth = self._ref(row)
        if "true" in self._pose:  # what the metrics score: the reference minus the true pose
            x, y, th = self._pose["true"](row)
            ex, ey = rx - x, ry - y
            self.errors.log({"t_s": t, "x_error_m": ex, "y_error_m": ey,
                             "heading_error_rad": (rth - th + math.pi) % (2 * math.pi) - math.pi,
                             "position_error_m": math.hypot(ex, ey)}, log_time=ns)
        self.ref_pose.log(m.PoseInFrame(timestamp=ts, frame_id="world",
                                        pose=self._pose_msg(rx, ry, rth)), log_time=ns)
        wl, wr, tl, tr = self._wheels(row)
        self.joints.log(m.JointStates(timestamp=ts, joints=[
            m.JointState(name="wheel_left", velocity=wl, effort=tl),
            m.JointState(name="wheel_right", velocity=wr, effort=tr)]), log_time=ns)
        for f, i, what in self._faults:
            on = row[i] != 0.0
            if on != self._fault_on[f]:
                self._fault_on[f] = on
                self.log_event(t, f"{what} {f} {'on' if on else 'off'} at t = {t:.3f} s"
                               + (f" (value {row[i]:.4g})" if on else ""),
                               level="Warning" if what == "fault" else "Info")
        if t >= self._next_path:
            self._next_path = t + self._path_dt
            self.ref_path.append((rx, ry))
            if "true" in self._pose:
                self.true_path.append(self._pose["true"](row)[:2])
        if t >= self._next_scene:
            self._next_scene = t + SCENE_EVERY_S
            self.scene.log(self._scene_msg(ns), log_time=ns)

    def finish(self, result: dict[str, Any] | None) -> None:
        """The end: the whole paths, the detection and isolation events, how the run ended."""
        t = self.last_t
        self.scene.log(self._scene_msg(self.stamp(t)), log_time=self.stamp(t))
        res = result or {}
        obs = res.get("observer") or {}
        det = obs.get("fault_detection_time_s")
        if det is not None and math.isfinite(det):
            onset = obs.get("fault_onset_s")
            after = f", {(det - onset) * 1e3:.1f} ms after onset" if onset is not None else ""
            self.log_event(det, f"fault detected at t = {det:.3f} s{after}")
        iso, iso_t = obs.get("isolation_channel"), obs.get("isolation_time_s")
        if iso and iso_t is not None:
            self.log_event(iso_t, f"fault isolated: {iso} at t = {iso_t:.3f} s")
        if result is not None:
            ok = result.get("completed")
            self.log_event(t, f"run {'completed' if ok else 'stopped'}: "
                              f"{result.get('stop_reason') or 'end'}",
                           level="Info" if ok else "Error")


class FoxgloveSink:
    """A Recorder sink: the rows as a Foxglove MCAP at ``path`` (foxglove-sdk's writer)."""

    def __init__(self, path: str | Path, columns: Sequence[str], meta: dict[str, Any],
                 stream: FoxgloveStream | None = None):
        fg = need_foxglove()
        from foxglove.mcap import MCAPWriteOptions
        self.path = Path(path)
        self.stream = stream if stream is not None else FoxgloveStream(columns, meta)
        self._w = fg.open_mcap(self.path, allow_overwrite=True, context=self.stream.ctx,
                               writer_options=MCAPWriteOptions(profile=PROFILE))
        self._w.write_metadata("wmr-hil", {"meta": json.dumps(jsonable(meta)),
                                           "start_wall_ns": str(self.stream.start_ns)})
        self.closed = False

    def write(self, row: Sequence[float]) -> None:
        self.stream.write(row)

    def flush(self) -> None:
        if not self.closed:
            self._w.flush()

    def close(self, result: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.stream.finish(result)
            if result is not None:
                self._w.write_metadata("result", {"result": json.dumps(jsonable(result))})
        finally:
            self._w.close()
