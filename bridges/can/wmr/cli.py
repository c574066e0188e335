"""The ``wmr`` drive node as its own process: ``wmr-hil bridge can`` and
``python -m wmr_hil.bridges.can node``."""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import asdict
from typing import Any

from wmr_hil.config.inputs import number
from wmr_hil.control.params import InitialState, RobotParams

from ..cli import (
    add_bus_arguments,
    add_duration_argument,
    add_served_plant_arguments,
    plant_file_arg,
    serve_until_stopped,
    served_plant_factory,
)
from ..settings import CanSettings, load_settings
from .node import CanDriveNode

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
    return args + plant_file_arg(plant_config)


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-config", help="CAN settings file (default: configs/can/can.toml)")
    add_bus_arguments(p, "settings: virtual")
    p.add_argument("--dbc", help="the protocol DBC (default: configs/can/wmr.dbc)")
    p.add_argument("--drive-node-id", type=number(int, ge=1, le=127), help="node id of the drive node (1..127)")
    p.add_argument("--localisation-node-id", type=number(int, ge=1, le=127), help="node id of the pose source (1..127)")
    add_served_plant_arguments(p, "what the node serves")
    p.add_argument("--heartbeat-hz", type=number(float, gt=0, le=10_000), help="heartbeat rate [Hz]")
    p.add_argument("--counts-per-rev", type=number(int, ge=1, le=32768), help="simulated encoder counts per revolution")
    p.add_argument("--max-wall-step-s", type=number(float, gt=0, le=10.0), help="wall mode: longest plant step [s]")
    add_duration_argument(p)


def node_from_settings(s: CanSettings, plant_factory: Any, bus: Any = None) -> CanDriveNode:
    return CanDriveNode(plant_factory, interface=s.interface, channel=s.channel, bitrate=s.bitrate,
                        drive_node_id=s.drive_node_id, localisation_node_id=s.localisation_node_id,
                        heartbeat_hz=s.heartbeat_hz, counts_per_rev=s.counts_per_rev,
                        max_wall_step_s=s.max_wall_step_s, dbc=s.dbc, bus=bus)


def node_main(args: argparse.Namespace) -> int:
    """Serve the plant as a CAN drive node (SIGTERM / Ctrl-C stop it cleanly)."""
    s = load_settings(args.link_config, interface=args.interface, channel=args.channel,
                      bitrate=args.bitrate, dbc=args.dbc, drive_node_id=args.drive_node_id,
                      localisation_node_id=args.localisation_node_id, plant=args.plant,
                      heartbeat_hz=args.heartbeat_hz, counts_per_rev=args.counts_per_rev,
                      max_wall_step_s=args.max_wall_step_s)
    if s.interface == "virtual":
        log.warning("bridge can: the virtual interface reaches this process only")
    node = node_from_settings(s, served_plant_factory(args, s.plant))
    return serve_until_stopped(node, args.duration,
                               f"can drive node {s.drive_node_id} serving '{s.plant}' on {s.interface} "
                               f"'{s.channel}'", "can drive node stopped")
