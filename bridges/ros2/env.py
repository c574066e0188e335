"""The ROS 2 environment of a link, a robot node or a telemetry sink: loopback only.

:func:`ros_environment` is what every ROS 2 process of wmr-hil runs with (set in this
process by :func:`apply` before ``rclpy.init``, passed to the simulated robot's process):

- ``RMW_IMPLEMENTATION``: kept when set (a sourced system ROS 2, rmw_zenoh, Cyclone DDS),
  else ``rmw_fastrtps_cpp`` (the registry's wheels);
- ``FASTRTPS_DEFAULT_PROFILES_FILE``: the shipped ``configs/ros2/fastdds_loopback.xml``
  (UDPv4 on 127.0.0.1 only, no shared memory, no multicast, unicast discovery through the
  initial peer 127.0.0.1), or the file the link config names; ``CYCLONEDDS_URI`` likewise
  (``configs/ros2/cyclonedds_loopback.xml``) for Cyclone DDS;
- ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and no ``ROS_LOCALHOST_ONLY``: measured here
  (docs/ros2.md, "Loopback only"), rmw_fastrtps 8.4 with ``LOCALHOST`` (or the older
  ``ROS_LOCALHOST_ONLY=1``) opens two extra UDP sockets, one on 0.0.0.0 and one on the
  host's external address, beside the profile's; with ``SUBNET`` the profile alone decides
  and every socket is on 127.0.0.1 (tests/bridges/ros2/test_ros2_loopback.py);
- ``RMW_FASTRTPS_PUBLICATION_MODE=SYNCHRONOUS``: a publish leaves in the call, so a
  command published before the clock reaches the robot before it (lockstep's ordering).

``system=True`` (``[ros2] environment = "system"``): the environment is taken as it is (a
robot's own DDS setup), only the domain id is set.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Mapping

from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.resources import config_path

#: the shipped loopback-only DDS profiles
FASTDDS_PROFILE = "ros2/fastdds_loopback.xml"
CYCLONEDDS_PROFILE = "ros2/cyclonedds_loopback.xml"
#: Fast DDS's well-known ports (RTPS 2.x, 9.6.1.1): PB + DG * domain, 250 ports a domain
PORT_BASE, DOMAIN_GAIN = 7400, 250
#: ROS 2 domain ids whose ports fit below 65536 with Fast DDS (0..232; 0..101 is the safe
#: range ROS 2 documents on Linux, beside the ephemeral ports)
DOMAIN_MAX = 101


def shipped_profile(name: str = FASTDDS_PROFILE) -> Path:
    return Path(config_path(*name.split("/")))


def ros_environment(domain_id: int, fastdds_profile: str | Path | None = None,
                    cyclonedds_profile: str | Path | None = None, system: bool = False,
                    base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment a wmr-hil ROS 2 process runs with (see the module docstring)."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if system:
        return env
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(fastdds_profile or shipped_profile())
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    cyc = Path(cyclonedds_profile or shipped_profile(CYCLONEDDS_PROFILE))
    env["CYCLONEDDS_URI"] = cyc.resolve().as_uri()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["RMW_FASTRTPS_PUBLICATION_MODE"] = "SYNCHRONOUS"
    return env


def apply(env: Mapping[str, str]) -> None:
    """Make ``env``'s ROS 2 variables this process's (before any ``rclpy.init``)."""
    for k in ("ROS_DOMAIN_ID", "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE",
              "FASTDDS_DEFAULT_PROFILES_FILE", "CYCLONEDDS_URI", "ROS_AUTOMATIC_DISCOVERY_RANGE",
              "RMW_FASTRTPS_PUBLICATION_MODE"):
        if k in env:
            os.environ[k] = env[k]
    for k in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        if k not in env:
            os.environ.pop(k, None)


def import_rclpy():
    """``rclpy``, or a :class:`LinkInitializationError` saying how to get it."""
    try:
        import rclpy
    except ImportError as exc:
        raise LinkInitializationError(
            "ros2: cannot import rclpy: install the ros2 extra (pip install 'wmr-hil[ros2]', "
            f"the ros-jazzy-* wheels) or source a ROS 2 installation ({exc})") from exc
    return rclpy


def _bound_udp_ports() -> set[int]:
    ports = set()
    for f in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            if len(parts) > 1:
                ports.add(int(parts[1].rsplit(":", 1)[1], 16))
    return ports


def free_domain(rng: random.Random | None = None, tries: int = 200) -> int:
    """A ROS domain id (1..DOMAIN_MAX) none of whose 250 ports is bound on this machine
    now (tests pick one each, so parallel runs do not see each other)."""
    rng = rng or random.Random()
    used = _bound_udp_ports()
    for _ in range(tries):
        d = rng.randint(1, DOMAIN_MAX)
        lo = PORT_BASE + DOMAIN_GAIN * d
        if not any(lo <= p < lo + DOMAIN_GAIN for p in used):
            return d
    raise LinkInitializationError(f"ros2: no free ROS domain id in 1..{DOMAIN_MAX}")
