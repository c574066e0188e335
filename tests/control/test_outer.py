"""The look-ahead law on an ideal inner loop: P1's error decays at rates k1, k2."""

import math

import pytest

from wmr_hil.control.outer import LookAheadTracker
from wmr_hil.control.trajectories import Circle, FigureEight


@pytest.mark.parametrize("traj", [Circle(), FigureEight()], ids=["circle", "figure8"])
@pytest.mark.parametrize("k1,k2", [(5.0, 5.0), (2.0, 7.0)])
def test_lookahead_error_decays_at_k1_k2(traj, k1, k2):
    law = LookAheadTracker(k1, k2, lookahead_m=0.3)
    x, y, th = 0.4, -0.3, 0.2
    h = 1e-4

    def rhs(t, x, y, th):
        v, w, _, _ = law.update(x, y, th, traj.sample(t), 0.0, 0.0)
        return v * math.cos(th), v * math.sin(th), w

    law.update(x, y, th, traj.sample(0.0), 0, 0)
    e0x, e0y = law.e1x, law.e1y
    t = 0.0
    T = 0.6
    while t < T - 1e-12:  # RK4 of the unicycle driven by the law
        a = rhs(t, x, y, th)
        b = rhs(t + h / 2, x + h / 2 * a[0], y + h / 2 * a[1], th + h / 2 * a[2])
        c = rhs(t + h / 2, x + h / 2 * b[0], y + h / 2 * b[1], th + h / 2 * b[2])
        d = rhs(t + h, x + h * c[0], y + h * c[1], th + h * c[2])
        x += h / 6 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
        y += h / 6 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
        th += h / 6 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
        t += h
    law.update(x, y, th, traj.sample(t), 0, 0)
    assert law.e1x == pytest.approx(e0x * math.exp(-k1 * t), rel=1e-6, abs=1e-9)
    assert law.e1y == pytest.approx(e0y * math.exp(-k2 * t), rel=1e-6, abs=1e-9)


def test_command_derivative_is_analytic():
    """The returned (v', omega') equal the time derivative of (v, omega) along the motion."""
    law = LookAheadTracker(5, 5, 0.2)
    traj = Circle()
    x, y, th, v_p, w_p = 1.0, 0.5, 0.3, 1.1, 0.4
    t, h = 2.0, 1e-6
    v0, w0, vd, wd = law.update(x, y, th, traj.sample(t), v_p, w_p)
    x1, y1, th1 = x + h * v_p * math.cos(th), y + h * v_p * math.sin(th), th + h * w_p
    v1, w1, _, _ = law.update(x1, y1, th1, traj.sample(t + h), v_p, w_p)
    assert vd == pytest.approx((v1 - v0) / h, rel=1e-4)
    assert wd == pytest.approx((w1 - w0) / h, rel=1e-4)
