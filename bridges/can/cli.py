"""The node as its own process: ``wmr-hil bridge can`` and ``python -m wmr_hil.bridges.can node``."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import BadInputError, LinkInitializationError, WmrHilError
from wmr_hil.config.inputs import number
from wmr_hil.control.params import InitialState, RobotParams

from .node import CanDriveNode
from .plants import make_plant_factory
from .settings import _CHOICES, CanSettings, load_settings

log = logging.getLogger(__name__)


def node_cli_args(s: CanSettings, robot: RobotParams, initial: InitialState,
                  plant_config: Any = None, rk4_step_s: float = 1e-3) -> list[str]:
    """The ``bridge can`` / ``python -m wmr_hil.bridges.can node`` arguments serving these settings."""
    args = ["--interface", s.interface, "--channel", s.channel, "--bitrate", str(s.bitrate),
            "--dbc", s.dbc, "--drive-node-id", str(s.drive_node_id),
            "--localisation-node-id", str(s.localisation_node_id), "--plant", s.plant,
            "--heartbeat-hz", repr(s.heartbeat_hz), "--counts-per-rev", str(s.counts_per_rev),
            "--max-wall-step-s", repr(s.max_wall_step_s), "--rk4-step-s", repr(rk4_step_s),
            "--robot-json", json.dumps(asdict(robot)), "--initial-json", json.dumps(asdict(initial))]
    if plant_config is not None:
        if not isinstance(plant_config, (str, Path)):
            raise LinkInitializationError(
                f"plant_config: a node process needs a file path, got {type(plant_config).__name__}")
        args += ["--plant-config", str(Path(plant_config).resolve())]
    return args


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-config", help="CAN settings file (default: configs/can/can.toml)")
    p.add_argument("--interface", help="python-can interface (default from the settings: virtual)")
    p.add_argument("--channel", help="channel, e.g. vcan0")
    p.add_argument("--bitrate", type=number(int, ge=10_000, le=1_000_000), help="bit/s (interfaces that set it)")
    p.add_argument("--dbc", help="the protocol DBC (default: configs/can/wmr.dbc)")
    p.add_argument("--drive-node-id", type=number(int, ge=1, le=127), help="node id of the drive node (1..127)")
    p.add_argument("--localisation-node-id", type=number(int, ge=1, le=127), help="node id of the pose source (1..127)")
    p.add_argument("--plant", choices=_CHOICES["plant"], help="what the node serves (default: fmu)")
    p.add_argument("--plant-config", help="plant mapping file for the FMU")
    p.add_argument("--robot", help="robot file (default: configs/robot.toml)")
    p.add_argument("--robot-json", help=argparse.SUPPRESS)
    p.add_argument("--initial-json", help="initial state as JSON, e.g. '{\"x_m\": 0.0}'")
    p.add_argument("--rk4-step-s", type=number(float, gt=0, le=1.0), default=1e-3, help="plant RK4 step [s]")
    p.add_argument("--heartbeat-hz", type=number(float, gt=0, le=10_000), help="heartbeat rate [Hz]")
    p.add_argument("--counts-per-rev", type=number(int, ge=1, le=32768), help="simulated encoder counts per revolution")
    p.add_argument("--max-wall-step-s", type=number(float, gt=0, le=10.0), help="wall mode: longest plant step [s]")
    p.add_argument("--duration", type=number(float, gt=0, le=1e6), help="serve this long [s], then exit (default: until stopped)")


def register_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bridge can`` (the wmr node), ``bridge cia402`` and ``bridge odrive`` (simulated
    drives): serve them on a bus until stopped."""
    from .simcli import add_sim_arguments, sim_main
    p = subparsers.add_parser("can", help="serve a simulated two-wheel drive node on a CAN bus",
                              description=node_main.__doc__)
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    for prof, what in (("cia402", "two simulated CiA 402 drives (CST)"),
                       ("odrive", "two simulated ODrive axes (CAN Simple)")):
        q = subparsers.add_parser(prof, help=f"serve {what} and a localisation node on a CAN bus",
                                  description=sim_main.__doc__)
        add_sim_arguments(q, prof)
        q.set_defaults(func=sim_main)
    return p


def node_main(args: argparse.Namespace) -> int:
    """Serve the plant as a CAN drive node (SIGTERM / Ctrl-C stop it cleanly)."""
    s = load_settings(args.link_config, interface=args.interface, channel=args.channel,
                      bitrate=args.bitrate, dbc=args.dbc, drive_node_id=args.drive_node_id,
                      localisation_node_id=args.localisation_node_id, plant=args.plant,
                      heartbeat_hz=args.heartbeat_hz, counts_per_rev=args.counts_per_rev,
                      max_wall_step_s=args.max_wall_step_s)
    if s.interface == "virtual":
        log.warning("bridge can: the virtual interface reaches this process only")
    from wmr_hil.config.scenario import initial_from_json, load_robot, robot_from_json
    robot = (robot_from_json(args.robot_json) if args.robot_json else
             load_robot(args.robot) if args.robot else RobotParams())
    initial = initial_from_json(args.initial_json)
    factory = make_plant_factory(s.plant, robot, initial, args.plant_config, args.rk4_step_s)
    node = CanDriveNode(factory, interface=s.interface, channel=s.channel, bitrate=s.bitrate,
                        drive_node_id=s.drive_node_id, localisation_node_id=s.localisation_node_id,
                        heartbeat_hz=s.heartbeat_hz, counts_per_rev=s.counts_per_rev,
                        max_wall_step_s=s.max_wall_step_s, dbc=s.dbc)

    def _stop(signum: int, _frame: Any) -> None:
        node.request_stop()

    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f"can drive node {s.drive_node_id} serving '{s.plant}' on {s.interface} "
              f"'{s.channel}'", file=sys.stderr, flush=True)
        node.serve(args.duration)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    print(f"can drive node stopped: {node.stats()}", file=sys.stderr, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wmr_hil.bridges.can")
    sub = ap.add_subparsers(dest="command", required=True)
    from .simcli import add_sim_arguments, sim_main
    p = sub.add_parser("node", help="serve a simulated two-wheel drive node on a CAN bus")
    add_node_arguments(p)
    p.add_argument("--log-level", default="WARNING")
    p.set_defaults(func=node_main)
    for prof in ("cia402", "odrive"):
        q = sub.add_parser(prof, help=f"serve simulated {prof} drives on a CAN bus")
        add_sim_arguments(q, prof)
        q.add_argument("--log-level", default="WARNING")
        q.set_defaults(func=sim_main)
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except BadInputError as exc:  # a bad flag, file or setting: exit 2, as wmr-hil does
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except WmrHilError as exc:  # the bus could not be opened, the plant failed...
        print(f"error: {exc}", file=sys.stderr)
        return 1
