"""The ROS 2 side as other ROS 2 software sees it, with plain rclpy nodes written here (not
the project's code): a watcher that subscribes to ``--telemetry ros2``'s topics and decodes
them, and a ros2_control robot of another make (other joint names, a mirrored right wheel
with a gear, best-effort joint states, no odometry) that the link drives by config alone."""

from __future__ import annotations

import math
import threading
import time

import pytest

rclpy = pytest.importorskip("rclpy", reason="the ros2 extra is not installed (pip install '.[ros2]')")

from conftest import ROOT  # noqa: E402
from wmr_hil.bridges.ros2 import env as ros_env  # noqa: E402
from wmr_hil.bridges.ros2.config import parse  # noqa: E402
from wmr_hil.bridges.ros2.link import Ros2Link  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.control.params import RobotParams  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402
from wmr_hil.run.telemetry import TelemetryPublisher  # noqa: E402

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


def plain_node(name, domain):
    """A plain rclpy node in a context of its own, spun on a thread (the loopback
    environment is this process's: the test runs beside the project, on one machine)."""
    ros_env.apply(ros_env.ros_environment(domain))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.02)
    th = threading.Thread(target=spin, daemon=True)
    th.start()

    def close():
        stop.set()
        th.join(2)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return node, close


def until(cond, timeout_s=20.0, what="condition"):
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.01)


def test_a_plain_rclpy_node_receives_and_decodes_the_telemetry():
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry, Path
    from std_msgs.msg import Float64MultiArray
    domain = ros_env.free_domain()
    watcher, close = plain_node("watcher", domain)
    got = {k: [] for k in ("true", "est", "path", "tau", "diag")}
    ns = "/wmr_hil/wmr1"
    for k, typ, topic in (("true", Odometry, f"{ns}/odom/true"), ("est", Odometry, f"{ns}/odom/estimated"),
                          ("path", Path, f"{ns}/reference"), ("tau", Float64MultiArray, f"{ns}/wheel_torques"),
                          ("diag", DiagnosticArray, "/diagnostics")):
        watcher.create_subscription(typ, topic, lambda m, k=k: got[k].append(m), 100)
    import os
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    tel = TelemetryPublisher(robot_id="wmr1", every_n_ticks=50, transport="ros2")
    try:
        until(lambda: all(p.get_subscription_count() for p in (
            tel._pub._p_true, tel._pub._p_est, tel._pub._p_path, tel._pub._p_tau, tel._pub._p_diag)),
            what="the watcher's subscriptions matched")
        sc = load_scenario(ROOT / "configs" / "scenarios" / "case2.toml")
        res = run_scenario(sc, "ftc", "reference", duration_s=8.5, telemetry=tel)
        n = res.ticks // 50
        until(lambda: len(got["true"]) >= n and len(got["diag"]) >= n + 1, what="every message")
    finally:
        tel.close()
        close()
        os.environ.pop("ROS_DOMAIN_ID", None)
    print(tel._pub.tf_note, {k: len(v) for k, v in got.items()})
    assert res.completed and len(got["est"]) == len(got["true"]) == len(got["tau"]) == n
    last = got["true"][-1]
    assert last.header.frame_id == "odom" and last.child_frame_id == "wmr1/base_link_true"
    assert got["est"][-1].child_frame_id == "wmr1/base_link_estimated"
    th = 2 * math.atan2(last.pose.pose.orientation.z, last.pose.pose.orientation.w)
    assert math.isfinite(th) and abs(last.header.stamp.sec + last.header.stamp.nanosec * 1e-9 - (n - 1) * 50 * sc.dt_s) < 1e-9
    # the path is the reference: its poses minus the true ones are the tracking errors, small here
    ref = got["path"][-1].poses[-1].pose.position
    assert len(got["path"][-1].poses) == n
    assert math.hypot(ref.x - last.pose.pose.position.x, ref.y - last.pose.pose.position.y) < 0.5
    obs = [s for a in got["diag"] for s in a.status if s.name == "wmr_hil/wmr1/fault_observer"]
    vals = [{kv.key: kv.value for kv in s.values} for s in obs]
    warn = [float(v["t_s"]) for s, v in zip(obs, vals) if s.level == b"\x01"]
    print("first WARN at", warn[:1], "of", len(obs))
    assert warn and warn[0] >= 8.0  # the faults start at 8 s: detected after, never before
    end = [s for a in got["diag"] for s in a.status if s.name == "wmr_hil/wmr1/run"]
    assert end and end[-1].message == "run ended: completed"
    assert all(len(m.data) == 2 and all(map(math.isfinite, m.data)) for m in got["tau"])


