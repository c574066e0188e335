"""The ``odrive`` profile's link-config sections: ``[odrive]`` plus the shared ``[wheels.*]``
(node ids 0..63), ``[pose]`` and ``[sim]`` (drives_config)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..drives_config import PoseConfig, Problems, SimConfig, WheelConfig, load_common, spec_of, take
from .proto import FIRMWARES, frame_id


@dataclass(frozen=True)
class OdriveConfig:
    wheels: dict[str, WheelConfig]
    pose: PoseConfig
    sim: SimConfig
    firmware: str = "0.5"
    #: Set_Limits at bring-up: velocity limit [turns/s, motor], current limit [A]
    velocity_limit_turns_s: float = 100.0
    current_limit_a: float = 60.0
    #: a motor-side torque clamp on the controller side [N m] (ODrive limits by current)
    torque_limit_nm: float = 10.0
    #: the axes' heartbeat period (axis.config.can.heartbeat_rate_ms; set on the ODrive)
    #: simulated axes only: motor torque per Iq ampere, for Get_Iq (8.27 / KV of the motor)
    torque_constant_nm_per_a: float = 0.04
    heartbeat_period_ms: int = 100
    heartbeat_timeout_s: float = 0.5
    #: the axes' cyclic Get_Encoder_Estimates period (axis.config.can.encoder_rate_ms, set
    #: on the ODrive; the simulated axes send at it): on the wall clock, more frames than it
    #: explains are a second sender (senders.py)
    encoder_rate_ms: float = 1.0
    state_timeout_s: float = 2.0
    #: an axis error present at bring-up (its heartbeat, before anything is sent): false
    #: (default) refuses the run naming the error; true reports it, then sends Clear_Errors
    clear_errors: bool = False


def load_odrive_config(sections: dict[str, Any], base_dir: Path) -> tuple[OdriveConfig, list[str]]:
    p = Problems()
    wheels, pose, sim = load_common(sections, p, max_node_id=63, default_nodes=(0, 1))
    d = take(sections.get("odrive"), "odrive", spec_of(OdriveConfig), p)
    p.need("odrive.firmware", d["firmware"] in FIRMWARES, f"must be one of {', '.join(FIRMWARES)}",
           d["firmware"])
    for k in ("velocity_limit_turns_s", "current_limit_a", "torque_limit_nm", "torque_constant_nm_per_a",
              "heartbeat_timeout_s", "encoder_rate_ms",
              "state_timeout_s"):
        p.need(f"odrive.{k}", d[k] > 0, "must be > 0", d[k])
    p.need("odrive.heartbeat_period_ms", d["heartbeat_period_ms"] >= 1, "must be >= 1 ms",
           d["heartbeat_period_ms"])
    if d["heartbeat_timeout_s"] * 1e3 <= d["heartbeat_period_ms"]:
        p.append(f"odrive.heartbeat_timeout_s: must be longer than odrive.heartbeat_period_ms "
                 f"({d['heartbeat_period_ms']} ms), got {d['heartbeat_timeout_s']!r}")
    if pose.source == "can":
        loc = pose.localisation_node_id
        odrive_ids = {frame_id(w.node_id, c) for w in wheels.values() for c in range(32)}
        clash = sorted(i for i in (0x180 | loc, 0x280 | loc, 0x300 | loc, 0x400 | loc, 0x700 | loc)
                       if i in odrive_ids)
        if clash:
            p.append(f"pose.localisation_node_id: its frame ids {', '.join(hex(i) for i in clash)} clash "
                     f"with the ODrive axes' ids (node_id << 5 | cmd), got {loc}")
    return OdriveConfig(wheels, pose, sim, **d), list(p)
