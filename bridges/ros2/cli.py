"""``python -m wmr_hil.bridges.ros2 robot`` / ``wmr-hil bridge ros2``: the simulated
ros2_control robot serving the project's plant (:mod:`.robot`)."""

from __future__ import annotations

import argparse


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("ros2", help="a simulated ros2_control robot (rclpy) serving the plant")
    from .robot import add_arguments, main
    add_arguments(p)
    p.set_defaults(func=main)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wmr_hil.bridges.ros2")
    sub = ap.add_subparsers(dest="cmd", required=True)
    from .robot import add_arguments, main as robot_main
    p = sub.add_parser("robot", help="the simulated ros2_control robot")
    add_arguments(p)
    args = ap.parse_args(argv)
    return robot_main(args)