class OtherMakeRobot:
    """A ros2_control-like robot of another make, a plain rclpy node: joints ``wheel_r``
    then ``wheel_l`` in its controller, the right motor mirrored behind a 4:1 gear, the left
    direct; on /clock it integrates each joint as a rotor (J qdd = effort) and publishes
    best-effort joint states stamped with the clock."""

    J = 0.01  # kg m^2 at the joint

    def __init__(self, domain):
        from rosgraph_msgs.msg import Clock
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        self.node, self.close = plain_node("other_make_robot", domain)
        self.qd = {"wheel_r": 0.0, "wheel_l": 0.0}
        self.effort = {"wheel_r": 0.0, "wheel_l": 0.0}
        self.t_ns = 0
        self.received = []
        be = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pub = self.node.create_publisher(JointState, "/other/joint_states", be)
        self.node.create_subscription(Float64MultiArray, "/other/diff_effort/commands", self.on_cmd, 10)
        self.node.create_subscription(Clock, "/clock", self.on_clock, 10)
        self.JointState = JointState

    def on_cmd(self, msg):
        self.effort = dict(zip(("wheel_r", "wheel_l"), msg.data))
        self.received.append(list(msg.data))

    def on_clock(self, msg):
        t = msg.clock.sec * 10**9 + msg.clock.nanosec
        dt = (t - self.t_ns) * 1e-9
        if dt > 0:
            for j in self.qd:
                self.qd[j] += self.effort[j] / self.J * dt
        self.t_ns = t
        js = self.JointState(name=["wheel_l", "wheel_r"], velocity=[self.qd["wheel_l"], self.qd["wheel_r"]],
                             position=[0.0, 0.0], effort=[self.effort["wheel_l"], self.effort["wheel_r"]])
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(t, 10**9)
        self.pub.publish(js)


def test_a_robot_of_another_make_is_driven_by_config_alone():
    domain = ros_env.free_domain()
    robot = OtherMakeRobot(domain)
    cfg = parse({"ros2": {
        "domain_id": domain, "namespace": "other", "robot": "external", "controller": "diff_effort",
        "joint_order": ["wheel_r", "wheel_l"], "pose": "estimator",
        "joints": {"left": {"name": "wheel_l"}, "right": {"name": "wheel_r", "gear_ratio": 4.0, "direction": -1}},
        "qos": {"joint_states": {"reliability": "best_effort", "depth": 5}}}})
    params = RobotParams()
    dt = 1e-3
    try:
        link = Ros2Link(robot=params, dt_s=dt, link_config=cfg)
        try:
            m0 = link.start()
            for _ in range(200):
                m = link.exchange(0.2, 0.4, dt)
        finally:
            link.shutdown()
        time.sleep(0.2)
    finally:
        robot.close()
    # what reached the robot: its own order, the right wheel's effort mirrored and geared down
    assert robot.received[-2] == [-0.4 / 4.0, 0.2] and robot.received[-1] == [0.0, 0.0]
    # what the link made of its joint states: the paper's wheels, in rad/s at the wheel
    t = 200 * dt
    qd_r = -0.1 / OtherMakeRobot.J * t  # the right joint spins backwards, 4x the wheel
    assert m.t_s == t and m0.t_s == 0.0
    assert math.isclose(m.wheel_left_radps, 0.2 / OtherMakeRobot.J * t, rel_tol=1e-9)
    assert math.isclose(m.wheel_right_radps, -qd_r / 4.0, rel_tol=1e-9)
    assert m.wheel_right_radps > 0 and m.wheel_left_radps > m.wheel_right_radps
    # and the pose by the project's estimator from those wheels: turning to positive yaw
    # (a left wheel faster is positive yaw in the paper's convention)
    assert m.theta_rad > 0 and m.x_m > 0


def test_a_planners_path_is_the_reference_the_controller_tracks():
    """A plain rclpy node latches a nav_msgs/Path: case 2's circle sampled every 0.25 s with
    its stamps; the project receives it and the ftc controller tracks it on the reference
    plant as it tracks the built-in circle (the spline is within 1e-4 m of the circle over
    the scored window, so the metrics agree to a few per cent)."""
    import copy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from wmr_hil.bridges.ros2.path import receive_path
    domain = ros_env.free_domain()
    sc = load_scenario(ROOT / "configs" / "scenarios" / "case2.toml")
    horizon = 12.0
    planner, close = plain_node("planner", domain)
    try:
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pub = planner.create_publisher(Path, "/plan", latched)
        msg = Path()
        msg.header.frame_id = "odom"
        t0_ns = 1_700_000_000 * 10**9  # a planner's stamps are wall-clock times
        for k in range(int((horizon + 2.0) / 0.25) + 1):
            x, y = sc.trajectory.kin(0.25 * k)[:2]
            ps = PoseStamped()
            ps.header.stamp.sec, ps.header.stamp.nanosec = divmod(t0_ns + k * 250_000_000, 10**9)
            ps.pose.position.x, ps.pose.position.y = x, y
            msg.poses.append(ps)
        pub.publish(msg)
        traj = receive_path("/plan", domain, timeout_s=20.0)
    finally:
        close()
    dev = max(math.hypot(traj.kin(t)[0] - sc.trajectory.kin(t)[0], traj.kin(t)[1] - sc.trajectory.kin(t)[1])
              for t in (sc.eval_start_s + 0.01 * k for k in range(int((horizon - sc.eval_start_s) / 0.01))))
    planned = copy.copy(sc)
    planned.trajectory = traj
    ref = run_scenario(sc, "ftc", "reference", duration_s=horizon)
    got = run_scenario(planned, "ftc", "reference", duration_s=horizon)
    print(f"spline vs circle {dev:.2e} m; rmse_position {got.metrics['rmse_position_m']:.6f} "
          f"(built-in circle {ref.metrics['rmse_position_m']:.6f})")
    assert dev < 1e-4
    assert got.completed and got.ticks == ref.ticks
    for k in ("rmse_position_m", "rmse_position_after_fault_m", "max_position_error_m"):
        assert abs(got.metrics[k] - ref.metrics[k]) <= 0.05 * ref.metrics[k], k
