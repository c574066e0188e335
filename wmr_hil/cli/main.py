"""Command line: ``wmr-hil run | compare | plot | campaign | fmu build | bridge | validate``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from wmr_hil.config.scenario import MAX_DURATION_S
from wmr_hil.control.controllers import CONTROLLER_NAMES
from wmr_hil.sensing.sensors import PRESETS as SENSOR_PRESETS
from wmr_hil.exceptions import BadInputError, RunStopped, WmrHilError
from wmr_hil.config.inputs import number
from wmr_hil.run.stopping import StopSignals
from wmr_hil.seam.registry import LINKS, TELEMETRY
from wmr_hil.cli.report import format_table, write_json
from wmr_hil.cli.views import (add_live_args, add_view_args, record_dir, start_live,
                               write_report)


def _load(args: argparse.Namespace, scenario: str | None = None):
    from wmr_hil.config.scenario import load_scenario
    from wmr_hil.resources import resolve_scenario
    path = resolve_scenario(args.scenario if scenario is None else scenario)
    sc = load_scenario(path, robot_path=args.robot, controllers_path=args.controllers,
                       plant_robot_path=getattr(args, "plant_robot", None))
    if getattr(args, "sensors", None):  # --sensors PRESET replaces the scenario's sensors
        sc = sc.with_sensors(args.sensors)
    return sc


def cmd_run(args: argparse.Namespace, stop: StopSignals) -> int:
    from wmr_hil.cli.checks import check_common, check_run, plant_options
    from wmr_hil.run.runner import run_scenario
    with stop.interruptible():
        sc = _load(args)
        sc.controller(args.controller)
        check_common(args)
        check_run(args, sc.dt_s)
        if args.record:  # the names the recording will carry, checked now
            from wmr_hil.run.recording import recording_name
            recording_name(sc.name, args.controller, args.plant)
    clock = None
    if args.realtime:
        from wmr_hil.run.clock import WallClock
        clock = WallClock(margin_ns=int(args.spin_margin_us * 1e3), rt_priority=args.rt_priority,
                          cpu=args.cpu)
    error: BaseException | None = None
    telemetry = None
    res = None
    live = None
    try:
        live = start_live(args, sc, stop)  # --live: Foxglove on 127.0.0.1 (cli/views.py)
        if args.telemetry:
            from wmr_hil.run.telemetry import TelemetryPublisher
            listen = [args.telemetry_listen] if args.telemetry_listen else None
            with stop.interruptible():
                telemetry = TelemetryPublisher(args.telemetry_config, args.robot_id, transport=args.telemetry,
                                               every_n_ticks=args.telemetry_every, listen=listen)
            print(f"telemetry: {args.telemetry} key '{telemetry.key}' every {args.telemetry_every} "
                  f"ticks; connect to {telemetry.endpoint}", file=sys.stderr)
        record = record_dir(args)
        res = run_scenario(sc, args.controller, args.plant, plant_options(args), record,
                           record_format=args.format or "csv",
                           duration_s=args.duration, realtime=args.realtime, clock=clock,
                           watchdog_timeout_s=args.watchdog_ms / 1e3, telemetry=telemetry,
                           max_plant_lag_s=args.max_plant_lag_ms / 1e3, max_missed_fraction=0.5,
                           stop=stop, **({"live": live} if live is not None else {}))
    except WmrHilError as exc:
        res = getattr(exc, "result", None)
        if res is None and not isinstance(exc, RunStopped):
            raise
        error = exc
    finally:
        if telemetry is not None and res is None:
            telemetry.close()
        if live is not None:
            live.close()
    if res is None:  # stopped before the run began: nothing was done
        if args.json:
            write_json(args.json, {"scenario": sc.name, "plant": args.plant, "controllers": {},
                                   "completed": False, "stop_reason": str(error), "ticks": 0})
        print(f"error: {error} (before the run started)", file=sys.stderr)
        return 1
    from wmr_hil.run.sensing import DETECTION_KEYS
    detecting = res.observer.get("detecting")
    row = dict(res.metrics, **{k: res.observer.get(k) if detecting else None for k in DETECTION_KEYS})
    row["detection_time_s"] = row["fault_detection_time_s"]
    doc = {"scenario": sc.name, "plant": args.plant, "plant_info": res.plant,
           "realisation": res.realisation, "controllers": {args.controller: row},
           "sensors": sc.sensors.describe(),
           "observer": dict(res.observer, controller=args.controller) if detecting else None,
           "completed": res.completed, "stop_reason": res.stop_reason, "t_end_s": res.t_end_s,
           "ticks": res.ticks}
    if res.timing is not None:
        doc["timing"] = res.timing
    print(format_table(doc))
    if res.timing is not None:
        from wmr_hil.run.loop import format_timing
        print(format_timing(res.timing))
    if args.json:
        write_json(args.json, doc)
    write_report(args, record, sc.name, [args.controller], doc)  # --report DIR: one HTML page
    if error is not None or not res.completed:
        print(f"error: run stopped at t = {res.t_end_s:.3f} s after {res.ticks} ticks: "
              f"{res.stop_reason}", file=sys.stderr)
        # refused at start (a mapping the plant's motion contradicts): bad input, exit 2
        return 2 if isinstance(error, BadInputError) and res.ticks == 0 else 1
    return 0


def cmd_compare(args: argparse.Namespace, stop: StopSignals) -> int:
    from wmr_hil.cli.checks import (check_common, check_controllers_list, check_unique_scenarios,
                                    plant_options)
    from wmr_hil.exceptions import LinkInitializationError
    from wmr_hil.run.recording import recording_name
    from wmr_hil.run.runner import compare
    from wmr_hil.run.sensing import default_controllers
    with stop.interruptible():
        names = (check_controllers_list(args.controllers_list)
                 if args.controllers_list is not None else None)
        check_common(args)
        scenarios = []
        for path in args.scenario:  # every file checked before the first run
            sc = _load(args, path)
            for n in names or default_controllers(sc):
                sc.controller(n)
            scenarios.append(sc)
        check_unique_scenarios([sc.name for sc in scenarios])
        if args.record or args.plot or args.report:  # the names recordings and figures will carry
            for sc in scenarios:
                for n in names or default_controllers(sc):
                    recording_name(sc.name, n, args.plant)
    docs, bad, refused = [], 0, 0
    stopped = None
    for sc in scenarios:
        sc_names = names or default_controllers(sc)
        record = record_dir(args)
        try:
            doc = compare(sc, sc_names, args.plant, plant_options(args), record, stop=stop,
                          record_format=args.format or "csv")
        except RunStopped as exc:  # a signal while setting up, nothing ran
            stopped = exc.reason
            break
        except LinkInitializationError as exc:
            if len(args.scenario) == 1:
                raise
            if isinstance(exc, BadInputError):  # not realisable on this plant: exit 2
                refused += 1
            else:
                bad += 1
            print(f"scenario {sc.name} on plant '{args.plant}': refused at start: {exc}\n")
            docs.append({"scenario": sc.name, "plant": args.plant, "refused": str(exc)})
            continue
        if doc["controllers"]:
            print(format_table(doc) + ("\n" if len(args.scenario) > 1 else ""))
        docs.append(doc)
        if doc.get("stopped"):
            stopped = doc["stopped"]
            break
        ran = doc["controllers"]
        halted = [n for n, m in ran.items() if not m["completed"]]
        if bool(halted) != bool(doc["expect_stop"]) or (doc["expect_stop"] and len(halted) != len(sc_names)):
            bad += 1
            print(f"error: scenario {sc.name}: runs stopped: {', '.join(halted) or 'none'} "
                  f"(the scenario {'expects' if doc['expect_stop'] else 'does not expect'} a stop)",
                  file=sys.stderr)
        if args.plot:
            from wmr_hil.cli.plot import plot_recordings
            paths = [Path(record) / (recording_name(sc.name, n, args.plant) + ".csv") for n in sc_names]
            for p in plot_recordings(paths, args.plot, prefix=sc.name):
                print(f"wrote {p}")
        write_report(args, record, sc.name, sc_names, doc)  # --report DIR: one HTML page
    if args.json:
        out = docs[0] if len(docs) == 1 and len(args.scenario) == 1 else {"scenarios": docs}
        if stopped:
            out = dict(out, stopped=stopped)
        write_json(args.json, out)
    if stopped:
        done = sum(len(d.get("controllers", {})) for d in docs)
        print(f"error: compare stopped ({stopped}) after {done} run(s); the results so far are "
              "kept", file=sys.stderr)
        return 1
    return 2 if refused else 1 if bad else 0


def cmd_plot(args: argparse.Namespace) -> int:
    from wmr_hil.config.inputs import check_output_dir
    from wmr_hil.cli.plot import plot_recordings
    out = args.out or str(Path(args.recordings[0]).parent)
    check_output_dir(out, "--out" if args.out else "plot output folder")
    for p in plot_recordings(args.recordings, out):
        print(f"wrote {p}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    import tomllib

    from wmr_hil.resources import packaged_scenarios
    for name, path in packaged_scenarios().items():
        try:
            desc = tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
        except (OSError, tomllib.TOMLDecodeError) as exc:
            desc = f"(unreadable: {exc})"
        print(f"{name:<20} {desc}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from wmr_hil.cli.validate import validate_file
    bad = 0
    for f in args.files:
        try:
            report = validate_file(f)
        except WmrHilError as exc:  # here every problem is the file's: bad input
            bad += 1
            print(f"error: {exc}", file=sys.stderr)
            continue
        print(f"{f}: ok ({report['kind']})")
        for line in report["lines"]:
            print(f"  {line}")
        for w in report["warnings"]:
            print(f"{'error' if args.strict else 'warning'}: {f}: {w}", file=sys.stderr)
        bad += bool(args.strict and report["warnings"])
    return 2 if bad else 0


def cmd_fmu_build(args: argparse.Namespace) -> int:
    from wmr_hil.seam.fmubuild import build_fmus
    from wmr_hil.config.inputs import check_output_dir
    if args.out is not None:
        check_output_dir(args.out, "--out")
    for version, path in build_fmus(Path(args.out) if args.out else None, force=args.force).items():
        print(f"FMI {version}: {path}")
    return 0


def _add_scenario_args(p: argparse.ArgumentParser, many: bool = False) -> None:
    if many:
        p.add_argument("scenario", nargs="+", help="scenario file(s) or packaged scenario name(s), e.g. case2 or "
                            "configs/scenarios/case2.toml ('wmr-hil scenarios' lists them)")
    else:
        p.add_argument("scenario", help="scenario file or packaged scenario name, e.g. case2 "
                                        "('wmr-hil scenarios' lists them)")
    p.add_argument("--plant", choices=LINKS.names(), default="fmu",
                   help="plant link (default: fmu, the project's own plant FMU, built on first "
                        "use; reference: the pure-Python plant)")
    p.add_argument("--plant-config", help="plant mapping file of the FMU (fmu, and the FMU a "
                                          "can or zenoh node serves)")
    p.add_argument("--link-config", help="transport settings file: CAN settings (can.toml) or "
                                         "the zenoh session config (json5)")
    p.add_argument("--can-log", metavar="FILE", help="--plant can: record every frame of the bus, "
                   "both ways (.blf, .asc or .log; compare writes FILE_<scenario>_<controller>.ext)")
    p.add_argument("--robot", help="robot file (default: robot.toml next to the scenarios)")
    p.add_argument("--plant-robot", metavar="FILE", help="the robot the plant really is (a robot "
                   "file, plus wheel_radius_left_m / _right_m): replaces the scenario's "
                   "[plant_robot] (docs/sensing.md, mismatch)")
    p.add_argument("--sensors", choices=tuple(SENSOR_PRESETS),
                   help="replace the scenario's sensors by a preset (docs/sensing.md)")
    p.add_argument("--controllers", help="controllers file (default: controllers.toml)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--record", metavar="DIR", help="record the time series (CSV + meta JSON)")
    add_view_args(p)  # --report, --format (cli/views.py)


def build_parser(bridges: bool = True) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="wmr-hil", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run one controller on one scenario")
    _add_scenario_args(p)
    p.add_argument("--controller", default="ftc",
                   help=f"controller name from the controllers file ({', '.join(CONTROLLER_NAMES)}, ...)")
    # every number is checked as it is parsed (wmr_hil.config.inputs.number): NaN, inf, out of range
    p.add_argument("--duration", type=number(float, gt=0, le=MAX_DURATION_S), metavar="S",
                   help="override the scenario's duration [s] (a whole number of periods)")
    p.add_argument("--realtime", action="store_true",
                   help="run on the wall clock (absolute deadlines) instead of virtual time")
    p.add_argument("--rt-priority", type=number(int, ge=1, le=99), metavar="N",
                   help="with --realtime: SCHED_FIFO priority 1-99 where permitted")
    p.add_argument("--cpu", type=number(int, ge=0, le=65535), metavar="N",
                   help="with --realtime: pin to CPU N (one this process may run on)")
    p.add_argument("--spin-margin-us", type=number(float, ge=0, le=100_000), metavar="US",
                   help="with --realtime: sleep until this long before a deadline, then spin "
                        "(default 300)")
    p.add_argument("--watchdog-ms", type=number(float, gt=0, le=3_600_000), metavar="MS",
                   help="with --realtime: stop when no fresh measurement arrives for this long "
                        "(default 100)")
    p.add_argument("--max-plant-lag-ms", type=number(float, gt=0, le=3_600_000), metavar="MS",
                   help="with --realtime: stop when the plant's time (from the drives' or the "
                        "node's feedback) falls this far behind the wall clock (default 200)")
    p.add_argument("--telemetry", nargs="?", const="zenoh", choices=TELEMETRY.names(), metavar="SINK",
                   help="publish live state: zenoh (default; docs/zenoh.md) or ros2 (docs/ros2.md)")
    p.add_argument("--telemetry-every", type=number(int, ge=1, le=1_000_000), metavar="N",
                   help="with --telemetry: one message every N ticks (default 10)")
    p.add_argument("--telemetry-listen", metavar="ENDPOINT",
                   help="with --telemetry: zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7448 "
                        "(default: a free port)")
    p.add_argument("--telemetry-config", metavar="FILE",
                   help="with --telemetry: zenoh session config (json5)")
    p.add_argument("--robot-id", help="with --telemetry: robot name in the zenoh keys (default wmr1)")
    add_live_args(p)  # --live, --live-port, --live-wait (cli/views.py)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="run pid, ipid and ftc on scenarios and tabulate")
    _add_scenario_args(p, many=True)
    p.add_argument("--controllers-list", default=None,
                   help="comma-separated controller names (default: pid,ipid,ftc,oracle; with "
                        "real sensing also ftc_obs,ftc_ekf)")
    p.add_argument("--plot", metavar="DIR", help="draw the paper's figure set into DIR")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("plot", help="draw the figure set from recordings")
    p.add_argument("recordings", nargs="+", help="recording .csv files (one per controller)")
    p.add_argument("--out", help="output folder (default: next to the first recording)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("scenarios", help="list the packaged scenarios (usable by name)")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("validate", help="check config files, recognised by content: scenarios (and the "
                                         "files they use), plant mappings (against their FMU), CAN and "
                                         "zenoh link configs, robot and controllers files")
    p.add_argument("files", nargs="+")
    p.add_argument("--strict", action="store_true", help="warnings (a scale against a declared unit) are errors: exit 2")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("fmu", help="the project's plant FMU")
    fsub = p.add_subparsers(dest="fmu_command", required=True)
    b = fsub.add_parser("build", help="build the FMI 2.0 and 3.0 plant FMUs (outside the tree)")
    b.add_argument("--out", help="output folder (default: the user cache)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    b.set_defaults(func=cmd_fmu_build)

    from wmr_hil.campaign.cli import register as register_campaign
    register_campaign(sub)

    from wmr_hil.cli.drives_check import add_arguments as _drives_args, cmd_drives_check
    p = sub.add_parser("drives", help="motor drives on a CAN bus (CiA 402, ODrive, wmr)")
    dsub = p.add_subparsers(dest="drives_command", required=True)
    d = dsub.add_parser("check", help="bring up the drives of a link config, report each, "
                        "command zero torque and stop", description=cmd_drives_check.__doc__)
    _drives_args(d)
    d.set_defaults(func=cmd_drives_check)

    p = sub.add_parser("bridge", help="run a plant node on a bus (CAN, zenoh, CiA 402, ODrive)")
    bsub = p.add_subparsers(dest="bridge", required=True)
    if bridges:  # the node commands import every link class: only when asked for
        add_bridge_commands(bsub)
    return ap


def add_bridge_commands(bsub: Any) -> None:
    """``wmr-hil bridge NAME``: the node processes the registered links offer
    (``Link.node_cli``); a link that cannot be imported here (an optional transport not
    installed) offers none."""
    from wmr_hil.exceptions import LinkInitializationError
    from wmr_hil.seam.link import link_class
    from wmr_hil.seam.registry import load_target
    for name in LINKS.names():
        try:
            target = link_class(name).node_cli
            if target is not None:
                load_target(target, f"bridge {name}")(bsub)
        except LinkInitializationError:
            continue


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = build_parser(bridges="bridge" in argv)
    args = ap.parse_args(argv)
    if args.command == "bridge":  # a node started by a link ends with it
        from wmr_hil.run.procs import die_with_parent
        die_with_parent()
    try:
        if args.func in (cmd_run, cmd_compare):  # SIGINT/SIGTERM: a safe stop, exit 1
            with StopSignals() as stop:
                return int(args.func(args, stop) or 0)
        return int(args.func(args) or 0)
    except BadInputError as exc:  # a value, file, flag, FMU or bus setting: exit 2
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except WmrHilError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # the machine failed us (disk full, a device gone): no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
