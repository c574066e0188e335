"""``wmr-hil bridge demo``: the demo plant as a process of its own (steps it for a while
at zero torque and prints where it got)."""

from __future__ import annotations

import argparse
from typing import Any


def register_cli(subparsers: Any) -> None:
    p = subparsers.add_parser("demo", help="serve the demo plant (plugin demo)",
                              description="Step the demo plant at zero torque and print its pose.")
    p.add_argument("--steps", type=int, default=100, help="plant steps of 1 ms (default 100)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from wmr_hil.control.params import InitialState, RobotParams
    from wmr_hil.seam.reference import ReferencePlant
    plant = ReferencePlant(RobotParams(), InitialState())
    for _ in range(args.steps):
        plant.step(0.0, 0.0, 1e-3)
    print(f"demo node: {args.steps} steps, t = {plant.t:.3f} s")
    return 0
