"""The command line's checks of its own flags, run before anything starts.

Numbers are checked as they are parsed (:func:`wmr_hil.config.inputs.number`, in the parser);
here, what needs more than one flag or the scenario: a flag that does nothing for the
chosen plant or mode (an error, never silence), files named by flags, output paths
(so a finished run never loses its results to a bad one), a duration or watchdog that
the scenario's control period cannot carry, a CPU this process may not use. Every
problem is a :class:`~wmr_hil.exceptions.BadInputError` (exit 2) naming the flag.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from wmr_hil.exceptions import BadInputError, LinkInitializationError
from wmr_hil.seam.link import CLI_FLAGS, link_class
from wmr_hil.config.inputs import check_input_file, check_output_dir, check_output_file

#: the defaults of the flags whose explicit use is checked (None in the parser)
RUN_DEFAULTS = {"spin_margin_us": 300.0, "watchdog_ms": 100.0, "telemetry_every": 10,
                "robot_id": "wmr1", "max_plant_lag_ms": 200.0}
REALTIME_ONLY = ("rt_priority", "cpu", "spin_margin_us", "watchdog_ms", "max_plant_lag_ms")
TELEMETRY_ONLY = ("telemetry_every", "telemetry_listen", "telemetry_config", "robot_id")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _given(args: argparse.Namespace, name: str) -> bool:
    return getattr(args, name, None) is not None


def plants_taking(flag_dest: str) -> list[str]:
    """The registered links that declare a CLI flag (``Link.cli_options``), for messages;
    a link that cannot be imported here is left out."""
    from wmr_hil.seam.registry import LINKS
    out = []
    for name in LINKS.names():
        try:
            if flag_dest in link_class(name).cli_options:
                out.append(name)
        except LinkInitializationError:
            continue
    return out


def _refuse_flag(plant: str, dest: str, why: str) -> BadInputError:
    flag = CLI_FLAGS[dest]
    return BadInputError(f"{flag}: plant '{plant}' {why}, so it would do nothing; it is for "
                         f"--plant {' or '.join(plants_taking(dest)) or '(none installed)'}")


def check_common(args: argparse.Namespace) -> None:
    """Flags of ``run`` and ``compare`` that need no scenario: files and output paths."""
    for name in ("robot", "controllers"):
        if _given(args, name):
            check_input_file(getattr(args, name), _flag(name))
    plant = args.plant
    takes = link_class(plant).cli_options
    if _given(args, "link_config"):
        if "link_config" not in takes:
            raise _refuse_flag(plant, "link_config", "has no transport to configure")
        check_input_file(args.link_config, "--link-config")
    if _given(args, "plant_config"):
        if "plant_config" not in takes:
            raise _refuse_flag(plant, "plant_config", "takes no plant file")
        _check_plant_config(args.plant_config)
    if _given(args, "can_log"):
        if "can_log" not in takes:
            raise _refuse_flag(plant, "can_log", "has no CAN bus to record")
        if os.path.splitext(args.can_log)[1].lower() not in (".blf", ".asc", ".log"):
            raise BadInputError(f"--can-log: must end in .blf, .asc or .log, got {args.can_log!r}")
        check_output_file(args.can_log, "--can-log")
    if _given(args, "json"):
        check_output_file(args.json, "--json")
    if _given(args, "record"):
        check_output_dir(args.record, "--record")
    if _given(args, "format"):  # how --record writes (csv, mcap, both)
        if not (_given(args, "record") or _given(args, "plot") or _given(args, "report")):
            raise BadInputError(f"--format {args.format}: it says how --record writes the recordings, "
                                "and there is no --record DIR, so it would do nothing")
        if args.format == "mcap" and _given(args, "plot"):
            raise BadInputError("--format mcap: --plot draws from the CSV recordings; use --format both")
        if args.format == "mcap" and _given(args, "report"):
            raise BadInputError("--format mcap: --report draws from the CSV recordings; use --format both")
    if _given(args, "plot"):
        check_output_dir(args.plot, "--plot")
    if _given(args, "report"):
        check_output_dir(args.report, "--report")


def plant_options(args: argparse.Namespace) -> dict[str, Any]:
    """The link options the CLI's flags give (``Link.cli_options``: flag -> keyword)."""
    takes = link_class(args.plant).cli_options
    return {kw: getattr(args, dest) for dest, kw in takes.items()
            if getattr(args, dest, None)}


def _check_plant_config(value: str) -> None:
    """A mapping file, or the bare name of a packaged one (``wmr_plant_fmi3``)."""
    from wmr_hil.resources import config_path
    if os.path.sep not in value and not value.endswith(".toml") \
            and config_path("plants", f"{value}.toml").is_file() and not os.path.exists(value):
        return
    check_input_file(value, "--plant-config")


def check_run(args: argparse.Namespace, dt_s: float) -> None:
    """``run``: mode- and telemetry-only flags, duration and watchdog against the period;
    then fills in the defaults of the flags that were not given."""
    if not args.realtime:
        used = [_flag(n) for n in REALTIME_ONLY if _given(args, n)]
        if used:
            raise BadInputError(f"{', '.join(used)}: {'has' if len(used) == 1 else 'have'} "
                                "effect only on the wall clock; add --realtime (a lockstep run "
                                "has no deadlines, no scheduler and no watchdog)")
    if not args.telemetry:
        used = [_flag(n) for n in TELEMETRY_ONLY if _given(args, n)]
        if used:
            raise BadInputError(f"{', '.join(used)}: {'has' if len(used) == 1 else 'have'} "
                                "effect only with --telemetry")
    if not args.live:
        used = [_flag(n) for n in ("live_port", "live_wait") if _given(args, n)]
        if used:
            raise BadInputError(f"{', '.join(used)}: {'has' if len(used) == 1 else 'have'} "
                                "effect only with --live")
    if _given(args, "telemetry_config"):
        check_input_file(args.telemetry_config, "--telemetry-config")
    if _given(args, "duration"):
        n = args.duration / dt_s
        if n < 1 - 1e-9:
            raise BadInputError(f"--duration: must be at least one control period ({dt_s:g} s), "
                                f"got {args.duration!r}")
        if abs(n - round(n)) > 1e-6:
            raise BadInputError(f"--duration: must be a whole number of control periods "
                                f"({dt_s:g} s), got {args.duration!r}")
    if _given(args, "watchdog_ms") and args.watchdog_ms * 1e-3 < dt_s * (1 - 1e-9):
        raise BadInputError(f"--watchdog-ms: must be at least one control period "
                            f"({dt_s * 1e3:g} ms), got {args.watchdog_ms!r}")
    if _given(args, "cpu"):
        try:
            allowed = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):  # pragma: no cover - not Linux
            allowed = list(range(os.cpu_count() or 1))
        if args.cpu not in allowed:
            raise BadInputError(f"--cpu: CPU {args.cpu} is not one this process may run on; "
                                f"allowed: {', '.join(map(str, allowed))}")
    for k, v in RUN_DEFAULTS.items():
        if getattr(args, k, None) is None:
            setattr(args, k, v)


def check_controllers_list(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(","))
    if not any(names) or any(not n for n in names):
        raise BadInputError(f"--controllers-list: expected comma-separated controller names, "
                            f"got {text!r}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BadInputError(f"--controllers-list: {', '.join(dup)} given twice, got {text!r}")
    return names


def check_unique_scenarios(names: list[str]) -> None:
    """Two scenarios of one name would write the same recordings, plots and JSON key."""
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BadInputError(f"scenario: the name(s) {', '.join(dup)} appear more than once "
                            "(recordings and plots are named after the scenario)")

