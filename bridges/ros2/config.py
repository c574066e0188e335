"""The ros2 link config (``--link-config ros2.toml``, a file with a ``[ros2]`` table).

Every problem is reported at once (:class:`~wmr_hil.exceptions.ConfigError`, each naming
the field, the value and what was expected). The shape, with the defaults
(``configs/ros2/ros2.toml`` is the shipped example)::

    [ros2]
    domain_id = 0                 # ROS_DOMAIN_ID (0..232)
    namespace = ""                # prefix of every topic ("/robot1")
    environment = "loopback"      # "loopback": the shipped DDS profiles; "system": as sourced
    fastdds_profile = ""          # a Fast DDS XML instead of configs/ros2/fastdds_loopback.xml
    robot = "process"             # "process": start the simulated robot; "external": a real one
    controller = "wheel_effort_controller"   # commands go to /<controller>/commands
    joint_order = ["left_wheel_joint", "right_wheel_joint"]  # the controller's joints
    pose = "odometry"             # "odometry": nav_msgs/Odometry; "estimator": from the wheels
    watchdog_s = 0.05             # wall: no joint states this long is a safe stop
    exchange_timeout_s = 2.0      # lockstep: the wait for the answer to one /clock step
    connect_timeout_s = 30.0      # discovery, QoS matching and the first joint states

    [ros2.topics]
    joint_states = "/joint_states"
    odometry = "/odom"
    clock = "/clock"

    [ros2.joints.left]            # and [ros2.joints.right]
    name = "left_wheel_joint"
    gear_ratio = 1.0
    direction = 1                 # -1: a mirrored motor

    [ros2.qos.joint_states]       # and .odometry, .commands, .clock
    reliability = "reliable"      # or "best_effort"
    depth = 10
    durability = "volatile"       # or "transient_local"

    [ros2.sim]                    # the simulated robot (robot = "process")
    plant = "fmu"                 # or "reference"
    plant_config = ""             # a plant mapping for the FMU
    odometry_rate_divider = 1
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError

from .mapping import Joint

TOPIC_KINDS = ("commands", "joint_states", "odometry", "clock")
RELIABILITY = ("reliable", "best_effort")
DURABILITY = ("volatile", "transient_local")


@dataclass(frozen=True)
class QosSpec:
    reliability: str = "reliable"
    depth: int = 10
    durability: str = "volatile"


@dataclass(frozen=True)
class Ros2Config:
    domain_id: int = 0
    namespace: str = ""
    environment: str = "loopback"
    fastdds_profile: str | None = None
    robot: str = "process"
    controller: str = "wheel_effort_controller"
    joint_order: tuple[str, ...] = ("left_wheel_joint", "right_wheel_joint")
    left: Joint = Joint("left_wheel_joint")
    right: Joint = Joint("right_wheel_joint")
    pose: str = "odometry"
    watchdog_s: float = 0.05
    exchange_timeout_s: float = 2.0
    connect_timeout_s: float = 30.0
    topics: dict[str, str] = field(default_factory=lambda: {
        "joint_states": "/joint_states", "odometry": "/odom", "clock": "/clock"})
    qos: dict[str, QosSpec] = field(default_factory=lambda: {k: QosSpec() for k in TOPIC_KINDS})
    sim_plant: str = "fmu"
    sim_plant_config: str | None = None
    odometry_rate_divider: int = 1
    source: str = "(defaults)"

    def topic(self, kind: str) -> str:
        """The full name of one topic (the namespace prefixed)."""
        t = f"/{self.controller}/commands" if kind == "commands" else self.topics[kind]
        if not t.startswith("/"):
            t = "/" + t
        ns = self.namespace.rstrip("/")
        if ns and not ns.startswith("/"):
            ns = "/" + ns
        return ns + t if kind != "clock" else t  # /clock is global

    def as_dict(self) -> dict[str, Any]:
        return {"domain_id": self.domain_id, "namespace": self.namespace,
                "environment": self.environment, "robot": self.robot,
                "controller": self.controller, "joint_order": list(self.joint_order),
                "joints": {w: {"name": j.name, "gear_ratio": j.gear_ratio,
                               "direction": j.direction}
                           for w, j in (("left", self.left), ("right", self.right))},
                "pose": self.pose, "topics": {k: self.topic(k) for k in TOPIC_KINDS},
                "qos": {k: vars(q) for k, q in self.qos.items()}}


def _num(problems, where, v, lo=None, hi=None, integer=False, positive=False):
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    ok = ok and not isinstance(v, bool) and math.isfinite(v)
    if ok and positive and not v > 0:
        ok = False
    if ok and lo is not None and v < lo:
        ok = False
    if ok and hi is not None and v > hi:
        ok = False
    if not ok:
        what = "an integer" if integer else "a finite number"
        bounds = " > 0" if positive else (f" in {lo}..{hi}" if lo is not None else "")
        problems.append(f"{where}: must be {what}{bounds}, got {v!r}")
        return None
    return v


def _choice(problems, where, v, choices):
    if v not in choices:
        problems.append(f"{where}: must be one of {', '.join(map(repr, choices))}, got {v!r}")
        return None
    return v


def parse(doc: dict[str, Any], source: str = "(inline)", base_dir: Path | None = None) -> Ros2Config:
    """A ``[ros2]`` table (the whole file's dict) into a :class:`Ros2Config`."""
    problems: list[str] = []
    t = doc.get("ros2")
    if not isinstance(t, dict):
        raise ConfigError([f"ros2: a [ros2] table is required, got {type(t).__name__}"], source=source)
    d = Ros2Config()
    known = {"domain_id", "namespace", "environment", "fastdds_profile", "robot", "controller",
             "joint_order", "pose", "watchdog_s", "exchange_timeout_s", "connect_timeout_s",
             "topics", "joints", "qos", "sim"}
    for k in sorted(set(t) - known):
        problems.append(f"ros2.{k}: unknown field; known: {', '.join(sorted(known))}")
    kw: dict[str, Any] = {"source": source}
    kw["domain_id"] = _num(problems, "ros2.domain_id", t.get("domain_id", d.domain_id), 0, 232, integer=True)
    for k in ("namespace", "controller"):
        v = t.get(k, getattr(d, k))
        if not isinstance(v, str) or (k == "controller" and not v.strip("/")):
            problems.append(f"ros2.{k}: must be a{' non-empty' if k == 'controller' else ''} string, got {v!r}")
        kw[k] = v.strip("/") if k == "controller" and isinstance(v, str) else v
    kw["environment"] = _choice(problems, "ros2.environment", t.get("environment", d.environment), ("loopback", "system"))
    kw["robot"] = _choice(problems, "ros2.robot", t.get("robot", d.robot), ("process", "external"))
    kw["pose"] = _choice(problems, "ros2.pose", t.get("pose", d.pose), ("odometry", "estimator"))
    for k in ("watchdog_s", "exchange_timeout_s", "connect_timeout_s"):
        kw[k] = _num(problems, f"ros2.{k}", t.get(k, getattr(d, k)), positive=True)
    prof = t.get("fastdds_profile") or None
    if prof is not None:
        p = Path(prof) if Path(prof).is_absolute() or base_dir is None else base_dir / prof
        if not p.is_file():
            problems.append(f"ros2.fastdds_profile: no such file {str(p)!r}")
        prof = str(p)
    kw["fastdds_profile"] = prof
    joints = t.get("joints", {})
    for w in ("left", "right"):
        j = joints.get(w, {}) if isinstance(joints, dict) else {}
        dj = getattr(d, w)
        name = j.get("name", dj.name)
        if not isinstance(name, str) or not name:
            problems.append(f"ros2.joints.{w}.name: must be a non-empty string, got {name!r}")
        g = _num(problems, f"ros2.joints.{w}.gear_ratio", j.get("gear_ratio", 1.0), positive=True)
        dr = j.get("direction", 1)
        if dr not in (1, -1) or isinstance(dr, bool):
            problems.append(f"ros2.joints.{w}.direction: must be 1 or -1, got {dr!r}")
        kw[w] = Joint(str(name), float(g or 1.0), int(dr) if dr in (1, -1) else 1)
    order = t.get("joint_order", [kw["left"].name, kw["right"].name])
    names = {kw["left"].name, kw["right"].name}
    if (not isinstance(order, list) or len(set(order)) != len(order)
            or not names <= set(order) or not all(isinstance(n, str) for n in order)):
        problems.append(f"ros2.joint_order: must list each joint once, including "
                        f"{sorted(names)}, got {order!r}")
    kw["joint_order"] = tuple(order) if isinstance(order, list) else d.joint_order
    if kw["left"].name == kw["right"].name:
        problems.append(f"ros2.joints: left and right are the same joint {kw['left'].name!r}")
    topics = dict(d.topics)
    for k, v in (t.get("topics") or {}).items():
        if k not in topics:
            problems.append(f"ros2.topics.{k}: unknown topic; known: {', '.join(sorted(topics))} "
                            f"(the commands topic is /<controller>/commands)")
        elif not isinstance(v, str) or not v.strip("/"):
            problems.append(f"ros2.topics.{k}: must be a topic name, got {v!r}")
        else:
            topics[k] = v
    kw["topics"] = topics
    qos = dict(d.qos)
    for k, q in (t.get("qos") or {}).items():
        if k not in TOPIC_KINDS:
            problems.append(f"ros2.qos.{k}: unknown topic; known: {', '.join(TOPIC_KINDS)}")
            continue
        rel = _choice(problems, f"ros2.qos.{k}.reliability", q.get("reliability", "reliable"), RELIABILITY)
        dur = _choice(problems, f"ros2.qos.{k}.durability", q.get("durability", "volatile"), DURABILITY)
        dep = _num(problems, f"ros2.qos.{k}.depth", q.get("depth", 10), 1, 10000, integer=True)
        qos[k] = QosSpec(rel or "reliable", dep or 10, dur or "volatile")
    kw["qos"] = qos
    sim = t.get("sim") or {}
    kw["sim_plant"] = _choice(problems, "ros2.sim.plant", sim.get("plant", "fmu"), ("fmu", "reference"))
    pc = sim.get("plant_config") or None
    if pc is not None and base_dir is not None and not Path(pc).is_absolute():
        pc = str(base_dir / pc)
    kw["sim_plant_config"] = pc
    kw["odometry_rate_divider"] = _num(problems, "ros2.sim.odometry_rate_divider",
                                       sim.get("odometry_rate_divider", 1), 1, 1000, integer=True)
    if problems:
        raise ConfigError(problems, source=source)
    return Ros2Config(**kw)


def load(path: str | Path | None) -> Ros2Config:
    """The config in ``path`` (None: the defaults)."""
    if path is None:
        return Ros2Config()
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError([f"cannot read a ros2 link config: {exc}"], source=str(p)) from exc
    return parse(doc, str(p), p.parent)


def check_link_config(path: str | Path) -> dict[str, Any]:
    """``wmr-hil validate`` on a ros2 link config."""
    cfg = load(path)
    d = cfg.as_dict()
    lines = [f"ros2 link config {path}: domain {cfg.domain_id}, robot {cfg.robot}, pose {cfg.pose}"]
    lines += [f"  {k}: {v}" for k, v in d["topics"].items()]
    lines += [f"  joint {w}: {j['name']} (gear {j['gear_ratio']}, direction {j['direction']})"
              for w, j in d["joints"].items()]
    return {"kind": "ros2 link config", "lines": lines, "warnings": []}
