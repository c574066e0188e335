"""A reference from ROS 2: a planner's ``nav_msgs/Path`` (timed poses) as the trajectory the
fault-tolerant controller tracks, instead of a built-in one.

:func:`receive_path` subscribes the topic (reliable, transient local, depth 1: what a
planner that latches its path offers; a volatile publisher is matched too) and waits,
bounded, for one message. :class:`PathTrajectory` goes through the poses' positions at their
stamps (relative to the first) with a natural cubic spline per axis, so the reference has
the continuous velocity and acceleration and the piecewise-constant jerk the look-ahead law
and its derivative (eq. 15) need; the heading is that of the velocity (the poses'
orientations are not used: a path's heading and its direction of travel are the same thing
for a differential drive). Past the last stamp it goes on straight at the last velocity.
"""

from __future__ import annotations

import bisect
import time
from typing import Any, Sequence

import numpy as np

from wmr_hil.control.trajectories import Trajectory
from wmr_hil.exceptions import ConfigError, LinkTimeoutError

from . import env as ros_env
from .mapping import NS


def _natural_second_derivatives(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = len(t) - 1
    h = np.diff(t)
    m = np.zeros(n + 1)
    if n < 2:
        return m
    a = np.zeros((n - 1, n - 1))
    rhs = 6.0 * (np.diff(y[1:]) / h[1:] - np.diff(y[:-1]) / h[:-1])
    for i in range(n - 1):
        a[i, i] = 2.0 * (h[i] + h[i + 1])
        if i > 0:
            a[i, i - 1] = h[i]
        if i < n - 2:
            a[i, i + 1] = h[i + 1]
    m[1:-1] = np.linalg.solve(a, rhs)
    return m


class PathTrajectory(Trajectory):
    """Timed positions ``(t_s, x_m, y_m)`` (strictly increasing times) as a trajectory."""

    def __init__(self, times_s: Sequence[float], xs_m: Sequence[float], ys_m: Sequence[float],
                 source: str = "path"):
        t = np.asarray(times_s, float)
        problems = []
        if len(t) < 2:
            problems.append(f"{source}: needs at least 2 poses, got {len(t)}")
        elif not np.all(np.diff(t) > 0):
            i = int(np.argmax(np.diff(t) <= 0)) + 1
            problems.append(f"{source}: pose {i}'s stamp {t[i]:.9f} s is not after pose {i - 1}'s "
                            f"({t[i - 1]:.9f} s): the stamps must increase")
        if not (np.all(np.isfinite(xs_m)) and np.all(np.isfinite(ys_m))):
            problems.append(f"{source}: a pose position is not finite")
        if problems:
            raise ConfigError(problems, source="trajectory")
        self.t = [float(v) for v in t]
        self.source = source
        self._axes = []
        for v in (np.asarray(xs_m, float), np.asarray(ys_m, float)):
            self._axes.append(([float(a) for a in v], [float(a) for a in _natural_second_derivatives(t, v)]))

    def _axis(self, k: int, tt: float) -> tuple[float, float, float, float]:
        y, m = self._axes[k]
        ts = self.t
        if tt >= ts[-1] or tt <= ts[0]:
            end = -1 if tt >= ts[-1] else 0
            i = len(ts) - 2 if end else 0
            p, v, _, _ = self._segment(y, m, i, ts[end])
            return p + v * (tt - ts[end]), v, 0.0, 0.0
        i = bisect.bisect_right(ts, tt) - 1
        return self._segment(y, m, i, tt)

    def _segment(self, y, m, i, tt):
        t0, t1 = self.t[i], self.t[i + 1]
        h = t1 - t0
        a, b = t1 - tt, tt - t0
        c0, c1 = y[i] / h - m[i] * h / 6.0, y[i + 1] / h - m[i + 1] * h / 6.0
        p = m[i] * a ** 3 / (6 * h) + m[i + 1] * b ** 3 / (6 * h) + c0 * a + c1 * b
        v = -m[i] * a * a / (2 * h) + m[i + 1] * b * b / (2 * h) - c0 + c1
        acc = (m[i] * a + m[i + 1] * b) / h
        jerk = (m[i + 1] - m[i]) / h
        return p, v, acc, jerk

    def kin(self, t):
        x, xd, xdd, xddd = self._axis(0, t)
        y, yd, ydd, yddd = self._axis(1, t)
        return x, y, xd, yd, xdd, ydd, xddd, yddd

    @classmethod
    def from_message(cls, msg: Any, source: str) -> "PathTrajectory":
        stamps = [p.header.stamp.sec * NS + p.header.stamp.nanosec for p in msg.poses]
        t0 = stamps[0] if stamps else 0
        return cls([(s - t0) / NS for s in stamps], [p.pose.position.x for p in msg.poses],
                   [p.pose.position.y for p in msg.poses], source)


def receive_path(topic: str, domain_id: int, timeout_s: float = 10.0,
                 environment: dict[str, str] | None = None) -> PathTrajectory:
    """The first ``nav_msgs/Path`` on ``topic`` as a :class:`PathTrajectory`."""
    from nav_msgs.msg import Path

    from .config import QosSpec
    from .node import RosNode
    rn = RosNode("wmr_hil_path", domain_id, environment or ros_env.ros_environment(domain_id))
    got: list[Any] = []
    try:
        rn.subscription(Path, topic, got.append, QosSpec("reliable", 1, "transient_local"))
        deadline = time.monotonic() + timeout_s
        while not got:
            if time.monotonic() > deadline:
                raise LinkTimeoutError(f"ros2: no nav_msgs/Path on {topic} (domain {domain_id}) "
                                       f"within {timeout_s} s")
            rn.spin_once(0.05)
    finally:
        rn.close()
    return PathTrajectory.from_message(got[0], f"{topic} (nav_msgs/Path)")
