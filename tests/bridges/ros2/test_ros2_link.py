"""``--plant ros2`` against the simulated ros2_control robot (its own process, a real rclpy
node), over the shipped loopback-only Fast DDS profile, each test on a free ROS domain.

- case 2 at the interface in lockstep through /clock equals the FMU link: bit for bit
  against the FMU link seen through the same float64 conversions (joint velocities,
  the yaw quaternion, integer-nanosecond stamps), so the tolerance is zero; against the
  bare FMU link the difference is those conversions' rounding alone (printed);
- every socket the ROS 2 processes open is on 127.0.0.1 and no multicast group is joined
  (and the check is not vacuous: the environment it refuses is shown to fail it);
- misbehaving robots: joint states that stop (the watchdog, wall clock), a joint missing,
  NaN in a velocity, a QoS that cannot match: each a message naming it, zero effort last.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy", reason="the ros2 extra is not installed (pip install '.[ros2]')")

from conftest import ROOT  # noqa: E402
from ros2_sockets import inet_sockets, multicast_groups, socket_inodes  # noqa: E402
from wmr_hil.bridges.fmu import FmuLink  # noqa: E402
from wmr_hil.bridges.ros2 import env as ros_env  # noqa: E402
from wmr_hil.bridges.ros2.config import load  # noqa: E402
from wmr_hil.bridges.ros2.link import Ros2Link  # noqa: E402
from wmr_hil.bridges.ros2.mapping import NS, ns_to_seconds, yaw_of, yaw_quaternion  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.control.kinematics import Kinematics  # noqa: E402
from wmr_hil.control.signals import Measurement  # noqa: E402
from wmr_hil.exceptions import LinkInitializationError, LinkTimeoutError, PlantError  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402
from wmr_hil.seam.link import Link  # noqa: E402

pytestmark = [pytest.mark.ros2, pytest.mark.slow]
CFG = ROOT / "configs" / "ros2" / "ros2.toml"
ALL_HOSTS = {"224.0.0.1", "ff02::1", "ff01::1"}


@pytest.fixture
def domain():
    return ros_env.free_domain()


def short_case2(tmp_path, duration_s=1.0, onset_s=0.5):
    """case2_interface with its faults from ``onset_s`` and scored from 0.2 s, run for
    ``duration_s`` (a tick over ROS 2 costs milliseconds here: docs/ros2.md)."""
    text = (ROOT / "configs" / "scenarios" / "case2_interface.toml").read_text()
    text = text.replace("duration_s = 40.0", f"duration_s = {duration_s}")
    text = text.replace("start_s = 8.0", f"start_s = {onset_s}").replace("start_s = 5.0", "start_s = 0.2")
    p = tmp_path / "case2_short.toml"
    p.write_text(text)
    return load_scenario(p)


class ConvertedFmu(Link):
    """The FMU link seen through exactly the conversions the ROS 2 path makes (no plant
    inputs, as the robot has none): what the ros2 run must equal bit for bit."""

    name = "fmu"

    def __init__(self, robot=None, initial=None, dt_s=None, rk4_step_s=1e-3, mode="lockstep"):
        self.cfg = load(CFG)
        self.fmu = FmuLink(robot, initial, rk4_step_s=rk4_step_s)
        self.kin = Kinematics.of(self.fmu.robot if hasattr(self.fmu, "robot") else robot)
        self.theta = initial.theta_rad
        self.t_ns = 0
        self.dt_ns = round(dt_s * NS)

    def _conv(self, m: Measurement) -> Measurement:
        c = self.cfg
        wl = c.left.wheel_velocity(c.left.velocity(m.wheel_left_radps))
        wr = c.right.wheel_velocity(c.right.velocity(m.wheel_right_radps))
        v, w = self.kin.body(wl, wr)
        _, _, z, qw = yaw_quaternion(m.theta_rad)
        self.theta = yaw_of(z, qw, self.theta)
        return Measurement(ns_to_seconds(self.t_ns), m.x_m, m.y_m, self.theta, v, w, wl, wr)

    def start(self):
        return self._conv(self.fmu.start())

    def exchange(self, tl, tr, dt_s):
        c = self.cfg
        tl = c.left.wheel_torque(c.left.effort(tl))
        tr = c.right.wheel_torque(c.right.effort(tr))
        self.t_ns += self.dt_ns
        return self._conv(self.fmu.exchange(tl, tr, (self.dt_ns) / NS))

    def _shutdown(self):
        self.fmu.shutdown()


@pytest.mark.fmu
def test_case2_at_the_interface_in_lockstep_equals_the_fmu_link(tmp_path, domain):
    sc = short_case2(tmp_path)
    t0 = time.perf_counter()
    ros = run_scenario(sc, "ftc", "ros2", {"link_config": CFG, "domain_id": domain})
    wall = time.perf_counter() - t0
    conv = run_scenario(sc, "ftc", "fmu", link_factory=lambda name, **kw: ConvertedFmu(**kw))
    bare = run_scenario(sc, "ftc", "fmu", link_factory=lambda name, **kw: _NoInputs(FmuLink(**{
        k: v for k, v in kw.items() if k in ("robot", "initial", "rk4_step_s", "dt_s", "mode")})))
    print(f"ros2 lockstep: {ros.ticks} ticks in {wall:.1f} s ({wall / ros.ticks * 1e3:.2f} ms a tick)")
    assert ros.completed and ros.ticks == conv.ticks == bare.ticks
    assert ros.realisation == conv.realisation
    for k, v in conv.metrics.items():
        assert ros.metrics[k] == v or (v != v and ros.metrics[k] != ros.metrics[k]), k  # bit for bit
    for k, v in bare.metrics.items():
        if isinstance(v, float) and v == v:
            d = abs(ros.metrics[k] - v)
            print(f"  {k}: ros2 {ros.metrics[k]:.12g} bare FMU {v:.12g} |diff| {d:.2e}")
            assert d <= 1e-9 * max(abs(v), 1e-3), k  # the conversions' rounding (seen: 2e-12)
    assert ros.observer == conv.observer


class _NoInputs(Link):
    """The bare FMU link offering no plant inputs (the mass emulated, as on the robot)."""

    name = "fmu"

    def __init__(self, inner):
        self.inner = inner

    def start(self):
        return self.inner.start()

    def exchange(self, tl, tr, dt_s):
        return self.inner.exchange(tl, tr, dt_s)

    def _shutdown(self):
        self.inner.shutdown()


def test_every_socket_is_on_loopback_and_no_multicast_group_is_joined(domain):
    before_groups = multicast_groups()
    before = socket_inodes(os.getpid())
    link = Ros2Link(dt_s=1e-3, link_config=CFG, domain_id=domain)
    try:
        link.start()
        for _ in range(50):
            link.exchange(0.1, 0.1, 1e-3)
        mine = inet_sockets(os.getpid(), socket_inodes(os.getpid()) - before)
        robot = inet_sockets(link.robot_pid)
        groups = multicast_groups()
    finally:
        link.shutdown()
    print("link:", mine, "\nrobot:", robot, "\ngroups:", sorted(groups))
    assert mine and robot, "the check must see the DDS sockets it checks"
    for proto, addr, port in mine + robot:
        assert addr == "127.0.0.1", (proto, addr, port)
    assert groups - before_groups == set()
    assert {g for _, g in groups} <= ALL_HOSTS | {g for _, g in before_groups}
    assert not any(g.startswith("239.") for _, g in groups)  # DDS's default 239.255.0.1


PROBE = r"""
import os, sys, json, time
import rclpy
rclpy.init(domain_id=int(sys.argv[1]))
n = rclpy.create_node("probe")
time.sleep(0.3)
print(os.getpid(), flush=True)
sys.stdin.readline()
"""


def test_the_loopback_check_is_not_vacuous(domain):
    """ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST beside the shipped profile: rmw_fastrtps
    opens sockets off loopback (measured; why the environment sets SUBNET instead)."""
    env = ros_env.ros_environment(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    p = subprocess.Popen([sys.executable, "-c", PROBE, str(domain)], env=env, text=True,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        pid = int(p.stdout.readline())
        socks = inet_sockets(pid)
    finally:
        p.communicate("\n", timeout=20)
    print(socks)
    assert socks and any(a != "127.0.0.1" for _, a, _ in socks)


def _robot_cfg(tmp_path, **ros2):
    text = CFG.read_text()
    for k, v in ros2.items():
        text = re.sub(rf"^{k} = .*$", f"{k} = {v}", text, count=1, flags=re.M)
    p = tmp_path / "ros2.toml"
    p.write_text(text)
    return p


def test_joint_states_that_stop_are_a_safe_stop_within_two_periods(tmp_path, domain):
    dt = 0.01
    cfg = _robot_cfg(tmp_path, watchdog_s=2 * dt)
    link = Ros2Link(dt_s=dt, mode="wall", link_config=cfg, domain_id=domain,
                    misbehave={"silent_after_s": 1.0})
    try:
        link.start()
        ages = []
        with pytest.raises(LinkTimeoutError) as ei:
            for _ in range(int(5.0 / dt)):
                ages.append(time.monotonic() - link._js_mono)
                link.exchange(0.2, 0.2, dt)
                time.sleep(dt)
        late = time.monotonic() - link._js_mono
    finally:
        link.shutdown()
    msg = str(ei.value)
    print(msg, f"(the joint states stopped {late:.3f} s before; last good tick's age {ages[-2]:.3f} s)")
    assert "no joint states on /joint_states" in msg and "watchdog 0.02 s" in msg and "safe stop" in msg
    assert all(a <= 2 * dt for a in ages[:-1])  # every tick before the stop was within the watchdog
    assert link.robot_stats["last_command"] == [0.0, 0.0]


@pytest.mark.fmu
@pytest.mark.parametrize("misbehave,expect", [
    ({"drop_joint": "right_wheel_joint", "drop_after_s": 0.2},
     "joint 'right_wheel_joint' missing from /joint_states (it names: left_wheel_joint"),
    ({"nan_after_s": 0.2}, "velocity is nan in /joint_states"),
])
def test_a_misbehaving_robot_is_a_clear_stop_with_zero_effort_last(tmp_path, domain, misbehave, expect):
    sc = short_case2(tmp_path, duration_s=1.0)
    links = []

    def factory(name, **kw):
        links.append(Ros2Link(**kw))
        return links[-1]
    with pytest.raises(PlantError) as ei:
        run_scenario(sc, "ftc", "ros2", {"link_config": CFG, "domain_id": domain,
                                         "misbehave": misbehave}, link_factory=factory)
    res = ei.value.result
    print(res.stop_reason, res.ticks)
    assert expect in str(ei.value) and not res.completed and expect in res.stop_reason
    assert res.ticks == round(0.2 / sc.dt_s)  # stopped at the first bad joint state
    assert links[0].robot_stats["last_command"] == [0.0, 0.0]


def test_a_qos_that_cannot_match_is_refused_naming_topic_and_policy(domain):
    with pytest.raises(LinkInitializationError) as ei:
        Ros2Link(dt_s=1e-3, link_config=CFG, domain_id=domain,
                 misbehave={"qos_joint_states": "best_effort"})
    msg = str(ei.value)
    print(msg)
    assert "QoS that cannot match" in msg
    assert ("/joint_states: reliability: the link asks reliable, the publisher offers best_effort"
            in msg) and "ros2.qos.joint_states" in msg


def test_drives_check_lists_the_joints_rates_and_topics(tmp_path, domain):
    from conftest import run_cli
    cfg = _robot_cfg(tmp_path, domain_id=domain)
    code, out, err = run_cli("drives", "check", "--link-config", str(cfg), "--json", str(tmp_path / "r.json"))
    print(out, err)
    assert code == 0, err
    assert f"ros2 robot on domain {domain} (rmw_fastrtps_cpp)" in out
    assert "joint left_wheel_joint (left wheel)" in out and "joint right_wheel_joint (right wheel)" in out
    assert re.search(r"/joint_states: \d+(\.\d)? Hz", out) and re.search(r"/odom: \d+(\.\d)? Hz", out)
    assert "/wheel_effort_controller/commands [std_msgs/msg/Float64MultiArray]" in out
    assert "zero effort commanded, stopped" in out
