"""``wmr-hil drives check --link-config ros2.toml``: the first thing to run against a robot.

Connects as the link does on the robot's own clock (``mode = "wall"``: no /clock is
published, so a robot on the wall clock is not disturbed), listens for ``listen_s``, and
reports the joints the robot's ``/joint_states`` names (with their last position,
velocity and effort), the joint-state and odometry rates measured from their stamps, and
every topic on the domain with its types; then commands zero effort and stops. A missing
joint, a QoS that cannot match, no joint states: the link's own refusals (exit 1).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .mapping import NS


def drives_check(link_cls: type, link_config: str | Path, listen_s: float = 1.0,
                 **options: Any) -> tuple[dict[str, Any], list[str]]:
    link = link_cls(link_config=link_config, mode="wall", dt_s=0.01, **options)
    try:
        m = link.start()
        first = {k: (n, _stamp(k, link)) for k, n in link.received.items()}
        end = time.monotonic() + listen_s
        while time.monotonic() < end:
            link.exchange(0.0, 0.0, 0.01)  # zero effort while listening
            time.sleep(0.01)
        rates = {k: _rate(link.received[k] - n, t0, _stamp(k, link)) for k, (n, t0) in first.items()}
        js = link._js
        joints = [{"joint": n, "position": p, "velocity": v, "effort": e}
                  for n, p, v, e in zip(js.name, list(js.position) or [None] * len(js.name),
                                        js.velocity, list(js.effort) or [None] * len(js.name))]
        topics = sorted((t, ", ".join(ty)) for t, ty in link.rn.node.get_topic_names_and_types())
        link.command_zero()
        report = {"link": link.describe(), "joints": joints, "topics": topics,
                  "rates_hz": rates,
                  "first_measurement": m._asdict()}
    finally:
        link.shutdown()
    info = report["link"]
    lines = [f"drives check: ros2 robot on domain {info['domain_id']} ({info['rmw']}), pose {info['pose']}"]
    for k, hz in report["rates_hz"].items():
        lines.append(f"  {info['topics'][k]}: " + (f"{hz:.1f} Hz" if hz else "nothing received"))
    for j in joints:
        mapped = [w for w, c in (("left", link.cfg.left), ("right", link.cfg.right)) if c.name == j["joint"]]
        lines.append(f"  joint {j['joint']}{' (' + mapped[0] + ' wheel)' if mapped else ''}: "
                     f"position {j['position']}, velocity {j['velocity']}, effort {j['effort']}")
    lines.append("  topics on the domain: " + "; ".join(f"{t} [{ty}]" for t, ty in topics))
    lines.append("  zero effort commanded, stopped")
    return report, lines


def _stamp(kind: str, link: Any) -> int | None:
    msg = link._js if kind == "joint_states" else link._odom
    return None if msg is None else msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _rate(n: int, t0: int | None, t1: int | None) -> float | None:
    """Messages per second of the robot's clock (their stamps) while listening."""
    if n < 1 or t0 is None or t1 is None or t1 <= t0:
        return None
    return n * NS / (t1 - t0)
