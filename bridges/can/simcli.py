"""The simulated drives of the real-drive profiles as their own process:
``wmr-hil bridge cia402|odrive`` and ``python -m wmr_hil.bridges.can cia402|odrive``.

The process reads the same link config as the controller end (``--link-config``), so both
sides agree on node ids, units, gear ratios and directions; the plant it serves and the
simulation mode (``lockstep``: one plant step per SYNC / per torque pair; ``wall``: its own
clock) are set here.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError, LinkInitializationError
from wmr_hil.config.inputs import number
from wmr_hil.control.params import RobotParams

from .plants import make_plant_factory
from .settings import _CHOICES, CAN_CONFIG_DIR, load_settings

log = logging.getLogger(__name__)

DEFAULT_LINK_CONFIG = {"cia402": "cia402.toml", "odrive": "odrive.toml"}


def sim_cli_args(link: Any) -> list[str]:
    """Arguments (after the profile) for a process serving ``link``'s simulated side."""
    s = link.settings
    args = ["--interface", s.interface, "--channel", s.channel, "--bitrate", str(s.bitrate),
            "--mode", s.mode, "--plant", s.plant, "--rk4-step-s", repr(link.rk4_step_s),
            "--dt-s", repr(link.dt_s),
            "--robot-json", json.dumps(asdict(link.robot)),
            "--initial-json", json.dumps(asdict(link.initial))]
    if link.link_config is not None:
        args += ["--link-config", str(Path(link.link_config).resolve())]
    if link.plant_config is not None:
        if not isinstance(link.plant_config, (str, Path)):
            raise LinkInitializationError(
                f"plant_config: a node process needs a file path, got {type(link.plant_config).__name__}")
        args += ["--plant-config", str(Path(link.plant_config).resolve())]
    return args


def add_sim_arguments(p: argparse.ArgumentParser, profile: str) -> None:
    p.add_argument("--link-config", help=f"link config (default: configs/can/{DEFAULT_LINK_CONFIG[profile]})")
    p.add_argument("--interface", help="python-can interface (default from the link config)")
    p.add_argument("--channel", help="channel, e.g. vcan0")
    p.add_argument("--bitrate", type=number(int, ge=10_000, le=1_000_000), help="bit/s (interfaces that set it)")
    p.add_argument("--mode", choices=_CHOICES["mode"],
                   help="lockstep: one plant step per cycle; wall: the drives' own clock")
    p.add_argument("--plant", choices=_CHOICES["plant"], help="what the drives serve (default: fmu)")
    p.add_argument("--plant-config", help="plant mapping file for the FMU")
    p.add_argument("--robot", help="robot file (default: configs/robot.toml)")
    p.add_argument("--robot-json", help=argparse.SUPPRESS)
    p.add_argument("--initial-json", help="initial state as JSON, e.g. '{\"x_m\": 0.0}'")
    p.add_argument("--rk4-step-s", type=number(float, gt=0, le=1.0), default=1e-3, help="plant RK4 step [s]")
    p.add_argument("--dt-s", type=number(float, gt=0, le=4.0), default=1e-3,
                   help="lockstep: the plant step per torque pair (ODrive; CiA 402 takes 0x60C2)")
    p.add_argument("--duration", type=number(float, gt=0, le=1e6),
                   help="serve this long [s], then exit (default: until stopped)")
    p.set_defaults(sim_profile=profile)


def sim_main(args: argparse.Namespace) -> int:
    """Serve the plant behind the simulated drives (SIGTERM / Ctrl-C stop it cleanly)."""
    from .sim import make_sim
    profile = args.sim_profile
    cfg = args.link_config or CAN_CONFIG_DIR / DEFAULT_LINK_CONFIG[profile]
    s = load_settings(cfg, interface=args.interface, channel=args.channel, bitrate=args.bitrate,
                      mode=args.mode, plant=args.plant)
    if s.profile != profile:
        raise ConfigError(f"link.profile: {cfg} is for profile {s.profile!r}, not {profile!r}")
    if s.interface == "virtual":
        log.warning("bridge %s: the virtual interface reaches this process only", profile)
    from wmr_hil.config.scenario import initial_from_json, load_robot, robot_from_json
    robot = (robot_from_json(args.robot_json) if args.robot_json else
             load_robot(args.robot) if args.robot else RobotParams())
    initial = initial_from_json(args.initial_json)
    factory = make_plant_factory(s.plant, robot, initial, args.plant_config, args.rk4_step_s)
    sim = make_sim(s, factory, dt_s=args.dt_s)

    def _stop(signum: int, _frame: Any) -> None:
        sim.request_stop()

    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f"{profile} simulated drives serving '{s.plant}' on {s.interface} '{s.channel}' "
              f"({s.mode})", file=sys.stderr, flush=True)
        sim.serve(args.duration)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    print(f"{profile} simulated drives stopped: {sim.stats()}", file=sys.stderr, flush=True)
    return 0
