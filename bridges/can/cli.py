"""Simulated drive sides as their own process: ``wmr-hil bridge <profile>`` and
``python -m wmr_hil.bridges.can <profile>``, one subcommand per drive profile of the
registry (:mod:`.registry`; the ``wmr`` profile's are ``bridge can`` / ``node``), and the
helpers every profile's process shares (the served plant's arguments, the plant factory,
serving until a signal).

The real-drive processes read the same link config as the controller end
(``--link-config``), so both sides agree on node ids, units, gear ratios and directions;
the plant they serve and the simulation mode (``lockstep``: one plant step per cycle;
``wall``: their own clock) are set here.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

from wmr_hil.exceptions import BadInputError, ConfigError, LinkInitializationError, WmrHilError
from wmr_hil.config.inputs import number
from wmr_hil.control.params import RobotParams

from .plants import make_plant_factory
from .registry import DRIVE_PROFILES, profile_class
from .settings import _CHOICES, CAN_CONFIG_DIR, load_settings

log = logging.getLogger(__name__)


# -- what every process shares ------------------------------------------------------------------
def plant_file_arg(plant_config: Any) -> list[str]:
    """``--plant-config`` for a process (a file path only)."""
    if plant_config is None:
        return []
    if not isinstance(plant_config, (str, Path)):
        raise LinkInitializationError(
            f"plant_config: a node process needs a file path, got {type(plant_config).__name__}")
    return ["--plant-config", str(Path(plant_config).resolve())]


def add_bus_arguments(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--interface", help=f"python-can interface (default from the {default})")
    p.add_argument("--channel", help="channel, e.g. vcan0")
    p.add_argument("--bitrate", type=number(int, ge=10_000, le=1_000_000), help="bit/s (interfaces that set it)")


def add_served_plant_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """The plant a process serves and how long (every profile's process)."""
    p.add_argument("--plant", choices=_CHOICES["plant"], help=f"{what} (default: fmu)")
    p.add_argument("--plant-config", help="plant mapping file for the FMU")
    p.add_argument("--robot", help="robot file (default: configs/robot.toml)")
    p.add_argument("--robot-json", help=argparse.SUPPRESS)
    p.add_argument("--initial-json", help="initial state as JSON, e.g. '{\"x_m\": 0.0}'")
    p.add_argument("--rk4-step-s", type=number(float, gt=0, le=1.0), default=1e-3, help="plant RK4 step [s]")


def add_duration_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=number(float, gt=0, le=1e6),
                   help="serve this long [s], then exit (default: until stopped)")


def served_plant_factory(args: argparse.Namespace, plant: str) -> Callable[[], Any]:
    """The plant factory of a process: robot and initial state from the arguments."""
    from wmr_hil.config.scenario import initial_from_json, load_robot, robot_from_json
    robot = (robot_from_json(args.robot_json) if args.robot_json else
             load_robot(args.robot) if args.robot else RobotParams())
    initial = initial_from_json(args.initial_json)
    return make_plant_factory(plant, robot, initial, args.plant_config, args.rk4_step_s)


def serve_until_stopped(server: Any, duration_s: float | None, serving: str, stopped: str) -> int:
    """``server.serve(duration_s)`` with SIGTERM / SIGINT as a clean stop; ``serving`` /
    ``stopped``: what stderr says before and after (with the server's stats)."""

    def _stop(signum: int, _frame: Any) -> None:
        server.request_stop()

    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(serving, file=sys.stderr, flush=True)
        server.serve(duration_s)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    print(f"{stopped}: {server.stats()}", file=sys.stderr, flush=True)
    return 0


# -- the default process of a profile: its make_sim from a link config ----------------------------
def sim_cli_args(link: Any) -> list[str]:
    """Arguments (after the profile's command) for a process serving ``link``'s simulated side."""
    s = link.settings
    args = ["--interface", s.interface, "--channel", s.channel, "--bitrate", str(s.bitrate),
            "--mode", s.mode, "--plant", s.plant, "--rk4-step-s", repr(link.rk4_step_s),
            "--dt-s", repr(link.dt_s),
            "--robot-json", json.dumps(asdict(link.robot)),
            "--initial-json", json.dumps(asdict(link.initial))]
    if link.link_config is not None:
        args += ["--link-config", str(Path(link.link_config).resolve())]
    return args + plant_file_arg(link.plant_config)


def add_sim_arguments(p: argparse.ArgumentParser, default_link_config: str) -> None:
    p.add_argument("--link-config", help=f"link config (default: configs/can/{default_link_config})")
    add_bus_arguments(p, "link config")
    p.add_argument("--mode", choices=_CHOICES["mode"],
                   help="lockstep: one plant step per cycle; wall: the drives' own clock")
    add_served_plant_arguments(p, "what the drives serve")
    p.add_argument("--dt-s", type=number(float, gt=0, le=4.0), default=1e-3,
                   help="lockstep: the plant step per torque pair (ODrive; CiA 402 takes 0x60C2)")
    add_duration_argument(p)


def sim_main(cls: Any, args: argparse.Namespace) -> int:
    """Serve the plant behind the simulated drives of profile ``cls`` (SIGTERM / Ctrl-C
    stop it cleanly)."""
    profile = cls.name
    cfg = args.link_config or CAN_CONFIG_DIR / cls.DEFAULT_LINK_CONFIG
    s = load_settings(cfg, interface=args.interface, channel=args.channel, bitrate=args.bitrate,
                      mode=args.mode, plant=args.plant)
    if s.profile != profile:
        raise ConfigError(f"link.profile: {cfg} is for profile {s.profile!r}, not {profile!r}")
    if s.interface == "virtual":
        log.warning("bridge %s: the virtual interface reaches this process only", profile)
    sim = cls.make_sim(s, served_plant_factory(args, s.plant), dt_s=args.dt_s)
    return serve_until_stopped(sim, args.duration,
                               f"{profile} simulated drives serving '{s.plant}' on {s.interface} "
                               f"'{s.channel}' ({s.mode})", f"{profile} simulated drives stopped")


# -- the subcommands, from the registry ---------------------------------------------------------
def _profiles() -> list[Any]:
    out = []
    for name in DRIVE_PROFILES.names():
        try:
            out.append(profile_class(name))
        except WmrHilError as exc:  # an optional dependency missing: that command only
            log.debug("can: drive profile %s unavailable: %s", name, exc)
    return out


def register_cli(subparsers: Any) -> None:
    """``bridge <command>`` for every drive profile (``can``: the wmr node; ``cia402``,
    ``odrive``, plug-ins): serve its simulated side on a bus until stopped."""
    for cls in _profiles():
        q = subparsers.add_parser(cls.bridge_command(), help=cls.BRIDGE_HELP,
                                  description=cls.bridge_main.__doc__)
        cls.add_bridge_arguments(q)
        q.set_defaults(func=cls.bridge_main)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wmr_hil.bridges.can")
    sub = ap.add_subparsers(dest="command", required=True)
    for cls in _profiles():
        q = sub.add_parser(cls.process_command(), help=cls.BRIDGE_HELP)
        cls.add_bridge_arguments(q)
        q.add_argument("--log-level", default="WARNING")
        q.set_defaults(func=cls.bridge_main)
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
