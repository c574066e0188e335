"""Reference trajectories with analytic derivatives.

Each trajectory gives, at time ``t``, position, velocity, acceleration and jerk of the
reference point; heading and its first two derivatives follow analytically from them
(theta_d = atan2(yd', xd'), needed by the look-ahead law and its derivative, eq. 15).
The paper's circle (eq. 28) is :class:`Circle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple


class RefSample(NamedTuple):
    x_m: float
    y_m: float
    theta_rad: float
    xd_mps: float
    yd_mps: float
    xdd_mps2: float
    ydd_mps2: float
    v_mps: float
    omega_radps: float
    omega_dot_radps2: float


_new = tuple.__new__  # a RefSample from a tuple, without its Python-level __new__


class Trajectory:
    """Base: subclasses give ``kin(t) -> (x, y, x', y', x'', y'', x''', y''')``."""

    def kin(self, t: float) -> tuple[float, float, float, float, float, float, float, float]:
        raise NotImplementedError

    def heading(self, t: float, xd: float, yd: float) -> float:
        """Heading of the velocity. Wrapped to (-pi, pi] here; every consumer takes
        sin/cos of it or wraps its differences, so the branch does not matter."""
        return math.atan2(yd, xd)

    def sampler(self) -> Callable[[float], RefSample]:
        """``sample`` as one callable for the tick's path (a subclass may resolve its
        constants once); the same values to the bit."""
        return self.sample

    def sample(self, t: float) -> RefSample:
        x, y, xd, yd, xdd, ydd, xddd, yddd = self.kin(t)
        v2 = xd * xd + yd * yd
        v = math.sqrt(v2)
        if v2 < 1e-12:
            raise ValueError(f"trajectory: reference speed is zero at t = {t} s; heading undefined")
        num = xd * ydd - yd * xdd
        w = num / v2
        # d/dt (num / v2)
        num_d = xd * yddd - yd * xddd
        v2_d = 2.0 * (xd * xdd + yd * ydd)
        wd = (num_d * v2 - num * v2_d) / (v2 * v2)
        return RefSample(x, y, self.heading(t, xd, yd), xd, yd, xdd, ydd, v, w, wd)


@dataclass(frozen=True)
class Circle(Trajectory):
    """Eq. (28): x = c_x + a cos(w t + p), y = c_y + a sin(w t + p), theta = w t + p + pi/2."""

    radius_m: float = 5.0
    rate_radps: float = 0.3
    phase_rad: float = 0.0
    center_x_m: float = 0.0
    center_y_m: float = 0.0

    def kin(self, t):
        a, w = self.radius_m, self.rate_radps
        ph = w * t + self.phase_rad
        c, s = math.cos(ph), math.sin(ph)
        return (self.center_x_m + a * c, self.center_y_m + a * s,
                -a * w * s, a * w * c,
                -a * w * w * c, -a * w * w * s,
                a * w ** 3 * s, -a * w ** 3 * c)

    def heading(self, t, xd, yd):
        # continuous heading, exactly eq. (28) for phase 0 and w > 0
        sign = 1.0 if self.rate_radps > 0 else -1.0
        return self.rate_radps * t + self.phase_rad + sign * 0.5 * math.pi

    def sample(self, t: float) -> RefSample:
        """Closed form of :meth:`Trajectory.sample` for the circle (the tick's path):
        speed |a w|, turn rate w, constant."""
        a, w = self.radius_m, self.rate_radps
        ph = w * t + self.phase_rad
        c, s = math.cos(ph), math.sin(ph)
        aw = a * w
        if aw == 0.0:
            raise ValueError(f"trajectory: reference speed is zero at t = {t} s; heading undefined")
        sign = 1.0 if w > 0 else -1.0
        return RefSample(self.center_x_m + a * c, self.center_y_m + a * s,
                         ph + sign * 0.5 * math.pi, -aw * s, aw * c, -aw * w * c, -aw * w * s,
                         abs(aw), w, 0.0)

    def sampler(self) -> Callable[[float], RefSample]:
        """:meth:`sample` with the circle's constants resolved once (the same products,
        in the same association, so the same floats)."""
        a, w = self.radius_m, self.rate_radps
        aw = a * w
        if aw == 0.0:
            return self.sample  # raises at the first tick, as sample does
        ph0, cx, cy = self.phase_rad, self.center_x_m, self.center_y_m
        half = (1.0 if w > 0 else -1.0) * 0.5 * math.pi
        naw = -aw
        naww = naw * w
        ab = abs(aw)
        cos, sin, new = math.cos, math.sin, _new

        def sample(t: float) -> RefSample:
            ph = w * t + ph0
            c = cos(ph)
            s = sin(ph)
            return new(RefSample, (cx + a * c, cy + a * s, ph + half, naw * s, aw * c,
                                   naww * c, naww * s, ab, w, 0.0))
        return sample


@dataclass(frozen=True)
class FigureEight(Trajectory):
    """Lemniscate of Gerono: x = a sin(w t), y = a sin(w t) cos(w t) = (a/2) sin(2 w t)."""

    size_m: float = 4.0
    rate_radps: float = 0.2

    def kin(self, t):
        a, w = self.size_m, self.rate_radps
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2 * w * t), math.cos(2 * w * t)
        b = 0.5 * a
        return (a * s1, b * s2,
                a * w * c1, 2 * b * w * c2,
                -a * w * w * s1, -4 * b * w * w * s2,
                -a * w ** 3 * c1, -8 * b * w ** 3 * c2)



@dataclass(frozen=True)
class Line(Trajectory):
    """Straight line from (x0, y0) at constant speed along heading ``heading_rad``."""

    x0_m: float = 0.0
    y0_m: float = 0.0
    heading_rad: float = 0.0
    speed_mps: float = 1.0

    def kin(self, t):
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        u = self.speed_mps
        return (self.x0_m + u * c * t, self.y0_m + u * s * t, u * c, u * s, 0.0, 0.0, 0.0, 0.0)

    def heading(self, t, xd, yd):
        return self.heading_rad


def make_trajectory(kind: str, **params: float) -> Trajectory:
    kinds = {"circle": Circle, "figure_eight": FigureEight, "line": Line}
    cls = kinds.get(kind)
    if cls is None:
        raise ValueError(f"trajectory.kind: unknown '{kind}'; expected one of {', '.join(kinds)}")
    return cls(**params)
