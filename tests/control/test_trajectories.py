import math

import pytest

from wmr_hil.control.observer import wrap_pi
from wmr_hil.control.trajectories import Circle, FigureEight, Line

TRAJS = [Circle(), FigureEight(), Line(heading_rad=0.7, speed_mps=1.2)]


@pytest.mark.parametrize("traj", TRAJS, ids=lambda t: type(t).__name__)
def test_analytic_derivatives_match_finite_differences(traj):
    h = 1e-5
    for t in (0.3, 2.0, 7.7, 13.1):
        a, b, c = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
        assert b.xd_mps == pytest.approx((c.x_m - a.x_m) / (2 * h), abs=1e-6)
        assert b.yd_mps == pytest.approx((c.y_m - a.y_m) / (2 * h), abs=1e-6)
        assert b.xdd_mps2 == pytest.approx((c.xd_mps - a.xd_mps) / (2 * h), abs=1e-6)
        assert b.ydd_mps2 == pytest.approx((c.yd_mps - a.yd_mps) / (2 * h), abs=1e-6)
        assert b.omega_radps == pytest.approx(wrap_pi(c.theta_rad - a.theta_rad) / (2 * h), abs=1e-5)
        assert b.omega_dot_radps2 == pytest.approx((c.omega_radps - a.omega_radps) / (2 * h), abs=1e-5)
        assert b.v_mps == pytest.approx(math.hypot(b.xd_mps, b.yd_mps))
        # heading is the direction of motion
        assert math.cos(b.theta_rad) * b.v_mps == pytest.approx(b.xd_mps, abs=1e-12)


def test_circle_is_eq28():
    s = Circle().sample(4.0)
    assert (s.x_m, s.y_m) == pytest.approx((5 * math.cos(1.2), 5 * math.sin(1.2)))
    assert s.theta_rad == pytest.approx(1.2 + math.pi / 2)
    assert s.v_mps == pytest.approx(1.5) and s.omega_radps == pytest.approx(0.3)


def test_circle_closed_form_equals_the_general_formulas():
    from wmr_hil.control.trajectories import Trajectory
    for c in (Circle(), Circle(radius_m=2.0, rate_radps=-0.7, phase_rad=0.4, center_x_m=1.0)):
        for t in (0.0, 3.3, 17.2):
            assert tuple(c.sample(t)) == pytest.approx(tuple(Trajectory.sample(c, t)), abs=1e-12)
    with pytest.raises(ValueError, match="speed is zero"):
        Circle(rate_radps=0.0).sample(1.0)
