"""``wmr-hil campaign report DIR``: a table per controller and three PNG plots.

Metrics are read from the rows by name, whatever the runs reported: the after-fault RMS
(``rmse_position_after_fault_m``), the detection delay (``detection_delay_s``, or
``fault_detection_time_s - fault_onset_s``), false alarms (``false_alarms_per_hour`` where
the runs report it, else whether a run had a ``false_alarm_time_s``). Plots: detection
delay against fault size, the after-fault RMS distribution per controller, and a success
map over two swept fields (a run succeeds when it completed and, if the campaign sets
``report.success_max``, its ``report.success_metric`` is at most that).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wmr_hil.exceptions import ConfigError
from wmr_hil.campaign.store import read_manifest, read_rows

RMS = "rmse_position_after_fault_m"
FAILED = ("error", "crashed", "timeout")
#: a swept field with more distinct values than this is binned on the success map
MAX_CATEGORIES = 12


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def detection_delay(r: dict[str, Any]) -> float | None:
    d = _num(r.get("detection_delay_s"))
    if d is None:
        t, t0 = _num(r.get("fault_detection_time_s")), _num(r.get("fault_onset_s"))
        d = t - t0 if t is not None and t0 is not None else None
    return d


def _pct(xs: list[float], q: float) -> float | None:
    return float(np.percentile(xs, q)) if xs else None


def succeeded(r: dict[str, Any], metric: str, bound: float | None) -> bool:
    if r.get("status") != "ok":
        return False
    if bound is None:
        return True
    v = _num(r.get(metric))
    return v is not None and v <= bound


def group_of(rows: list[dict[str, Any]]):
    """Rows -> a label per row: the controller, with the plant and the scenario when the
    campaign has more than one of them (a table per controller on each plant)."""
    keys = ["controller"] + [k for k in ("plant", "scenario") if len({r.get(k) for r in rows}) > 1]

    def label(r: dict[str, Any]) -> str:
        return " @ ".join(str(r.get(k)) for k in keys)
    return label


def summarise(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per controller: run counts, after-fault RMS, detection delay, false alarms."""
    out: dict[str, dict[str, Any]] = {}
    per_hour = any(_num(r.get("false_alarms_per_hour")) is not None for r in rows)
    label = group_of(rows)
    for name in dict.fromkeys(label(r) for r in rows):
        rs = [r for r in rows if label(r) == name]
        ok = [r for r in rs if r.get("status") == "ok"]
        rms = [x for x in (_num(r.get(RMS)) for r in ok) if x is not None]
        faulted = [r for r in ok if _num(r.get("fault_onset_s")) is not None]
        delays = [x for x in (detection_delay(r) for r in faulted) if x is not None]
        s: dict[str, Any] = {
            "runs": len(rs), "ok": len(ok), "stopped": sum(r.get("status") == "stopped" for r in rs),
            "failed": sum(r.get("status") in FAILED for r in rs),
            "rms_after_fault_median_m": _pct(rms, 50), "rms_after_fault_p95_m": _pct(rms, 95),
            "detected": len(delays), "with_fault": len(faulted),
            "detection_delay_median_s": _pct(delays, 50), "detection_delay_p95_s": _pct(delays, 95),
        }
        if per_hour:
            fa = [x for x in (_num(r.get("false_alarms_per_hour")) for r in ok) if x is not None]
            s["false_alarms_per_hour_median"] = _pct(fa, 50)
            s["false_alarms_per_hour_p95"] = _pct(fa, 95)
        else:
            s["runs_with_false_alarm"] = sum(r.get("false_alarm_time_s") is not None for r in ok)
        out[name] = s
    return out


def _f(v: Any, scale: float = 1.0) -> str:
    if v is None:
        return "-"
    v = v * scale
    return f"{v:.4g}" if v == 0 or 1e-3 <= abs(v) < 1e5 else f"{v:.3e}"


def format_summary(name: str, summary: dict[str, dict[str, Any]], n_rows: int, n_runs: int) -> str:
    heads = ["controller", "runs", "ok", "stopped", "failed", "rms med [m]", "rms p95 [m]",
             "detected", "delay med [ms]", "delay p95 [ms]", "false alarms"]
    lines = []
    for c, s in summary.items():
        if "false_alarms_per_hour_median" not in s:
            fa = f"{s['runs_with_false_alarm']} of {s['ok']} runs"
        elif s["false_alarms_per_hour_median"] is None:
            fa = "-"  # this controller does not detect
        else:
            fa = f"{_f(s['false_alarms_per_hour_median'])}/h (p95 {_f(s['false_alarms_per_hour_p95'])})"
        lines.append([c, str(s["runs"]), str(s["ok"]), str(s["stopped"]), str(s["failed"]),
                      _f(s["rms_after_fault_median_m"]), _f(s["rms_after_fault_p95_m"]),
                      f"{s['detected']}/{s['with_fault']}", _f(s["detection_delay_median_s"], 1e3),
                      _f(s["detection_delay_p95_s"], 1e3), fa])
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(heads)]
    fmt = "  ".join("{:<%d}" % widths[0] if i == 0 else "{:>%d}" % w for i, w in enumerate(widths))
    out = [f"campaign {name}: {n_rows} of {n_runs} runs have a row", fmt.format(*heads)]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)


def _numeric_swept(rows: list[dict[str, Any]], swept: list[str]) -> list[str]:
    out = []
    for f in swept:
        vals = {r.get(f) for r in rows}
        if len(vals) > 1 and all(_num(v) is not None for v in vals):
            out.append(f)
    return out


