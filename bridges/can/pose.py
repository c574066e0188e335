"""Where the pose comes from (``[pose] source`` of the link config).

- ``can``: a localisation node on the same bus sends ``PoseXY`` and ``PoseTheta`` (the frames
  of ``configs/can/wmr.dbc``, at function code | the localisation node id; ``PoseTheta``
  carries a cycle counter). A simulated localisation node also takes the plant-fault frames
  and announces the plant channels it serves in its heartbeat (``HeartbeatDrive`` layout).
- ``odometry``: wheel odometry on the controller side, by the project's state estimator
  (:class:`EstimatorOdometry`: :class:`wmr_hil.sensing.estimator.PoseEstimator` with no pose source
  and no gyro, so nothing is fused: it integrates the wheel readings) from the drives'
  wheel positions where they report them, else their velocities. It cannot see the paper's
  velocity losses (the wheels do not). :class:`Odometry` is the plain integrator the link
  used before; the estimator path agrees with it exactly on a line and to O((w h)^2)
  relative on an arc (tests/test_odometry.py).

Decoders are small pure functions over bytes (``ValueError`` on a bad frame).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import can

from wmr_hil.control.kinematics import Kinematics
from wmr_hil.sensing.sensors import Sensed

from .frames import FAULT_PLANT, PLANT_FAULT_FRAMES
from .plants import channels_of

_NO_T = -math.inf  # no pose sample, no gyro sample

# function codes of the wmr.dbc frames (the node id is or-ed in)
FC_POSE_XY, FC_POSE_THETA, FC_FAULT_MASS, FC_FAULT_LOSS, FC_HEARTBEAT = 0x180, 0x280, 0x300, 0x400, 0x700
_XY = struct.Struct("<ff")
_TH = struct.Struct("<fB")
_HB = struct.Struct("<BBBBB")
_PF = struct.Struct("<ff")
#: PoseXY/PoseTheta bounds of wmr.dbc
POSE_LIMIT = 1.0e6


def localisation_ids(node_id: int) -> dict[str, int]:
    return {"PoseXY": FC_POSE_XY | node_id, "PoseTheta": FC_POSE_THETA | node_id,
            "PlantFaultMass": FC_FAULT_MASS | node_id, "PlantFaultLoss": FC_FAULT_LOSS | node_id,
            "Heartbeat": FC_HEARTBEAT | node_id}


def decode_pose_xy(data: bytes) -> tuple[float, float]:
    if len(data) != 8:
        raise ValueError(f"PoseXY: expected 8 bytes, got {len(data)}")
    x, y = _XY.unpack(data)
    if not (abs(x) <= POSE_LIMIT and abs(y) <= POSE_LIMIT):  # also NaN
        raise ValueError(f"PoseXY: out of range ({x!r}, {y!r})")
    return x, y


def decode_pose_theta(data: bytes) -> tuple[float, int]:
    if len(data) != 5:
        raise ValueError(f"PoseTheta: expected 5 bytes, got {len(data)}")
    th, c = _TH.unpack(data)
    if not abs(th) <= POSE_LIMIT:
        raise ValueError(f"PoseTheta: out of range {th!r}")
    return th, c


def encode_pose(x: float, y: float, theta: float, counter: int) -> tuple[bytes, bytes]:
    return _XY.pack(x, y), _TH.pack(theta, counter & 0xFF)


def decode_localisation_heartbeat(data: bytes) -> dict[str, int]:
    """The simulated localisation node's heartbeat (wmr.dbc ``HeartbeatDrive`` layout; byte 0
    is the CANopen NMT state, so a CANopen master reads it as a heartbeat too)."""
    if len(data) != 5:
        raise ValueError(f"localisation heartbeat: expected 5 bytes, got {len(data)}")
    n, mode, flags, chans, seq = _HB.unpack(data)
    return {"nmt_state": n, "drive_mode": mode, "fault_flags": flags, "plant_channels": chans,
            "config_seq": seq}


def encode_localisation_heartbeat(nmt_state: int, fault_flags: int, plant_channels: int) -> bytes:
    return _HB.pack(nmt_state, 0, fault_flags, plant_channels, 0)


def decode_plant_fault(fc: int, data: bytes) -> dict[str, float]:
    name = "PlantFaultMass" if fc == FC_FAULT_MASS else "PlantFaultLoss"
    if len(data) != 8:
        raise ValueError(f"{name}: expected 8 bytes, got {len(data)}")
    a, b = _PF.unpack(data)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name}: non-finite value ({a!r}, {b!r})")
    ca, cb = PLANT_FAULT_FRAMES[name]
    return {ca: a, cb: b}


def encode_plant_fault(name: str, values: dict[str, float]) -> bytes:
    ca, cb = PLANT_FAULT_FRAMES[name]
    return _PF.pack(values.get(ca, 0.0), values.get(cb, 0.0))


class EstimatorOdometry:
    """``pose.source = "odometry"``: the drives' wheel readings integrated by the project's
    state estimator (:class:`wmr_hil.sensing.estimator.PoseEstimator`, the EKF every controller
    runs on under real sensing) with no pose source and no gyro: no measurement is fused, so
    it is its prediction alone, the midpoint-heading integration of the wheel-side body
    velocities (and its covariance is never propagated: nothing asks for it).

    ``from_position``: each cycle's wheel *positions* [rad, the paper's sense, unwrapped]
    are the readings; the mean wheel speeds over the cycle are their differences over
    ``dt_s`` (as encoder counts are in :mod:`wmr_hil.sensing.sensors`), so the distance each wheel
    rolled is exact whatever ``dt_s`` is (wall clock, lost cycles). Else the instantaneous
    wheel speeds at the cycle's end, averaged with the last ones (trapezoid) by the
    estimator itself. Time enters as ``dt_s``."""

    __slots__ = ("est", "r", "R", "t", "ql", "qr", "from_position", "_body")

    def __init__(self, robot: Any, dt_s: float, x_m: float, y_m: float, theta_rad: float,
                 wl_radps: float, wr_radps: float, ql_rad: float | None = None,
                 qr_rad: float | None = None):
        from wmr_hil.sensing.estimator import PoseEstimator
        from wmr_hil.control.params import InitialState
        from wmr_hil.sensing.spec import EstimatorSpec
        from wmr_hil.sensing.sensors import EncoderSpec, SensorSpec

        self.r, self.R = robot.wheel_radius_m, robot.half_track_m
        self.from_position = ql_rad is not None and qr_rad is not None
        #: wheel odometry only: no pose source, no gyro, no fault states (nothing observes them)
        sensors = SensorSpec("drive odometry", pose=None, encoders=EncoderSpec(), gyro=None,
                             ideal=False)
        self.est = est = PoseEstimator(EstimatorSpec(fault_states=False), sensors, robot, dt_s,
                                       InitialState(x_m=x_m, y_m=y_m, theta_rad=theta_rad))
        # readings are the mean speeds over the cycle (position differences), as encoder
        # counts are; else instantaneous speeds (the estimator takes the trapezoid)
        est.enc_avg = self.from_position
        self.ql, self.qr = ql_rad, qr_rad
        self.t = 0.0
        self._body = Kinematics.of(robot).body  # the wheel convention's one home
        self._step(wl_radps, wr_radps)

    def _step(self, wl: float, wr: float) -> tuple[float, float, float]:
        t = self.t
        v, w = self._body(wl, wr)
        reading = Sensed(t, 0.0, 0.0, 0.0, v, w, wl, wr, _NO_T, 0.0, _NO_T)
        return self.est.step(reading, t, 0.0)

    def update(self, wl_radps: float, wr_radps: float, dt_s: float,
               ql_rad: float | None = None, qr_rad: float | None = None) -> tuple[float, float, float]:
        """One cycle: the wheel speeds at its end (and, ``from_position``, the wheel
        positions) over ``dt_s`` -> the pose at its end."""
        est = self.est
        if not dt_s > 0.0:  # no time passed: nothing to integrate (keep the last positions)
            return est.x, est.y, est.th
        self.t += dt_s
        if self.from_position:
            wl_radps = (ql_rad - self.ql) / dt_s
            wr_radps = (qr_rad - self.qr) / dt_s
            self.ql, self.qr = ql_rad, qr_rad
        return self._step(wl_radps, wr_radps)


class Odometry:
    """The plain integrator (the link's odometry before it ran on the state estimator; now
    the reference :class:`EstimatorOdometry` is checked against): the pose integrated from
    the wheel-side body
    velocities reported at the end of each interval, with their mean over the interval
    (trapezoid, exact in heading for a constant acceleration) along an arc (the heading at
    mid-interval). Pure; time enters as ``dt_s``."""

    __slots__ = ("x", "y", "th", "v", "w")

    def __init__(self, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0,
                 v_mps: float = 0.0, omega_radps: float = 0.0):
        self.x, self.y, self.th = x_m, y_m, theta_rad
        self.v, self.w = v_mps, omega_radps

    def update(self, v_mps: float, omega_radps: float, dt_s: float) -> tuple[float, float, float]:
        vm = 0.5 * (self.v + v_mps)
        dth = 0.5 * (self.w + omega_radps) * dt_s
        self.v, self.w = v_mps, omega_radps
        mid = self.th + 0.5 * dth
        if abs(dth) > 1e-9:
            chord = vm * dt_s * math.sin(0.5 * dth) / (0.5 * dth)
        else:
            chord = vm * dt_s
        self.x += chord * math.cos(mid)
        self.y += chord * math.sin(mid)
        self.th += dth
        return self.x, self.y, self.th


class LocalisationClient:
    """The controller side of a localisation node (``pose.source = "can"``), mixed into the
    real-drive profiles (:class:`~.realdrive.RealDriveProfile`: ``link``, ``config``,
    ``use_pose``, ``_pose_xy_id``, ``_pose_th_id``, ``_loc_hb_id``, ``_pf_ids``, ``_pxy``,
    ``_pth``, ``loc_state``, ``_cyclic``, ``_attach_until``, ``_wait``): its heartbeat at
    bring-up, its pose frames, the plant-fault frames sent to it."""

    def _wait_localisation(self, deadline: float) -> None:
        """Pose from the bus: the localisation node's heartbeat (the project's own tells the
        plant channels; a CANopen one, its NMT state), or with ``pose.heartbeat = "none"``
        its pose frames."""
        if not self.use_pose:
            self.plant_channels = frozenset()
            return
        hb = self.config.pose.heartbeat
        node = self.config.pose.localisation_node_id
        if hb == "none":  # its first pose is waited for at the start (a node may send
            self.plant_channels = frozenset()  # only once the plant runs)
            return
        self._attach_until(lambda: self.loc_state is not None, deadline,
                           lambda: f"{self.name}: no heartbeat from the localisation node "
                                   f"{node} (frame id 0x{self._loc_hb_id:X}, pose.heartbeat = "
                                   f"\"{hb}\"; a node that sends only its pose frames: pose.heartbeat = "
                                   f"\"none\") within {self.link.settings.start_timeout_s} s")
        self.plant_channels = channels_of(self.loc_state["plant_channels"])

    def _initial_pose(self, timeout_s: float) -> tuple[float, float, float]:
        if self.use_pose:
            self._wait(lambda: self._pxy is not None and self._pth is not None, timeout_s,
                       lambda: f"{self.name}: no pose (PoseXY 0x{self._pose_xy_id:X}, PoseTheta "
                               f"0x{self._pose_th_id:X}) from the localisation node "
                               f"{self.config.pose.localisation_node_id} at the start")
            return self._pxy[0], self._pxy[1], self._pth[0]
        i = self.link.initial
        return i.x_m, i.y_m, i.theta_rad

    # -- frames of the localisation node ---------------------------------------------------
    def _on_loc_frame(self, fid: int, data: bytes) -> bool:
        """PoseXY/PoseTheta/heartbeat of the localisation node; True when it was one."""
        if fid == self._pose_th_id:
            self._pth = decode_pose_theta(data)
        elif fid == self._pose_xy_id:
            self._pxy = decode_pose_xy(data)
        elif fid == self._loc_hb_id:
            hb = self.config.pose.heartbeat
            if hb == "none":
                return False  # not ours to read (another node's, counted as unlisted)
            if hb == "canopen":
                if len(data) != 1:
                    raise ValueError(f"CANopen heartbeat: expected 1 byte, got {len(data)}")
                d = {"nmt_state": data[0], "fault_flags": 0, "plant_channels": 0}
            else:
                d = decode_localisation_heartbeat(data)
            self.loc_state = d
            if self._cyclic and d["fault_flags"] & FAULT_PLANT:
                self.link.fail(f"{self.name}: the localisation node "
                                f"{self.config.pose.localisation_node_id} reports a plant error; "
                                f"stopping the run")
        else:
            return False
        return True

    def _off_table(self, f: can.Message, fid: int, data: bytes) -> bool:
        """A frame not in the profile's own table: the localisation node's (True for
        PoseTheta, which may complete the cycle), else the profile's :meth:`_unlisted`."""
        if f.is_extended_id or f.is_remote_frame or not self._on_loc_frame(fid, data):
            self._unlisted(f, fid, data)
            return False
        return fid == self._pose_th_id

    def _unlisted(self, f: can.Message, fid: int, data: bytes) -> None:
        """A frame neither the profile's nor the localisation node's: counted."""
        self.link.count("unknown_id")

    # -- plant-side channels (a simulated localisation node only) --------------------------
    def _send_plant_faults(self) -> None:
        for frame, chans in PLANT_FAULT_FRAMES.items():
            if self._pf_dirty.intersection(chans):
                self.link.send(can.Message(arbitration_id=self._pf_ids[frame], is_extended_id=False,
                                            data=encode_plant_fault(frame, self._pf_values), is_rx=False))
        self._pf_dirty.clear()

    def _pose_schedule(self) -> tuple[list, list]:
        if not self.use_pose:
            return [], []
        return [("PoseXY", 8), ("PoseTheta", 5)], [("PlantFaultMass", 8), ("PlantFaultLoss", 8)]
