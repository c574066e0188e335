"""The ``cia402`` profile's link-config sections: ``[cia402]`` (the drives' EDS, units,
timeouts), plus the shared ``[wheels.*]``, ``[pose]`` and ``[sim]`` (drives_config)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_hil.resources import config_path

from ..drives_config import PoseConfig, Problems, SimConfig, WheelConfig, load_common, spec_of, take

DEFAULT_EDS = config_path("can") / "drives" / "cia402_generic.eds"
VELOCITY_UNITS = ("rpm", "inc/s")


@dataclass(frozen=True)
class Cia402Config:
    wheels: dict[str, WheelConfig]
    pose: PoseConfig
    sim: SimConfig
    eds: str = str(DEFAULT_EDS)
    #: 0x606C's unit: ``rpm`` or ``inc/s`` (encoder increments per second), times
    #: ``velocity_scale`` (e.g. 0.001 for a drive reporting 0.001 rpm); motor side
    velocity_unit: str = "inc/s"
    velocity_scale: float = 1.0
    #: motor encoder increments per motor turn (inc/s and 0x6064)
    encoder_counts_per_rev: int = 131072
    #: 0x1017 written at bring-up; the consumer's timeout (a silent drive is a safe stop)
    heartbeat_period_ms: int = 50
    heartbeat_timeout_s: float = 0.25
    #: each 402 transition, the 0x6061 check, the boot-up after an NMT reset
    state_timeout_s: float = 1.0
    sdo_timeout_s: float = 0.5
    #: send fault reset (0x80) to a drive found in Fault at bring-up
    fault_reset: bool = False
    #: NMT reset node at bring-up (a simulated bench starts a fresh plant on it)
    reset_on_start: bool = True
    #: 0x1400.2: 1 = synchronous (applied at the next SYNC), 255 = at once
    rpdo_transmission_type: int = 1
    #: map 0x6064 (position actual) into TPDO2 (on SYNC)
    position: bool = False
    #: SYNC with a counter byte (0x1019 > 0, written at bring-up); 0: SYNC without data
    sync_counter_overflow: int = 0

    def velocity_unit_radps(self) -> float:
        """rad/s of the motor per unit of 0x606C."""
        per = 2.0 * math.pi / 60.0 if self.velocity_unit == "rpm" else 2.0 * math.pi / self.encoder_counts_per_rev
        return per * self.velocity_scale


def load_cia402_config(sections: dict[str, Any], base_dir: Path) -> tuple[Cia402Config, list[str]]:
    p = Problems()
    wheels, pose, sim = load_common(sections, p)
    d = take(sections.get("cia402"), "cia402", spec_of(Cia402Config), p)
    eds = Path(d["eds"])
    if not eds.is_absolute():
        eds = (base_dir / eds).resolve()
    d["eds"] = str(eds)
    if p.need("cia402.eds", eds.is_file(), "no such EDS file", str(eds)):
        from .eds import eds_problems  # read whole, every object the profile uses checked
        p.extend(eds_problems(eds, position=bool(d["position"]),
                              sync_counter=bool(d["sync_counter_overflow"])))
    p.need("cia402.velocity_unit", d["velocity_unit"] in VELOCITY_UNITS,
           f"must be one of {', '.join(VELOCITY_UNITS)}", d["velocity_unit"])
    for k in ("velocity_scale", "heartbeat_timeout_s", "state_timeout_s", "sdo_timeout_s"):
        p.need(f"cia402.{k}", d[k] > 0, "must be > 0", d[k])
    p.need("cia402.encoder_counts_per_rev", d["encoder_counts_per_rev"] >= 1, "must be >= 1",
           d["encoder_counts_per_rev"])
    p.need("cia402.heartbeat_period_ms", 1 <= d["heartbeat_period_ms"] <= 65535,
           "must be 1..65535 ms (0x1017)", d["heartbeat_period_ms"])
    if d["heartbeat_timeout_s"] * 1e3 <= d["heartbeat_period_ms"]:
        p.append(f"cia402.heartbeat_timeout_s: must be longer than cia402.heartbeat_period_ms "
                 f"({d['heartbeat_period_ms']} ms), got {d['heartbeat_timeout_s']!r}")
    p.need("cia402.rpdo_transmission_type", d["rpdo_transmission_type"] in (1, 255),
           "must be 1 (synchronous) or 255 (at once)", d["rpdo_transmission_type"])
    p.need("cia402.sync_counter_overflow", d["sync_counter_overflow"] == 0 or 2 <= d["sync_counter_overflow"] <= 240,
           "must be 0 (no counter) or 2..240 (CiA 301 0x1019)", d["sync_counter_overflow"])
    if pose.odometry_input == "position" and not d["position"]:
        p.append("pose.odometry_input: 'position' needs the drives' position every cycle: set "
                 "cia402.position = true (0x6064 in TPDO2), got cia402.position = false")
    ids = [w.node_id for w in wheels.values()]
    if pose.source == "can" and pose.localisation_node_id in ids:
        p.append(f"pose.localisation_node_id: must differ from the drives' node ids {ids}, got "
                 f"{pose.localisation_node_id}")
    return Cia402Config(wheels, pose, sim, **d), list(p)
