"""A simulated ros2_control robot serving the project's plant (its own process, a real
rclpy node): what ``--plant ros2`` talks to when no robot is there.

It subscribes the effort commands (``std_msgs/Float64MultiArray`` on
``/<controller>/commands``, the joint order of the config, as an effort
forward-command controller takes them), steps the plant and publishes
``sensor_msgs/JointState`` (``/joint_states``: names, positions, velocities, efforts) and
``nav_msgs/Odometry`` (``/odom``, frame ``odom``, child ``base_link``).

Lockstep (``use_sim_time``): it steps on ``/clock`` (``rosgraph_msgs/Clock``): a clock
message at T steps the plant from its time to T with the newest command and publishes the
states stamped T (a clock at its own time steps nothing, and is answered only once the
commands' writer is matched to this robot's reader: the link's start handshake). The
command and the clock are two topics, and DDS orders nothing between them (measured: 1
step in 1500 took the previous command): the link tags each command with the step it is
for (``layout.dim[0].label = "wmr_hil_seq=<k>"``, which an effort controller ignores), and
a clock whose command has not arrived yet waits for it. Untagged commands (another
controller) are applied as they come. Wall: it steps on its own
clock every ``dt`` (absolute deadlines), stamped with the wall time since start.

Misbehaviour for tests (``--misbehave``): ``silent_after_s=T`` stops the joint states
after T; ``drop_joint=NAME`` leaves a joint out (after ``drop_after_s``); ``nan_after_s=T`` reports NaN velocities;
``qos_joint_states="best_effort"`` publishes the joint states with that reliability.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import threading
import time
from typing import Any

from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import Measurement

from . import env as ros_env
from .config import Ros2Config, load
from .mapping import NS, SEQ_LABEL, ns_to_seconds, split_ns, torques_of, yaw_quaternion


def make_plant(kind: str, robot: RobotParams, initial: InitialState, plant_config: Any,
               rk4_step_s: float):
    if kind == "reference":
        from wmr_hil.seam.reference import ReferencePlantLink
        return ReferencePlantLink(robot, initial, rk4_step_s=rk4_step_s)
    from wmr_hil.bridges.fmu import FmuLink
    return FmuLink(robot, initial, plant_config=plant_config, rk4_step_s=rk4_step_s)


class RobotOutputs:
    """The plant's measurement as the robot's messages (filled in place, reused)."""

    def __init__(self, cfg: Ros2Config):
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        self.cfg = cfg
        self.js = JointState()
        self.js.name = list(cfg.joint_order)
        self.odom = Odometry()
        self.odom.header.frame_id = "odom"
        self.odom.child_frame_id = "base_link"
        self.q = {cfg.left.name: 0.0, cfg.right.name: 0.0}
        self.order = cfg.joint_order

    def fill(self, t_ns: int, m: Measurement, dt_s: float, efforts: dict[str, float],
             drop: str | None = None, nan: bool = False) -> None:
        cfg = self.cfg
        vel = {cfg.left.name: cfg.left.velocity(m.wheel_left_radps),
               cfg.right.name: cfg.right.velocity(m.wheel_right_radps)}
        for n in self.q:
            self.q[n] += vel[n] * dt_s
        names = [n for n in self.order if n != drop]
        js = self.js
        js.name = names
        sec, nsec = split_ns(t_ns)
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.position = [self.q.get(n, 0.0) for n in names]
        js.velocity = [math.nan if nan else vel.get(n, 0.0) for n in names]
        js.effort = [efforts.get(n, 0.0) for n in names]
        o = self.odom
        o.header.stamp.sec, o.header.stamp.nanosec = sec, nsec
        o.pose.pose.position.x, o.pose.pose.position.y = m.x_m, m.y_m
        _, _, z, w = yaw_quaternion(m.theta_rad)
        o.pose.pose.orientation.z, o.pose.pose.orientation.w = z, w
        o.twist.twist.linear.x, o.twist.twist.angular.z = m.v_mps, m.omega_radps


class SimRobot:
    def __init__(self, cfg: Ros2Config, robot: RobotParams, initial: InitialState, mode: str,
                 dt_s: float, rk4_step_s: float, misbehave: dict[str, Any]):
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        from .node import RosNode
        self.cfg, self.mode, self.dt_s = cfg, mode, dt_s
        self.mis = misbehave
        self.plant = make_plant(cfg.sim_plant, robot, initial, cfg.sim_plant_config, rk4_step_s)
        self.m = self.plant.start()
        self.t_ns = 0
        self.efforts = {cfg.left.name: 0.0, cfg.right.name: 0.0}
        self.tau = (0.0, 0.0)
        self.stats = {"commands": 0, "bad_commands": 0, "steps": 0, "clock_backwards": 0,
                      "overruns": 0, "clock_before_commands": 0, "clock_before_its_command": 0,
                      "last_command": None}
        envd = ros_env.ros_environment(cfg.domain_id, cfg.fastdds_profile,
                                       system=cfg.environment == "system")
        self.rn = RosNode("wmr_hil_sim_robot", cfg.domain_id, envd, use_sim_time=mode == "lockstep")
        self.out = RobotOutputs(cfg)
        self.sub_cmd = self.rn.subscription(Float64MultiArray, cfg.topic("commands"), self._on_cmd,
                                            cfg.qos["commands"])
        if mode == "lockstep":
            self.rn.subscription(Clock, cfg.topic("clock"), self._on_clock, cfg.qos["clock"])
        js_qos = cfg.qos["joint_states"]
        if "qos_joint_states" in misbehave:  # a robot whose QoS the link's cannot match
            js_qos = dataclasses.replace(js_qos, reliability=misbehave["qos_joint_states"])
        self.pub_js = self.rn.publisher(JointState, cfg.topic("joint_states"), js_qos)
        self.pub_odom = self.rn.publisher(Odometry, cfg.topic("odometry"), cfg.qos["odometry"])
        self.k = 0
        self.cmd_seq: int | None = None  # the step the newest command is for (the link tags it)
        self.pending_clock: int | None = None
        self._lock = threading.Lock()

    def _on_cmd(self, msg: Any) -> None:
        cfg = self.cfg
        data = msg.data
        if len(data) != len(cfg.joint_order) or not all(math.isfinite(x) for x in data):
            self.stats["bad_commands"] += 1  # a controller refuses it: keep the last command
            return
        with self._lock:
            self.tau = torques_of(data, cfg.joint_order, cfg.left, cfg.right)
            self.efforts = dict(zip(cfg.joint_order, data))
        self.stats["commands"] += 1
        self.stats["last_command"] = list(data)
        dim = msg.layout.dim
        if dim and dim[0].label.startswith(SEQ_LABEL):
            self.cmd_seq = int(dim[0].label[len(SEQ_LABEL):])
            pend = self.pending_clock
            if pend is not None and self.cmd_seq >= self.stats["steps"] + 1:
                self.pending_clock = None
                self._step_to(pend)
                self._publish()

    def _publish(self) -> None:
        t = ns_to_seconds(self.t_ns)
        mis = self.mis
        if t > mis.get("silent_after_s", math.inf):
            return
        drop = mis.get("drop_joint") if t > mis.get("drop_after_s", -1.0) else None
        self.out.fill(self.t_ns, self.m, self.dt_s, self.efforts, drop,
                      t > mis.get("nan_after_s", math.inf))
        self.pub_js.publish(self.out.js)
        if self.k % self.cfg.odometry_rate_divider == 0:
            self.pub_odom.publish(self.out.odom)
        self.k += 1

    def _step_to(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) / NS
        with self._lock:
            tl, tr = self.tau
        self.m = self.plant.exchange(tl, tr, dt)
        self.t_ns = t_ns
        self.stats["steps"] += 1

    def _on_clock(self, msg: Any) -> None:
        t_ns = msg.clock.sec * NS + msg.clock.nanosec
        if t_ns < self.t_ns:
            self.stats["clock_backwards"] += 1
            return
        if t_ns > self.t_ns:
            if self.cmd_seq is not None and self.cmd_seq < self.stats["steps"] + 1:
                # the command for this step is still on its way (two topics, no order
                # between them): step when it arrives
                self.pending_clock = t_ns
                self.stats["clock_before_its_command"] += 1
                return
            self._step_to(t_ns)
        elif self.sub_cmd.get_publisher_count() == 0:
            # not answered until the commands' writer is matched here: a command sent
            # before that would be lost, and the step after it taken with the old one
            self.stats["clock_before_commands"] += 1
            return
        self._publish()

    def run(self, stop: threading.Event) -> None:
        if self.mode == "lockstep":
            while not stop.is_set():
                self.rn.spin_once(0.1)
            return
        self.rn.spin_in_thread()
        while not stop.is_set() and self.sub_cmd.get_publisher_count() == 0:
            time.sleep(0.01)  # the robot's time starts when a controller is there
        dt_ns = int(round(self.dt_s * NS))
        t0 = time.monotonic_ns()
        k = 0
        while not stop.is_set():
            k += 1
            deadline = t0 + k * dt_ns
            now = time.monotonic_ns()
            if now < deadline:
                time.sleep((deadline - now) / NS)
            elif now - deadline > dt_ns:
                self.stats["overruns"] += 1
            self._step_to(k * dt_ns)
            self._publish()

    def close(self) -> None:
        self.rn.close()
        try:
            self.plant.shutdown()
        except Exception:
            pass


def robot_command(cfg_path: str | None, robot: RobotParams, initial: InitialState, mode: str,
                  dt_s: float, rk4_step_s: float, misbehave: dict[str, Any] | None = None) -> list[str]:
    from dataclasses import asdict
    cmd = [sys.executable, "-m", "wmr_hil.bridges.ros2", "robot",
           "--robot-json", json.dumps(asdict(robot)), "--initial-json", json.dumps(asdict(initial)),
           "--mode", mode, "--dt", repr(dt_s), "--rk4-step", repr(rk4_step_s)]
    if cfg_path is not None:
        cmd += ["--link-config", str(cfg_path)]
    if misbehave:
        cmd += ["--misbehave", json.dumps(misbehave)]
    return cmd


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-config", default=None, help="the ros2 link config (TOML with [ros2])")
    p.add_argument("--domain-id", type=int, default=None, help="overrides ros2.domain_id")
    p.add_argument("--robot-json", default=None)
    p.add_argument("--initial-json", default=None)
    p.add_argument("--mode", choices=("lockstep", "wall"), default="lockstep")
    p.add_argument("--dt", type=float, default=1e-3, help="wall mode: the step [s]")
    p.add_argument("--rk4-step", type=float, default=1e-3)
    p.add_argument("--misbehave", default=None, help="JSON: silent_after_s, drop_joint, nan_after_s")


def main(args: argparse.Namespace) -> int:
    import dataclasses
    import signal
    from wmr_hil.run.procs import die_with_parent
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    die_with_parent()
    cfg = load(args.link_config)
    if args.domain_id is not None:
        cfg = dataclasses.replace(cfg, domain_id=args.domain_id)
    robot = RobotParams(**json.loads(args.robot_json)) if args.robot_json else RobotParams()
    initial = InitialState(**json.loads(args.initial_json)) if args.initial_json else InitialState()
    sim = SimRobot(cfg, robot, initial, args.mode, args.dt, args.rk4_step,
                   json.loads(args.misbehave) if args.misbehave else {})
    print("READY", flush=True)
    try:
        sim.run(stop)
    finally:
        print(json.dumps({"stats": sim.stats}), file=sys.stderr, flush=True)
        sim.close()
    return 0
