"""``--plant ros2``: a ros2_control robot as the plant (:class:`Ros2Link`).

Out: the wheel torques as joint efforts (``std_msgs/Float64MultiArray`` on
``/<controller>/commands``, the controller's joint order, gear ratio and direction from
the config). In: ``sensor_msgs/JointState`` (``/joint_states``) for the wheel-side
velocities, and the pose from ``nav_msgs/Odometry`` (``/odom``, a localisation node) or
from the project's state estimator on the joint velocities (``pose = "estimator"``).

Lockstep: the link owns the time. Each tick it publishes the command, then
``rosgraph_msgs/Clock`` at t + dt, and waits (bounded) for the joint states (and the
odometry) stamped t + dt: a robot on ``use_sim_time`` steps on the clock. Wall: the
robot runs on its own clock; each tick sends the command and takes the freshest joint
states, and no joint states within ``watchdog_s`` is a safe stop.

Supervision: a joint missing from a JointState, a NaN or infinite reading, a QoS that
cannot match (checked against the endpoints on the topic before the run, and the
middleware's incompatible-QoS events during it) are each a :class:`PlantError` naming the
joint, the field or the topic; the loop then stops safely and :meth:`command_zero`
publishes zero effort last. ``robot = "process"`` starts the simulated robot
(:mod:`.robot`) and stops it by PID at shutdown.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

from wmr_hil.control.kinematics import Kinematics
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import Measurement
from wmr_hil.exceptions import ConfigError, LinkInitializationError, LinkTimeoutError, PlantError
from wmr_hil.seam.link import ConfigKind, Link

from . import env as ros_env
from .config import Ros2Config, check_link_config, load
from .mapping import NS, SEQ_LABEL, command_array, ns_to_seconds, yaw_of
from .graph import GraphWait
from .node import RosNode
from .odometry import WheelOdometry

_NO_STAMP = -1


class Ros2Link(GraphWait, Link):
    name = "ros2"
    time_mode = "lockstep"
    cli_options = {"link_config": "link_config"}
    config_kinds = (ConfigKind("ros2 link config", "a ros2 link config ([ros2])",
                               all_of=frozenset({"ros2"}), rank=45),)
    check_config = staticmethod(check_link_config)
    node_cli = "wmr_hil.bridges.ros2.cli:register_cli"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 dt_s: float = 1e-3, rk4_step_s: float = 1e-3, mode: str = "lockstep",
                 link_config: str | Path | Ros2Config | None = None, domain_id: int | None = None,
                 misbehave: dict[str, Any] | None = None):
        if mode not in ("lockstep", "wall"):
            raise ConfigError([f"mode: must be 'lockstep' or 'wall', got {mode!r}"], source="ros2 link")
        if not (isinstance(dt_s, (int, float)) and dt_s > 0 and math.isfinite(dt_s)):
            raise ConfigError([f"dt_s: must be a finite number > 0, got {dt_s!r}"], source="ros2 link")
        cfg = link_config if isinstance(link_config, Ros2Config) else load(link_config)
        if domain_id is None and link_config is None:
            domain_id = ros_env.free_domain()  # no config: the simulated robot on a domain of its own
        if domain_id is not None:
            cfg = dataclasses.replace(cfg, domain_id=int(domain_id))
        self.cfg = cfg
        self._cfg_path = None if isinstance(link_config, Ros2Config) else link_config
        self.robot = robot or RobotParams()
        self.initial = initial or InitialState()
        self.time_mode = mode
        self.dt_s = float(dt_s)
        self.dt_ns = int(round(self.dt_s * NS))
        self.rk4_step_s = rk4_step_s
        self._kin = Kinematics.of(self.robot)
        self._order = cfg.joint_order
        self._left, self._right = cfg.left, cfg.right
        self._t_ns = 0
        self._js = None
        self._odom = None
        self._js_mono = 0.0
        self._last_js_stamp = _NO_STAMP
        self._theta = self.initial.theta_rad
        self._names: tuple[str, ...] | None = None
        self._idx = (0, 1)
        self._meas: Measurement | None = None
        self._odo: WheelOdometry | None = None
        self._proc: subprocess.Popen | None = None
        self._stderr = None
        self.robot_exit: int | None = None
        self.robot_stats: dict[str, Any] | None = None
        #: messages received per topic kind (what drives check turns into rates)
        self.received = {"joint_states": 0, "odometry": 0}
        self.counts = {"tx": 0, "rx": 0, "lost": 0, "stale": 0, "zero_commands": 0}
        self._lock = threading.Lock()
        self.rn: RosNode | None = None
        try:
            self._connect(misbehave)
        except BaseException:
            self._shutdown()
            raise

    # set-up --------------------------------------------------------------------------
    def _connect(self, misbehave: dict[str, Any] | None) -> None:
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray
        cfg = self.cfg
        envd = ros_env.ros_environment(cfg.domain_id, cfg.fastdds_profile,
                                       system=cfg.environment == "system")
        if cfg.robot == "process":
            self._spawn_robot(envd, misbehave)
        self.rn = rn = RosNode("wmr_hil_link", cfg.domain_id, envd)
        from std_msgs.msg import MultiArrayDimension
        n = len(cfg.joint_order)
        self._cmd_msg = Float64MultiArray()
        self._cmd_msg.layout.dim = [MultiArrayDimension(label="joints", size=n, stride=n)]
        self._pub_cmd = rn.publisher(Float64MultiArray, cfg.topic("commands"), cfg.qos["commands"])
        self._pub_clock = None
        if self.time_mode == "lockstep":
            self._clock_msg = Clock()
            self._pub_clock = rn.publisher(Clock, cfg.topic("clock"), cfg.qos["clock"])
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        rn.subscription(JointState, cfg.topic("joint_states"), self._on_js, cfg.qos["joint_states"])
        if cfg.pose == "odometry":
            rn.subscription(Odometry, cfg.topic("odometry"), self._on_odom, cfg.qos["odometry"])
        self._wait_graph()
        if self.time_mode == "wall":
            rn.spin_in_thread()

    def _spawn_robot(self, envd: dict[str, str], misbehave: dict[str, Any] | None) -> None:
        from .process import start_robot
        from .robot import robot_command
        cmd = robot_command(self._cfg_path, self.robot, self.initial, self.time_mode, self.dt_s,
                            self.rk4_step_s, misbehave)
        cmd += ["--domain-id", str(self.cfg.domain_id)]
        self._proc, self._stderr = start_robot(cmd, envd, self.cfg.connect_timeout_s)

    def _robot_gone(self) -> None:
        p = self._proc
        if p is not None and p.poll() is not None:
            from .process import stderr_tail
            raise LinkInitializationError(
                f"ros2: the simulated robot (pid {p.pid}) exited with code {p.returncode}"
                f"{stderr_tail(self._stderr)}")

    # callbacks (the executor's thread in wall mode, the caller's in lockstep) -----------
    def _on_js(self, msg: Any) -> None:
        self._js = msg
        self._js_mono = time.monotonic()
        self.received["joint_states"] += 1

    def _on_odom(self, msg: Any) -> None:
        self._odom = msg
        self.received["odometry"] += 1

    # decoding --------------------------------------------------------------------------
    def _wheels(self, js: Any) -> tuple[float, float]:
        names = tuple(js.name)
        if names != self._names:
            missing = [j.name for j in (self._left, self._right) if j.name not in names]
            if missing:
                raise PlantError(
                    f"ros2: joint {', '.join(repr(n) for n in missing)} missing from "
                    f"{self.cfg.topic('joint_states')} (it names: {', '.join(names) or 'nothing'}; "
                    f"ros2.joints in the link config)")
            self._idx = (names.index(self._left.name), names.index(self._right.name))
            self._names = names
        vel = js.velocity
        il, ir = self._idx
        if len(vel) <= max(il, ir):
            raise PlantError(f"ros2: {self.cfg.topic('joint_states')} has {len(vel)} velocities "
                             f"for {len(names)} joints")
        ql, qr = vel[il], vel[ir]
        if not (math.isfinite(ql) and math.isfinite(qr)):
            bad = [n for n, q in ((self._left.name, ql), (self._right.name, qr)) if not math.isfinite(q)]
            raise PlantError(f"ros2: joint {', '.join(map(repr, bad))} velocity is "
                             f"{ql if bad[0] == self._left.name else qr!r} in "
                             f"{self.cfg.topic('joint_states')}")
        return self._left.wheel_velocity(ql), self._right.wheel_velocity(qr)

    def _measurement(self, t_ns: int, js: Any, odom: Any, dt_s: float) -> Measurement:
        wl, wr = self._wheels(js)
        v, w = self._kin.body(wl, wr)
        if self.cfg.pose == "odometry":
            p, q = odom.pose.pose.position, odom.pose.pose.orientation
            x, y = p.x, p.y
            th = yaw_of(q.z, q.w, self._theta)
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                raise PlantError(f"ros2: non-finite pose ({x!r}, {y!r}, {th!r}) in "
                                 f"{self.cfg.topic('odometry')}")
        else:
            if self._odo is None:
                self._odo = WheelOdometry(self.robot, self.dt_s, self.initial, wl, wr)
                x, y, th = self.initial.x_m, self.initial.y_m, self.initial.theta_rad
            else:
                x, y, th = self._odo.update(wl, wr, dt_s)
        self._theta = th
        m = Measurement(ns_to_seconds(t_ns), x, y, th, v, w, wl, wr)
        self._meas = m
        self.counts["rx"] += 1
        return m

    @staticmethod
    def _stamp(msg: Any) -> int:
        s = msg.header.stamp
        return s.sec * NS + s.nanosec

    def _check_events(self) -> None:
        ev = self.rn.qos_events
        if ev:
            raise PlantError("ros2: " + "; ".join(ev))

    # lockstep ----------------------------------------------------------------------------
    def _await(self, t_ns: int) -> Measurement:
        rn = self.rn
        need_odom = self.cfg.pose == "odometry"
        deadline = None
        while True:
            js, od = self._js, self._odom
            if js is not None and self._stamp(js) == t_ns and (
                    not need_odom or (od is not None and self._stamp(od) == t_ns)):
                break
            if deadline is None:
                deadline = time.monotonic() + self.cfg.exchange_timeout_s
            elif time.monotonic() > deadline:
                self._check_events()
                what = "joint states" + (" and odometry" if need_odom else "")
                raise LinkTimeoutError(
                    f"ros2: no {what} stamped {ns_to_seconds(t_ns):.6f} s on "
                    f"{self.cfg.topic('joint_states')} within {self.cfg.exchange_timeout_s} s of "
                    f"the /clock step (ros2.exchange_timeout_s){self._gone_note()}")
            rn.spin_once(0.05)
        self._check_events()
        return self._measurement(t_ns, js, od, self.dt_s)

    def _gone_note(self) -> str:
        p = self._proc
        if p is not None and p.poll() is not None:
            return f"; the simulated robot (pid {p.pid}) exited with code {p.returncode}"
        return ""

    def _publish_clock(self, t_ns: int) -> None:
        c = self._clock_msg.clock
        c.sec, c.nanosec = divmod(t_ns, NS)
        self._pub_clock.publish(self._clock_msg)

    def start(self) -> Measurement:
        self._t_ns = 0
        self._step = 0
        if self.time_mode == "lockstep":
            # the handshake: clock 0 until the robot answers it (it answers once our
            # commands reach it), then every step's command is the one it applies
            deadline = time.monotonic() + self.cfg.connect_timeout_s
            while True:
                self._send(0.0, 0.0, 0)
                self._publish_clock(0)
                end = time.monotonic() + 0.1
                while time.monotonic() < end:
                    self.rn.spin_once(0.02)
                    js = self._js
                    if js is not None and self._stamp(js) == 0:
                        break
                js = self._js
                if js is not None and self._stamp(js) == 0:
                    break
                self._robot_gone()
                if time.monotonic() > deadline:
                    raise LinkTimeoutError(
                        f"ros2: the robot did not answer /clock at 0 s within "
                        f"{self.cfg.connect_timeout_s} s (is it on use_sim_time?){self._gone_note()}")
            self._meas = self._await(0)
            return self._meas
        deadline = time.monotonic() + self.cfg.connect_timeout_s
        while self._js is None or (self.cfg.pose == "odometry" and self._odom is None):
            if time.monotonic() > deadline:
                raise LinkTimeoutError(f"ros2: no joint states on {self.cfg.topic('joint_states')} "
                                       f"within {self.cfg.connect_timeout_s} s")
            time.sleep(0.001)
        js = self._js
        self._last_js_stamp = self._stamp(js)
        self._wall_t0 = self._last_js_stamp
        return self._measurement(0, js, self._odom, 0.0)

    def _send(self, tau_left_nm: float, tau_right_nm: float, seq: int | None = None) -> None:
        msg = self._cmd_msg
        msg.data = command_array(self._order, self._left, self._right, tau_left_nm, tau_right_nm)
        if seq is not None:  # lockstep: the step it is for (see .robot)
            msg.layout.dim[0].label = SEQ_LABEL + str(seq)
        self._pub_cmd.publish(self._cmd_msg)
        self.counts["tx"] += 1

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        if self.time_mode == "lockstep":
            self._step += 1
            self._send(tau_left_nm, tau_right_nm, self._step)
            dt_ns = self.dt_ns if dt_s == self.dt_s else int(round(dt_s * NS))
            self._t_ns += dt_ns
            self._publish_clock(self._t_ns)
            return self._await(self._t_ns)
        self._send(tau_left_nm, tau_right_nm)
        # wall: the freshest joint states, within the watchdog
        js = self._js
        age = time.monotonic() - self._js_mono
        if age > self.cfg.watchdog_s:
            raise LinkTimeoutError(
                f"ros2: no joint states on {self.cfg.topic('joint_states')} for {age:.3f} s "
                f"(watchdog {self.cfg.watchdog_s} s, ros2.watchdog_s): safe stop{self._gone_note()}")
        self._check_events()
        stamp = self._stamp(js)
        if stamp == self._last_js_stamp:
            self.counts["stale"] += 1
            return self._meas
        gap = (stamp - self._last_js_stamp) / self.dt_ns
        if gap > 1.5:
            self.counts["lost"] += int(round(gap)) - 1
        dt = (stamp - self._last_js_stamp) / NS
        self._last_js_stamp = stamp
        return self._measurement(stamp - self._wall_t0, js, self._odom, dt)

    def command_zero(self) -> None:
        if self.rn is None or self.rn._closed:
            return
        try:
            self._send(0.0, 0.0)
            self.counts["zero_commands"] += 1
        except Exception:
            pass

    def describe(self) -> dict[str, Any]:
        d = {"link": self.name, "mode": self.time_mode, "robot": self.cfg.robot,
             "domain_id": self.cfg.domain_id, "rmw": self._rmw(),
             "topics": {k: self.cfg.topic(k) for k in ("commands", "joint_states", "odometry", "clock")},
             "pose": self.cfg.pose}
        if self.cfg.robot == "process":
            d["served_plant"] = self.cfg.sim_plant
        return d

    def _rmw(self) -> str:
        try:
            from rclpy.utilities import get_rmw_implementation_identifier
            return get_rmw_implementation_identifier()
        except Exception:
            return "?"

    def stats(self) -> dict[str, Any]:
        return {"mode": self.time_mode, **self.counts}

    @classmethod
    def drives_check(cls, link_config: str | Path, **options: Any) -> tuple[dict[str, Any], list[str]]:
        """``wmr-hil drives check`` on a ros2 link config (:mod:`.check`)."""
        from .check import drives_check
        return drives_check(cls, link_config, **options)

    @property
    def robot_pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def _shutdown(self) -> None:
        rn, self.rn = self.rn, None
        if rn is not None:
            try:
                time.sleep(0.01 if self.counts["zero_commands"] else 0.0)  # let the last one leave
            finally:
                rn.close()
        if self._proc is not None:
            from .process import read_stats, stop_robot
            stop_robot(self._proc)
            self.robot_exit = self._proc.returncode
            self.robot_stats = read_stats(self._stderr)
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
