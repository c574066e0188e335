"""``wmr-hil drives check --link-config FILE``: the first thing to run on a real bench.

Brings up whatever drives the link config names (the profile's whole bring-up), reports
each one (NMT state, mode, statusword or axis state, heartbeat period, errors), commands
zero torque and stops them safely. Exit 0 when every drive came up, 1 when one did not
(the message names the drive, the state it reached and its statusword or axis error).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from wmr_hil.seam.link import make_link


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-config", required=True,
                   help="CAN link config naming the drives (e.g. configs/can/cia402.toml)")
    p.add_argument("--interface", help="python-can interface (overrides the config's bus.interface)")
    p.add_argument("--channel", help="channel (overrides bus.channel)")
    p.add_argument("--plant", choices=("fmu", "reference"),
                   help="what simulated drives serve (node = thread|process only)")
    p.add_argument("--json", metavar="FILE", help="write the report as JSON")


def cmd_drives_check(args: argparse.Namespace) -> int:
    from wmr_hil.config.inputs import check_input_file, check_output_file
    check_input_file(args.link_config, "--link-config")
    if args.json:
        check_output_file(args.json, "--json")
    ros2 = _ros2_check(args)
    if ros2 is not None:
        return ros2
    opts: dict[str, Any] = {"link_config": args.link_config}
    for k in ("interface", "channel", "plant"):
        if getattr(args, k):
            opts[k] = getattr(args, k)
    link = make_link("can", **opts)
    try:
        m = link.start()
        link.command_zero()
        report = {"link": link.describe(), "bus_load": link.bus_load(),
                  "drives": link.drives_report(), "first_measurement": m._asdict()}
    finally:
        link.shutdown()
    info = report["link"]
    print(f"drives check: profile {info['profile']} on {info['interface']} '{info['channel']}', "
          f"pose source {info['pose_source']}; bus load {report['bus_load']['load_percent']:.1f} % "
          f"of {report['bus_load']['bitrate_bps']} bit/s at {report['bus_load']['rate_hz']:g} Hz")
    for d in report["drives"]:
        rest = ", ".join(f"{k} {v}" for k, v in d.items() if k != "drive")
        print(f"  {d['drive']}: {rest}")
    print("  all drives brought up, zero torque commanded, stopped")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=str)
            fh.write("\n")
    sys.stdout.flush()
    return 0


def _ros2_check(args: argparse.Namespace) -> int | None:
    """A ros2 link config (a ``[ros2]`` table): the robot's joints, rates and topics
    (``Ros2Link.drives_check``, through the link registry); None for any other file."""
    import tomllib
    try:
        with open(args.link_config, "rb") as fh:
            if "ros2" not in tomllib.load(fh):
                return None
    except (OSError, tomllib.TOMLDecodeError):
        return None
    from wmr_hil.seam.link import link_class
    report, lines = link_class("ros2").drives_check(args.link_config)
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=str)
            fh.write("\n")
    sys.stdout.flush()
    return 0
