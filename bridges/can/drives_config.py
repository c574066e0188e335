"""Link-config sections shared by the real-drive profiles (``cia402``, ``odrive``): the two
wheels (node id, direction, gear ratio), the pose source, and the simulated side.

Wheel naming and sign are the paper's at every interface (eq. 5, 9: wheel "left" is wheel 1
and a positive left-minus-right torque yaws to positive heading). ``direction`` maps a
drive's own positive sense onto it (a mirrored right motor on a real robot is usually -1),
``gear_ratio`` is motor turns per wheel turn: wheel torque = direction * gear_ratio * motor
torque, wheel speed = direction * motor speed / gear_ratio. Both come from the config,
never from code.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

WHEELS = ("left", "right")
POSE_SOURCES = ("can", "odometry")
#: what ``odometry`` integrates: ``auto`` = the wheel positions where the drives report them
#: every cycle (ODrive's Pos_Estimate; CiA 402's 0x6064 with ``cia402.position = true``),
#: else the velocities
ODOMETRY_INPUTS = ("auto", "velocity", "position")
#: a localisation node's liveness at bring-up (``pose.heartbeat``): the project's own
#: heartbeat, a CANopen one, or none (its pose frames)
POSE_HEARTBEATS = ("wmr", "canopen", "none")


@dataclass(frozen=True)
class WheelConfig:
    """One wheel's drive: the conversions between the drive's motor side and the paper's
    wheel side, for both ends of each protocol (the profile and the simulated drive)."""

    name: str
    node_id: int
    direction: int = 1
    gear_ratio: float = 1.0

    # -- motor -> wheel (what a drive reports, as the controller reads it) --------------------
    def wheel_torque(self, motor_torque_nm: float) -> float:
        """Wheel N m from motor N m."""
        return self.direction * self.gear_ratio * motor_torque_nm

    def wheel_speed_per_motor(self, motor_unit_radps: float = 2.0 * math.pi) -> float:
        """Wheel rad/s per unit of the drive's motor speed (``motor_unit_radps``: rad/s of
        the motor per unit; default one turn/s)."""
        return self.direction * motor_unit_radps / self.gear_ratio

    def wheel_angle_per_count(self, counts_per_rev: int) -> float:
        """Wheel rad per increment of a motor encoder with ``counts_per_rev`` per turn."""
        return self.direction * 2.0 * math.pi / (counts_per_rev * self.gear_ratio)

    # -- wheel -> motor (what the controller commands, as a drive sees it) --------------------
    def motor_torque_per_wheel(self) -> float:
        """Motor N m per wheel N m."""
        return 1.0 / (self.direction * self.gear_ratio)

    def motor_speed(self, wheel_radps: float) -> float:
        """Motor rad/s (or rad, integrated) from the wheel's, sign and gear included."""
        return wheel_radps * self.gear_ratio * self.direction


@dataclass(frozen=True)
class PoseConfig:
    #: ``can``: PoseXY/PoseTheta frames (wmr.dbc) from a localisation node;
    #: ``odometry``: wheel odometry on the controller side, by the state estimator
    source: str = "can"
    localisation_node_id: int = 3
    #: ``odometry``'s readings (see :data:`ODOMETRY_INPUTS`)
    odometry_input: str = "auto"
    #: the localisation node's liveness at bring-up (:data:`POSE_HEARTBEATS`): ``wmr``, the
    #: project's own heartbeat (5 bytes, announces the plant channels); ``canopen``, a
    #: CANopen heartbeat (1 byte, NMT state) at 0x700 + id; ``none``, the pose frames
    #: themselves (a node that sends only those: no plant channel then). In the run, the
    #: pose frames' own flow is the liveness (link.response_timeout_s, the watchdog)
    heartbeat: str = "wmr"


