"""``wmr-hil campaign FILE ...`` and ``wmr-hil campaign report DIR``."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from wmr_hil.exceptions import ConfigError
from wmr_hil.resources import config_path

_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")
MAX_WORKERS = 256
#: runs listed by --dry-run
DRY_RUN_SHOWN = 10


def packaged_campaigns() -> dict[str, Path]:
    d = config_path("campaigns")
    return {p.stem: p for p in sorted(d.glob("*.toml"))} if d.is_dir() else {}


def resolve_campaign(arg: str) -> Path:
    """A campaign argument: a file, or the name of a packaged campaign (``smoke``)."""
    p = Path(arg).expanduser()
    if p.exists():
        return p
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    known = packaged_campaigns()
    if arg in (name, name + ".toml") and name in known:
        return known[name]
    raise ConfigError(f"campaign: file not found: {arg!r}, and no packaged campaign of that name; "
                      f"packaged campaigns are: {', '.join(known) or 'none'}")


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of worker processes, got {text!r}") from None
    if not 1 <= n <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"must be 1 to {MAX_WORKERS}, got {n}")
    return n


def _scheduler(text: str) -> str:
    m = _ADDRESS.match(text.strip())
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise argparse.ArgumentTypeError(
            f"must be a dask scheduler address tcp://HOST:PORT (port 1-65535), got {text!r}")
    return text.strip() if m.group(1) else f"tcp://{text.strip()}"


def cmd_campaign(args: argparse.Namespace) -> int:
    if args.file == "report" and not Path("report").is_file():
        return cmd_report(args)
    if args.dir is not None:
        raise ConfigError(f"campaign: unexpected argument {args.dir!r} (a second argument "
                          "only follows 'report')")
    if args.report is not None:
        raise ConfigError("--report: an option of 'campaign report DIR' (the HTML page of a "
                          "campaign's results)")
    if args.workers is not None and args.scheduler is not None:
        raise ConfigError("--workers: the embedded cluster's size; with --scheduler the cluster's "
                          "own workers run (give one of the two)")
    from wmr_hil.campaign.execute import run_campaign
    from wmr_hil.campaign.variants import load_campaign

    campaign = load_campaign(resolve_campaign(args.file))
    out = Path(args.out) if args.out else Path("runs") / f"campaign-{campaign.name}"
    chosen = _choose(campaign, args.limit, args.only)
    if args.dry_run:
        n = len(campaign.variants)
        print(f"campaign {campaign.name}: valid; {n} run(s) "
              f"({campaign.product} = {campaign.count}; {', '.join(campaign.swept) or 'nothing'} swept; "
              f"{campaign.duplicates} duplicate(s) dropped), rows to {out}"
              + (f"; this session: {len(chosen)} of them" if chosen is not None else ""))
        for v in (chosen if chosen is not None else campaign.variants)[:DRY_RUN_SHOWN]:
            print(f"  {v['run_id']}  {v['scenario']} {v['controller']} {v['plant']} seed {v['seed']} "
                  + " ".join(f"{k}={val!r}" for k, val in v["overrides"].items() if k != "seed")
                  + " ".join(f" gains.{k}={val!r}" for k, val in v["gains"].items()))
        return 0
    if campaign.duplicates:
        print(f"campaign {campaign.name}: {campaign.duplicates} variant(s) repeat another's "
              "parameters and run once", file=sys.stderr)
    outcome = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler,
                           resume=args.resume, fmt=args.format, progress=not args.no_progress,
                           dashboard=not args.no_dashboard, only=chosen)
    c = outcome.counts
    ran = sum(c.values())
    rate = ran / outcome.running_s * 60 if outcome.running_s > 0 else 0.0
    print(f"campaign {campaign.name}: {ran} run(s) in {outcome.elapsed_s:.1f} s ({rate:.1f} runs/min "
          f"after {outcome.cluster_start_s:.1f} s of cluster start): "
          f"{c.get('ok', 0)} ok, {c.get('stopped', 0)} stopped, {c.get('error', 0)} raised, "
          f"{c.get('crashed', 0)} crashed, {c.get('timeout', 0)} timed out; {outcome.skipped} done before; "
          f"rows in {out}")
    if not outcome.complete:
        why = "interrupted" if outcome.interrupted else outcome.stalled or "the cluster lost them"
        print(f"error: campaign stopped ({why}): {outcome.missing} run(s) have no row; "
              f"finished rows are kept: 'wmr-hil campaign {args.file} --out {out} --resume' runs "
              "only the missing ones", file=sys.stderr)
        return 1
    if outcome.left:
        print(f"{outcome.left} run(s) of the campaign not chosen this session (--limit/--only): "
              f"'wmr-hil campaign {args.file} --out {out} --resume' runs them")
    print(f"summary: wmr-hil campaign report {out}")
    return 0


def _choose(campaign, limit: int | None, only: list[str] | None):
    """The variants --limit / --only choose (None: all of them)."""
    if limit is None and not only:
        return None
    vs = campaign.variants
    if only:
        ids = {v["run_id"] for v in vs}
        unknown = [r for r in only if r not in ids]
        if unknown:
            raise ConfigError(f"--only: no run of campaign {campaign.name!r} has the id "
                              f"{', '.join(map(repr, unknown))} (ids: 'wmr-hil campaign FILE --dry-run')")
        vs = [v for v in vs if v["run_id"] in set(only)]
    return vs[:limit] if limit is not None else vs


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of runs, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def cmd_report(args: argparse.Namespace) -> int:
    if args.dir is None:
        raise ConfigError("campaign report: give the results folder: wmr-hil campaign report DIR")
    for opt in ("workers", "scheduler", "out", "format"):
        if getattr(args, opt) is not None:
            raise ConfigError(f"--{opt}: not an option of 'campaign report' (use --plots DIR, --json FILE)")
    from wmr_hil.campaign.report import report

    if args.report:
        from wmr_hil.config.inputs import check_output_dir
        check_output_dir(args.report, "--report")
    text, written = report(args.dir, plots=args.plots, json_path=args.json)
    print(text)
    for p in written:
        print(f"wrote {p}")
    if args.report:  # one self-contained HTML page (wmr_hil/cli/html_report.py)
        from wmr_hil.cli.html_report import campaign_page
        print(f"wrote {campaign_page(args.report, args.dir, text, written)}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign", help="run a campaign of many runs on dask (or: campaign report DIR)",
        description="wmr-hil campaign FILE [--workers N | --scheduler tcp://HOST:PORT] [--out DIR] "
                    "[--resume]; wmr-hil campaign report DIR [--plots DIR] [--json FILE]")
    p.add_argument("file", help="campaign file or packaged campaign name (smoke, observer_sweep); "
                                "or 'report'")
    p.add_argument("dir", nargs="?", help="(report) the campaign's results folder")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="worker processes of the embedded cluster (default: the CPU count)")
    p.add_argument("--scheduler", type=_scheduler, metavar="tcp://HOST:PORT",
                   help="use this dask cluster instead of an embedded one")
    p.add_argument("--out", metavar="DIR", help="results folder (default: runs/campaign-<name>)")
    p.add_argument("--resume", action="store_true", help="run only the runs that have no row in --out")
    p.add_argument("--format", choices=("parquet", "csv"), help="rows as parquet parts or CSV "
                                                                 "(default: the campaign file's)")
    p.add_argument("--limit", type=_positive, metavar="N",
                   help="run only the first N runs (in the campaign's order; --resume runs the rest)")
    p.add_argument("--only", action="append", metavar="RUN_ID",
                   help="run only this run id (repeatable; ids as --dry-run lists them)")
    p.add_argument("--dry-run", action="store_true",
                   help="validate and list the runs (the first 10), run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or lines")
    p.add_argument("--no-dashboard", action="store_true", help="embedded cluster without dashboard")
    p.add_argument("--plots", metavar="DIR", help="(report) PNG folder (default: DIR/report)")
    p.add_argument("--json", metavar="FILE", help="(report) write the summary table as JSON")
    p.add_argument("--report", metavar="DIR", help="(report) one self-contained HTML page into DIR")
    p.set_defaults(func=cmd_campaign)
