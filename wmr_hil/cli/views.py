"""The CLI's view options of ``run`` and ``compare``: ``--record`` formats, ``--report DIR``
(one HTML page, :mod:`wmr_hil.cli.html_report`) and, on ``run``, ``--live`` (a Foxglove
WebSocket server on 127.0.0.1, :mod:`wmr_hil.run.live`); docs/recording.md."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from wmr_hil.config.inputs import number


def add_view_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--report", metavar="DIR", help="write one self-contained HTML page into DIR: "
                   "tables, the figures, provenance (recording into DIR/recordings unless --record)")
    p.add_argument("--format", choices=("csv", "mcap", "both", "foxglove", "rosbag2"),
                   help="with --record: CSV (the default), MCAP (JSON channels, for Foxglove and "
                        "PlotJuggler), both, foxglove (CSV + an MCAP of Foxglove's schemas: 3D "
                        "robot, frames, events) or rosbag2 (CSV + a ROS 2 bag); docs/recording.md")


def add_live_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--live", action="store_true",
                   help="serve the run live to Foxglove: a WebSocket server on 127.0.0.1 with the "
                        "channels of --format foxglove (docs/recording.md)")
    p.add_argument("--live-port", type=number(int, ge=0, le=65535), metavar="N",
                   help="with --live: the port (default 0: a free one, printed)")
    p.add_argument("--live-wait", type=number(float, ge=0, le=3600), metavar="S",
                   help="with --live: wait up to S s for a viewer to subscribe before the run starts")


def start_live(args: argparse.Namespace, sc: Any, stop: Any) -> Any:
    """The run's LiveView when ``--live`` (announced on stderr; ``--live-wait`` honoured)."""
    if not args.live:
        return None
    from wmr_hil.run.live import LiveView, announce
    with stop.interruptible():
        live = LiveView(args.live_port or 0, sc.as_dict(), sc.dt_s)
        announce(live)
        if args.live_wait:
            live.wait_for_viewer(args.live_wait)
    return live


def record_dir(args: argparse.Namespace) -> str | None:
    """Where the recordings go: ``--record``, else (for the figures) ``--plot`` or
    ``--report``'s ``recordings`` folder."""
    if args.record:
        return args.record
    base = getattr(args, "plot", None) or args.report
    return str(Path(base) / "recordings") if base else None


def write_report(args: argparse.Namespace, record: str | Path | None, scenario: str,
                 names: list[str], doc: dict[str, Any]) -> None:
    if not args.report:
        return
    from wmr_hil.cli.html_report import report_recordings
    from wmr_hil.cli.report import format_table
    page = report_recordings(args.report, record, scenario, list(names), args.plant, doc,
                             format_table(doc))
    print(f"wrote {page}")