def _axis(values: list[float]) -> tuple[list[float], list[str], Any]:
    """Distinct values (or bins when there are many) -> (centres, labels, index function)."""
    distinct = sorted(set(values))
    if len(distinct) <= MAX_CATEGORIES:
        pos = {v: i for i, v in enumerate(distinct)}
        return distinct, [f"{v:.4g}" for v in distinct], lambda v: pos[v]
    edges = np.linspace(distinct[0], distinct[-1], 7)
    labels = [f"{a:.3g}-{b:.3g}" for a, b in zip(edges[:-1], edges[1:])]
    return list((edges[:-1] + edges[1:]) / 2), labels, \
        lambda v: min(int(np.searchsorted(edges, v, side="right")) - 1, 5)


def plot_report(rows: list[dict[str, Any]], manifest: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    rep = manifest.get("report") or {}
    numeric = _numeric_swept(rows, manifest.get("swept", []))
    label = group_of(rows)
    controllers = list(dict.fromkeys(label(r) for r in rows))
    written = []
    size = rep.get("fault_size") or (numeric[0] if numeric else None)
    from wmr_hil.cli.labels import base_scenarios, field_label  # axes by meaning and unit
    scen = base_scenarios(manifest)
    if size is not None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for c in controllers:
            pts = [(_num(r.get(size)), detection_delay(r)) for r in rows
                   if label(r) == c and r.get("status") == "ok"]
            pts = [(x, d) for x, d in pts if x is not None and d is not None]
            if not pts:
                continue
            xs, ds = zip(*pts)
            ax.scatter(xs, np.array(ds) * 1e3, s=12, alpha=0.5, label=f"{c} (runs)")
            groups: dict[float, list[float]] = {}
            for x, d in pts:
                groups.setdefault(x, []).append(d)
            if len(groups) <= MAX_CATEGORIES:
                gx = sorted(groups)
                ax.plot(gx, [np.median(groups[x]) * 1e3 for x in gx], marker="o", label=f"{c} (median)")
        ax.set_xlabel(field_label(size, scen))
        ax.set_ylabel("detection delay [ms]")
        ax.set_title("Detection delay against fault size (detected runs)")
        if ax.has_data():
            ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        p = out / "detection_delay_vs_fault_size.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    data = [[x for x in (_num(r.get(RMS)) for r in rows if label(r) == c and r.get("status") == "ok")
             if x is not None and x > 0] for c in controllers]
    keep = [(c, d) for c, d in zip(controllers, data) if d]
    if keep:
        ax.boxplot([d for _, d in keep], tick_labels=[c for c, _ in keep], whis=(5, 95), showfliers=True)
        ax.set_yscale("log")
    ax.set_ylabel("RMS position error after the fault [m]")
    ax.set_title("After-fault RMS per controller (whiskers: p5-p95)")
    ax.grid(alpha=0.3, axis="y")
    p = out / "rms_after_fault_by_controller.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    pair = rep.get("success_map") or (numeric[:2] if len(numeric) >= 2 else None)
    if pair:
        metric, bound = rep.get("success_metric") or RMS, rep.get("success_max")
        fx, fy = pair
        xs = [_num(r.get(fx)) for r in rows]
        ys = [_num(r.get(fy)) for r in rows]
        xc, xl, xi = _axis([x for x in xs if x is not None])
        yc, yl, yi = _axis([y for y in ys if y is not None])
        fig, axes = plt.subplots(1, len(controllers), figsize=(4.2 * len(controllers), 4), squeeze=False)
        for ax, c in zip(axes[0], controllers):
            n = np.zeros((len(yc), len(xc)))
            k = np.zeros_like(n)
            for r, x, y in zip(rows, xs, ys):
                if label(r) != c or x is None or y is None:
                    continue
                n[yi(y), xi(x)] += 1
                k[yi(y), xi(x)] += succeeded(r, metric, bound)
            frac = np.where(n > 0, k / np.maximum(n, 1), np.nan)
            im = ax.imshow(frac, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
            for (j, i), nn in np.ndenumerate(n):
                if nn:
                    ax.text(i, j, f"{int(k[j, i])}/{int(nn)}", ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(xc)), xl, rotation=45, fontsize=7)
            ax.set_yticks(range(len(yc)), yl, fontsize=7)
            ax.set_xlabel(field_label(fx, scen), fontsize=8)
            ax.set_ylabel(field_label(fy, scen), fontsize=8)
            ax.set_title(c)
        crit = (f"completed and {field_label(metric, scen)} <= {bound:g}" if bound is not None
                else "completed")
        fig.suptitle(f"Success ({crit})", fontsize=10)
        fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="fraction of runs")
        p = out / "success_map.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(p)
    return written


def report(out: str | Path, plots: str | Path | None = None,
           json_path: str | Path | None = None) -> tuple[str, list[Path]]:
    d = Path(out)
    if not d.is_dir():
        raise ConfigError(f"campaign report: {str(d)!r} is not a folder (expected a campaign's results folder)")
    manifest = read_manifest(d)
    rows = read_rows(d)
    if not rows:
        raise ConfigError(f"campaign report: {str(d)!r} has no rows yet")
    summary = summarise(rows)
    text = format_summary(manifest.get("name", "?"), summary, len(rows), manifest.get("runs", len(rows)))
    written = plot_report(rows, manifest, Path(plots) if plots else d / "report")
    if json_path is not None:
        Path(json_path).write_text(json.dumps({"campaign": manifest.get("name"), "rows": len(rows),
                                               "runs": manifest.get("runs"), "controllers": summary,
                                               "plots": [str(p) for p in written]}, indent=2) + "\n",
                                   encoding="utf-8")
    return text, written
