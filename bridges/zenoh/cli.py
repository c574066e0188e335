"""zenoh bridge: the node's command line (``python -m wmr_hil.bridges.zenoh node``,
``wmr-hil bridge zenoh``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from wmr_hil.exceptions import BadInputError, WmrHilError
from wmr_hil.config.inputs import number

from .node import ZenohPlantNode

def add_node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", default="wmr1", help="key chunk of this robot (default wmr1)")
    p.add_argument("--plant", choices=("fmu", "reference"), default="fmu",
                   help="plant to serve (default fmu)")
    p.add_argument("--plant-config", default=None, help="plant mapping/config file for the FMU")
    p.add_argument("--rk4-step", type=number(float, gt=0, le=1.0), default=1e-3, help="max RK4 sub-step, s")
    p.add_argument("--session-config", default=None,
                   help="zenoh session config (default configs/zenoh/session.json5)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="listen endpoint, e.g. tcp/127.0.0.1:7447 (repeatable; replaces the file's)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="connect endpoint (repeatable; replaces the file's)")
    p.add_argument("--no-connect", action="store_true", help="connect to nothing (listen only)")
    p.add_argument("--robot-json", default=None, help="RobotParams as JSON (default Table 1)")
    p.add_argument("--initial-json", default=None, help="InitialState as JSON (default zeros)")
    p.add_argument("--ready-stdout", action="store_true",
                   help="print one READY line on stdout once serving")
    p.add_argument("--exit-on-stop", action="store_true", help="exit after the link's STOP")
    p.add_argument("--parent-pid", type=number(int, ge=1), default=None,
                   help="exit when this parent process is gone")


def register_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``zenoh`` (the plant node) to the ``wmr-hil bridge`` subcommands."""
    p = subparsers.add_parser("zenoh", help="serve a plant as a zenoh motor-driver node",
                              description=ZenohPlantNode.__doc__)
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    return p


def node_main(args: argparse.Namespace) -> int:
    from wmr_hil.config.scenario import initial_from_json, robot_from_json
    robot = robot_from_json(args.robot_json)
    initial = initial_from_json(args.initial_json)
    connect = [] if args.no_connect else args.connect
    listen = args.listen
    if args.session_config is None and connect is None:
        connect = []  # a node listens; the default file's connect is for the link
    node = ZenohPlantNode(robot, initial, robot_id=args.robot_id, plant=args.plant,
                          plant_config=args.plant_config, rk4_step_s=args.rk4_step,
                          session_config_path=args.session_config, listen=listen,
                          connect=connect)
    node.open()
    if args.ready_stdout:
        sys.stdout.write("READY " + json.dumps({"pid": os.getpid(), "listen": node.listen}) + "\n")
        sys.stdout.flush()
    else:
        print(f"zenoh plant node '{args.robot_id}' ({args.plant}) listening on "
              f"{', '.join(node.listen)}; keys wmr/{args.robot_id}/...", file=sys.stderr)
    import signal
    signal.signal(signal.SIGTERM, lambda *_: node.stop())
    try:
        node.serve_forever(parent_pid=args.parent_pid, exit_on_stop=args.exit_on_stop)
    except KeyboardInterrupt:
        pass
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wmr_hil.bridges.zenoh")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("node", help="serve a plant as a zenoh motor-driver node")
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except BadInputError as exc:  # a bad flag or file: exit 2, as wmr-hil does
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except WmrHilError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
