"""The reference plant (eq. 2, 9, 10, 11) and the link seam."""

import math

import pytest

from wmr_hil.exceptions import LinkInitializationError, UnsupportedChannelError
from wmr_hil.seam.link import Link, link_class, make_link
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlant, ReferencePlantLink, substeps

ROBOT = RobotParams()


def test_constant_torque_accelerates_as_eq9():
    p = ReferencePlant(ROBOT, InitialState())
    for _ in range(1000):
        p.step(1.0, 1.0, 1e-3)
    assert p.v == pytest.approx(2.0 / (0.1 * 15) * 1.0)
    assert p.x == pytest.approx(0.5 * 2.0 / 1.5 * 1.0 ** 2)
    assert p.w == 0.0 and p.y == 0.0


def test_left_torque_yaws_positive_paper_convention():
    p = ReferencePlant(ROBOT, InitialState())
    p.step(1.0, -1.0, 0.1)
    assert p.w == pytest.approx(0.5 * 2.0 / (0.1 * 2.5) * 0.1) and p.w > 0
    m = p.measurement()
    assert m.wheel_left_radps > 0 > m.wheel_right_radps


def test_mass_change_and_velocity_loss():
    p = ReferencePlant(ROBOT, InitialState(v_mps=1.0, omega_radps=0.5))
    p.dm, p.kv, p.kw = 15.0, 0.25, 0.3
    p.step(1.0, 1.0, 0.01)
    assert p.v == pytest.approx(1.0 + 0.01 * 2.0 / (0.1 * 30))   # eq. (10) with m + Delta_m
    p2 = ReferencePlant(ROBOT, InitialState(v_mps=1.0, omega_radps=0.0))
    p2.kv = 0.25
    p2.step(0.0, 0.0, 1.0)
    assert p2.x == pytest.approx(0.75)                               # eq. (11): v_real = v - 0.25 v
    assert p2.v == 1.0                                               # the wheels do not see it


def test_rk4_substeps_converge():
    def run(step):
        p = ReferencePlant(ROBOT, InitialState(v_mps=1.0, omega_radps=0.8), rk4_step_s=step)
        p.step(0.3, -0.2, 0.5)
        return p.x, p.y, p.th
    coarse, fine, finest = run(0.1), run(0.01), run(0.001)
    assert substeps(0.5, 0.1) == 5 and substeps(1e-3, 1e-3) == 1 and substeps(1e-3, 4e-4) == 3
    err_c = math.dist(coarse, finest)
    err_f = math.dist(fine, finest)
    assert err_f < err_c / 1000  # 4th order: 10x smaller step, ~1e4 smaller error


def test_link_registry_and_channels():
    assert link_class("reference") is ReferencePlantLink
    with pytest.raises(LinkInitializationError, match="known links are: .*reference"):
        make_link("warp-drive")
    link = make_link("reference", robot=ROBOT, initial=InitialState())
    with pytest.raises(UnsupportedChannelError, match="delta_mass_kg"):
        link.set_plant_input("wind_mps", 1.0)
    link.plant_channels = frozenset()
    with pytest.raises(UnsupportedChannelError, match="it offers: none"):
        Link.set_plant_input(link, "v_loss_frac", 0.1)  # a plant without the channel
    link.shutdown()
    link.shutdown()  # idempotent


# -- friction and motor lag (configs/robot_realistic.toml) ----------------------------------

FRICTION = RobotParams(wheel_viscous_friction_nms=0.01, wheel_coulomb_friction_nm=0.2,
                       coulomb_smoothing_radps=0.05, motor_time_constant_s=0.005)


def test_paper_robot_is_frictionless_and_runs_the_original_arithmetic(monkeypatch):
    from wmr_hil.config.scenario import load_robot
    from conftest import CONFIGS
    robot = load_robot(CONFIGS / "robot.toml")
    assert robot.frictionless
    p = ReferencePlant(robot, InitialState(v_mps=1.0, omega_radps=0.3))
    # the general path is never taken on the paper's robot
    monkeypatch.setattr(ReferencePlant, "_step_friction", lambda *a: pytest.fail("friction path"))
    p.step(1.0, 0.5, 1e-3)
    assert not load_robot(CONFIGS / "robot_realistic.toml").frictionless


def test_friction_balances_a_constant_torque_at_its_terminal_speed():
    b, tc, ws = 0.1, 0.2, 0.05  # v's time constant r^2 m / (2 b) = 0.75 s
    robot = RobotParams(wheel_viscous_friction_nms=b, wheel_coulomb_friction_nm=tc,
                        coulomb_smoothing_radps=ws)
    p = ReferencePlant(robot, InitialState())
    tau = 0.5
    for _ in range(20000):  # 20 s, many time constants
        p.step(tau, tau, 1e-3)
    w_wheel = p.v / robot.wheel_radius_m
    friction = b * w_wheel + tc * w_wheel / math.sqrt(w_wheel ** 2 + ws ** 2)
    assert friction == pytest.approx(tau, rel=1e-6)
    assert w_wheel == pytest.approx((tau - tc) / b, rel=1e-3)  # smooth sign ~ 1 here
    assert p.w == 0.0


def test_coulomb_sign_is_zero_at_rest_and_the_robot_stays_there():
    p = ReferencePlant(FRICTION, InitialState())
    for _ in range(100):
        p.step(0.0, 0.0, 1e-3)
    assert (p.x, p.y, p.th, p.v, p.w) == (0.0, 0.0, 0.0, 0.0, 0.0)
    # a small push decays to rest through the smooth sign, without chattering
    p = ReferencePlant(FRICTION, InitialState(v_mps=0.05))
    vs = []
    for _ in range(2000):
        p.step(0.0, 0.0, 1e-3)
        vs.append(p.v)
    assert all(a >= b >= 0.0 for a, b in zip(vs, vs[1:]))
    assert vs[-1] < 1e-4


def test_motor_torque_follows_its_command_with_a_first_order_lag():
    T = 0.005
    robot = RobotParams(motor_time_constant_s=T)
    p = ReferencePlant(robot, InitialState())
    p.step(2.0, 2.0, T)  # one time constant (5 RK4 sub-steps)
    assert p.tau_ml == pytest.approx(2.0 * (1 - math.exp(-1.0)), rel=1e-5)
    # v = int tau_m dt * 2/(r m): 2 * (T - T (1 - e^-1)) for a step of 2 N m
    expect_v = 2 * 2.0 * (T - T * (1 - math.exp(-1.0))) / (0.1 * 15.0)
    assert p.v == pytest.approx(expect_v, rel=1e-4)  # RK4, 5 sub-steps per T
    no_lag = ReferencePlant(RobotParams(), InitialState())
    no_lag.step(2.0, 2.0, T)
    assert p.v < no_lag.v


def test_coulomb_smoothing_must_be_positive():
    with pytest.raises(ValueError, match="coulomb_smoothing_radps"):
        ReferencePlant(RobotParams(wheel_coulomb_friction_nm=0.2, coulomb_smoothing_radps=0.0),
                       InitialState())