@dataclass(frozen=True)
class SimConfig:
    """The simulated side only (never sent to a real drive): per-wheel misbehaviour for
    tests, ``"kind"`` or ``"kind@N"`` (N cycles after the run's start)."""

    misbehave: dict[str, str] = field(default_factory=dict)
    heartbeat_period_ms: int = 50
    #: the motor shaft's position at power-up / NMT reset, in motor turns: a real drive's
    #: position is wherever its encoder is (CiA 402's int32 0x6064 wraps at 2^31 increments)
    position_start_turns: float = 0.0
    #: the simulated localisation node as one of another make: its heartbeat (``wmr``,
    #: ``canopen`` or ``none``) and where its PoseTheta counter starts (0..255)
    localisation_heartbeat: str = "wmr"
    pose_counter_start: int = 0


class Problems(list):
    """Collects ``"where: what, got value"`` strings."""

    def need(self, where: str, ok: bool, what: str, got: Any) -> bool:
        if not ok:
            self.append(f"{where}: {what}, got {got!r}")
        return ok


def _num(p: Problems, where: str, v: Any, kind: type = float) -> bool:
    if kind is int:
        return p.need(where, isinstance(v, int) and not isinstance(v, bool), "expected an integer", v)
    return p.need(where, isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
                  "expected a finite number", v)


_TYPES = {"int": int, "float": float, "str": str, "bool": bool}


def spec_of(cls: type, *, skip: tuple[str, ...] = ("wheels", "pose", "sim")) -> dict[str, tuple[type, Any]]:
    """The :func:`take` spec of a config dataclass (its one schema): every field but ``skip``,
    in declaration order, with its type and default."""
    return {f.name: (_TYPES[f.type], f.default) for f in fields(cls)
            if f.name not in skip and f.default is not MISSING}


def take(table: Any, where: str, spec: dict[str, tuple[type, Any]], p: Problems) -> dict[str, Any]:
    """Typed values of ``table`` by ``spec`` (key -> (type, default)); unknown keys and bad
    types are problems. ``type`` is int, float, str, bool or dict."""
    out = {k: d for k, (_, d) in spec.items()}
    if table is None:
        return out
    if not isinstance(table, dict):
        p.append(f"{where}: expected a table, got {table!r}")
        return out
    for k, v in table.items():
        w = f"{where}.{k}"
        if k not in spec:
            p.append(f"{w}: unknown key; known keys are: {', '.join(f'{where}.{s}' for s in spec)}")
            continue
        t = spec[k][0]
        if t in (int, float):
            if not _num(p, w, v, t):
                continue
            v = float(v) if t is float else v
        elif t is str:
            if not p.need(w, isinstance(v, str) and v != "", "expected a non-empty string", v):
                continue
        elif t is bool:
            if not p.need(w, isinstance(v, bool), "expected true or false", v):
                continue
        elif t is dict:
            if not p.need(w, isinstance(v, dict), "expected a table", v):
                continue
        out[k] = v
    return out


