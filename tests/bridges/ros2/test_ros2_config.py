"""The ros2 link's pure parts (no rclpy): the config refuses bad input naming field, value
and what was expected, all at once; joint <-> wheel maps invert each other for every
gear ratio and direction; the yaw round trip keeps a continuous heading; QoS request /
offer rules; the environment is loopback-only by construction."""

from __future__ import annotations

import math
import random
from pathlib import Path

import pytest

from conftest import ROOT
from wmr_hil.bridges.ros2 import env as ros_env
from wmr_hil.bridges.ros2.config import QosSpec, load, parse
from wmr_hil.bridges.ros2.mapping import (Joint, command_array, ns_to_seconds, seconds_to_ns,
                                          torques_of, yaw_of, yaw_quaternion)
from wmr_hil.bridges.ros2.node import qos_mismatch
from wmr_hil.exceptions import ConfigError

SHIPPED = ROOT / "configs" / "ros2" / "ros2.toml"


def test_the_shipped_config_loads_with_the_documented_topics():
    c = load(SHIPPED)
    assert c.topic("commands") == "/wheel_effort_controller/commands"
    assert (c.topic("joint_states"), c.topic("odometry"), c.topic("clock")) == ("/joint_states", "/odom", "/clock")
    ns = parse({"ros2": {"namespace": "robot1"}})
    assert ns.topic("joint_states") == "/robot1/joint_states" and ns.topic("clock") == "/clock"


def test_every_problem_is_reported_at_once_naming_field_and_value():
    with pytest.raises(ConfigError) as ei:
        parse({"ros2": {"domain_id": 300, "pose": "gps", "watchdog_s": -1,
                        "joints": {"right": {"direction": 2, "gear_ratio": 0}},
                        "joint_order": ["left_wheel_joint"],
                        "qos": {"joint_states": {"reliability": "sometimes"}}, "colour": 1}})
    msg = str(ei.value)
    for part in ("ros2.domain_id: must be an integer in 0..232, got 300", "ros2.pose:", "'gps'",
                 "ros2.watchdog_s: must be a finite number > 0, got -1",
                 "ros2.joints.right.direction: must be 1 or -1, got 2",
                 "ros2.joints.right.gear_ratio", "ros2.joint_order", "right_wheel_joint",
                 "ros2.qos.joint_states.reliability", "'sometimes'", "ros2.colour: unknown field"):
        assert part in msg, part
    assert len(ei.value.problems) == 8


@pytest.mark.parametrize("gear,direction", [(1.0, 1), (1.0, -1), (12.5, 1), (3.7, -1)])
def test_joint_maps_invert_each_other(gear, direction):
    rng = random.Random(4)
    j = Joint("w", gear, direction)
    for _ in range(200):
        w, tau = rng.uniform(-50, 50), rng.uniform(-5, 5)
        assert math.isclose(j.wheel_velocity(j.velocity(w)), w, rel_tol=4e-16, abs_tol=1e-300)
        assert math.isclose(j.wheel_torque(j.effort(tau)), tau, rel_tol=4e-16, abs_tol=1e-300)
        assert math.copysign(1, j.velocity(w)) == direction * math.copysign(1, w)


def test_the_command_array_follows_the_controllers_joint_order():
    left, right = Joint("l", 2.0, 1), Joint("r", 2.0, -1)
    order = ("r", "x", "l")
    with pytest.raises(KeyError):
        command_array(order, left, right, 1.0, 1.0)  # a joint the link does not drive
    order = ("r", "l")
    data = command_array(order, left, right, 1.0, 3.0)
    assert data == [-1.5, 0.5]
    assert torques_of(data, order, left, right) == (1.0, 3.0)


def test_the_heading_stays_continuous_through_the_quaternion():
    prev = 0.0
    for k in range(4000):  # 4 turns and back, in steps of 0.01 rad
        th = 0.01 * k if k < 2600 else 0.01 * (5200 - k)
        _, _, z, w = yaw_quaternion(th)
        got = yaw_of(z, w, prev)
        assert abs(got - th) < 1e-12, (k, th, got)
        prev = got


def test_time_crosses_as_integer_nanoseconds():
    for k in (0, 1, 999, 40_000, 1_234_567):
        assert seconds_to_ns(k * 1e-3) == k * 1_000_000
    assert ns_to_seconds(1_000_000) == 1e-3


def test_qos_request_offer_rules():
    from types import SimpleNamespace as NS
    be = NS(reliability=NS(name="BEST_EFFORT"), durability=NS(name="VOLATILE"))
    rel = NS(reliability=NS(name="RELIABLE"), durability=NS(name="TRANSIENT_LOCAL"))
    assert qos_mismatch(QosSpec("reliable"), be, we_subscribe=True) == [
        "reliability: the link asks reliable, the publisher offers best_effort"]
    assert qos_mismatch(QosSpec("best_effort"), be, we_subscribe=True) == []
    assert qos_mismatch(QosSpec("best_effort", durability="transient_local"), be, True)[0].startswith("durability")
    assert qos_mismatch(QosSpec("best_effort"), rel, we_subscribe=False)[0].startswith("reliability")
    assert qos_mismatch(QosSpec("reliable", durability="transient_local"), rel, False) == []


def test_the_environment_is_loopback_only_by_construction(tmp_path):
    env = ros_env.ros_environment(42, base={"ROS_LOCALHOST_ONLY": "1", "ROS_STATIC_PEERS": "10.0.0.1",
                                            "RMW_IMPLEMENTATION": "rmw_zenoh_cpp"})
    assert env["ROS_DOMAIN_ID"] == "42"
    assert "ROS_LOCALHOST_ONLY" not in env and "ROS_STATIC_PEERS" not in env
    assert env["RMW_IMPLEMENTATION"] == "rmw_zenoh_cpp"  # a chosen middleware is kept
    prof = Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_text()
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in prof
    assert prof.count("<address>127.0.0.1</address>") == 4 and "239." not in prof
    assert "ulticast" not in prof.split("-->", 1)[1]  # no multicast locator anywhere
    cyc = Path(env["CYCLONEDDS_URI"].removeprefix("file://")).read_text()
    assert "<AllowMulticast>false</AllowMulticast>" in cyc and 'address="127.0.0.1"' in cyc
    system = ros_env.ros_environment(3, system=True, base={"ROS_LOCALHOST_ONLY": "1"})
    assert system == {"ROS_LOCALHOST_ONLY": "1", "ROS_DOMAIN_ID": "3"}


def test_a_free_domain_has_none_of_its_ports_bound():
    d = ros_env.free_domain(random.Random(1))
    lo = ros_env.PORT_BASE + ros_env.DOMAIN_GAIN * d
    assert 1 <= d <= ros_env.DOMAIN_MAX
    assert not any(lo <= p < lo + ros_env.DOMAIN_GAIN for p in ros_env._bound_udp_ports())
