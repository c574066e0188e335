"""Outer loop: the look-ahead tracking law (eq. 12-15, corrected as DESIGN.md says).

The point P1 = (x + dl cos th, y + dl sin th) (eq. 12) is driven to the desired point
P1d = (x_d + dl cos th_d, y_d + dl sin th_d) with

    u1 = x1d' + k1 (x1d - x1),   u2 = y1d' + k2 (y1d - y1)                (eq. 15)
    v  = cos th u1 + sin th u2,  omega = (-sin th u1 + cos th u2) / dl   (eq. 14)

(the paper prints x1d where it means its derivative, and a wrong sign inside omega). With
an ideal inner loop, P1' = (u1, u2), so each look-ahead error decays as exp(-k t).

The law also returns the analytic time derivative of (v, omega), the y_d' that the
i-PID of eq. (18) needs; pose rates enter it through the measured wheel velocities
minus the observer's fault estimate (the best available estimate of the pose motion).
"""

from __future__ import annotations

import math

from wmr_hil.control.trajectories import RefSample

_cos, _sin = math.cos, math.sin


class LookAheadTracker:
    __slots__ = ("k1", "k2", "dl", "v_max", "w_max", "e1x", "e1y")

    def __init__(self, k1: float, k2: float, lookahead_m: float,
                 v_max_mps: float = math.inf, omega_max_radps: float = math.inf):
        self.k1, self.k2, self.dl = k1, k2, lookahead_m
        self.v_max, self.w_max = v_max_mps, omega_max_radps
        self.e1x = self.e1y = 0.0

    def update(self, x: float, y: float, th: float, ref: RefSample,
               v_pose: float, w_pose: float, c: float | None = None,
               s: float | None = None) -> tuple[float, float, float, float]:
        """Return (v_cmd, omega_cmd, v_cmd', omega_cmd'); units m/s, rad/s, m/s², rad/s².
        ``c, s``: cos and sin of ``th`` if the caller has them."""
        dl = self.dl
        k1 = self.k1
        k2 = self.k2
        if c is None:
            c, s = _cos(th), _sin(th)
        rx, ry, rth, rxd, ryd, rxdd, rydd, _, wd, wdd = ref
        cd = _cos(rth)
        sd = _sin(rth)
        # desired look-ahead point and its first two derivatives
        x1d = rx + dl * cd
        y1d = ry + dl * sd
        x1d_d = rxd - dl * sd * wd
        y1d_d = ryd + dl * cd * wd
        x1d_dd = rxdd - dl * (cd * wd * wd + sd * wdd)
        y1d_dd = rydd + dl * (cd * wdd - sd * wd * wd)
        e1x = x1d - (x + dl * c)
        e1y = y1d - (y + dl * s)
        self.e1x = e1x
        self.e1y = e1y
        u1 = x1d_d + k1 * e1x
        u2 = y1d_d + k2 * e1y
        v = c * u1 + s * u2
        w = (c * u2 - s * u1) / dl
        # derivatives (eq. 13 for P1')
        x1_d = v_pose * c - dl * s * w_pose
        y1_d = v_pose * s + dl * c * w_pose
        u1_d = x1d_dd + k1 * (x1d_d - x1_d)
        u2_d = y1d_dd + k2 * (y1d_d - y1_d)
        v_d = c * u1_d + s * u2_d + w_pose * (c * u2 - s * u1)
        w_d = (c * u2_d - s * u1_d - w_pose * (c * u1 + s * u2)) / dl
        vm = self.v_max
        if v > vm:
            v, v_d = vm, 0.0
        elif v < -vm:
            v, v_d = -vm, 0.0
        wm = self.w_max
        if w > wm:
            w, w_d = wm, 0.0
        elif w < -wm:
            w, w_d = -wm, 0.0
        return v, w, v_d, w_d