def load_common(sections: dict[str, Any], p: Problems, max_node_id: int = 127,
                default_nodes: tuple[int, int] = (1, 2)) -> tuple[dict[str, WheelConfig], PoseConfig, SimConfig]:
    wheels_t = sections.get("wheels") or {}
    if not isinstance(wheels_t, dict):
        p.append(f"wheels: expected a table with wheels.left and wheels.right, got {wheels_t!r}")
        wheels_t = {}
    for k in wheels_t:
        if k not in WHEELS:
            p.append(f"wheels.{k}: unknown wheel; the wheels are wheels.left and wheels.right")
    wheels = {}
    for i, w in enumerate(WHEELS):
        d = take(wheels_t.get(w), f"wheels.{w}", {"node_id": (int, default_nodes[i]),
                                                   "direction": (int, 1), "gear_ratio": (float, 1.0)}, p)
        p.need(f"wheels.{w}.node_id", isinstance(d["node_id"], int) and 0 <= d["node_id"] <= max_node_id,
               f"must be a node id 0..{max_node_id}" if max_node_id < 127 else "must be a node id 1..127",
               d["node_id"])
        if max_node_id == 127 and d["node_id"] == 0:
            p.append(f"wheels.{w}.node_id: must be a node id 1..127, got 0")
        p.need(f"wheels.{w}.direction", d["direction"] in (1, -1), "must be 1 or -1", d["direction"])
        p.need(f"wheels.{w}.gear_ratio", isinstance(d["gear_ratio"], float) and d["gear_ratio"] > 0,
               "must be > 0 (motor turns per wheel turn)", d["gear_ratio"])
        wheels[w] = WheelConfig(w, d["node_id"], d["direction"] if d["direction"] in (1, -1) else 1,
                                d["gear_ratio"] if d["gear_ratio"] > 0 else 1.0)
    if wheels["left"].node_id == wheels["right"].node_id:
        p.append(f"wheels.right.node_id: must differ from wheels.left.node_id, both are "
                 f"{wheels['left'].node_id}")
    d = take(sections.get("pose"), "pose", spec_of(PoseConfig, skip=()), p)
    p.need("pose.source", d["source"] in POSE_SOURCES, f"must be one of {', '.join(POSE_SOURCES)}",
           d["source"])
    p.need("pose.localisation_node_id", 1 <= d["localisation_node_id"] <= 127,
           "must be a node id 1..127", d["localisation_node_id"])
    p.need("pose.odometry_input", d["odometry_input"] in ODOMETRY_INPUTS,
           f"must be one of {', '.join(ODOMETRY_INPUTS)}", d["odometry_input"])
    if d["source"] == "can" and d["odometry_input"] != "auto":
        p.append(f"pose.odometry_input: only for pose.source = \"odometry\" (the pose comes from "
                 f"the localisation node with pose.source = \"can\"), got {d['odometry_input']!r}")
    p.need("pose.heartbeat", d["heartbeat"] in POSE_HEARTBEATS,
           f"must be one of {', '.join(POSE_HEARTBEATS)}", d["heartbeat"])
    pose = PoseConfig(d["source"], d["localisation_node_id"], d["odometry_input"], d["heartbeat"])
    d = take(sections.get("sim"), "sim", {"misbehave": (dict, {}), "heartbeat_period_ms": (int, 50),
                                          "position_start_turns": (float, 0.0),
                                          "localisation_heartbeat": (str, "wmr"),
                                          "pose_counter_start": (int, 0)}, p)
    p.need("sim.localisation_heartbeat", d["localisation_heartbeat"] in POSE_HEARTBEATS,
           f"must be one of {', '.join(POSE_HEARTBEATS)}", d["localisation_heartbeat"])
    p.need("sim.pose_counter_start", 0 <= d["pose_counter_start"] <= 255, "must be 0..255",
           d["pose_counter_start"])
    for k, v in d["misbehave"].items():
        p.need(f"sim.misbehave.{k}", k in WHEELS, "must name a wheel (left, right)", k)
        p.need(f"sim.misbehave.{k}", isinstance(v, str), "expected a string 'kind' or 'kind@N'", v)
    p.need("sim.heartbeat_period_ms", 1 <= d["heartbeat_period_ms"] <= 65535, "must be 1..65535 ms",
           d["heartbeat_period_ms"])
    p.need("sim.position_start_turns", math.isfinite(d["position_start_turns"])
           and abs(d["position_start_turns"]) <= 1e6, "must be a finite number of motor turns, "
           "|turns| <= 1e6", d["position_start_turns"])
    sim = SimConfig(dict(d["misbehave"]), d["heartbeat_period_ms"], d["position_start_turns"],
                    d["localisation_heartbeat"], d["pose_counter_start"])
    return wheels, pose, sim


def parse_misbehaviour(spec: str | None) -> tuple[str | None, int]:
    """``"kind"`` -> (kind, 0); ``"kind@N"`` -> (kind, N); None -> (None, 0)."""
    if not spec:
        return None, 0
    kind, _, n = spec.partition("@")
    try:
        return kind, int(n) if n else 0
    except ValueError:
        raise ValueError(f"sim.misbehave: {spec!r}: expected 'kind' or 'kind@N' with N an integer") from None
