"""``--report DIR`` (``run``, ``compare``, ``campaign report``): one self-contained HTML page,
``DIR/<name>.html``, with the results tables, the figures (PNG, embedded as base64 ``data:``
URLs: the page needs no other file and no network) and the run's provenance: plant, FMU,
link, sensors, seed, the command line and the versions of what ran. No script runs in it.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from wmr_hil.config.inputs import path_inside, safe_name

#: the packages whose versions the provenance lists (those installed)
PACKAGES = ("wmr-hil", "numpy", "fmpy", "matplotlib", "python-can", "canopen", "eclipse-zenoh",
            "distributed", "mcap", "foxglove-sdk", "rosbags")
#: the results columns of a run or compare table: (key, heading)
METRIC_COLUMNS = (("rmse_position_m", "RMS position error [m]"),
                  ("rmse_position_after_fault_m", "RMS after the fault [m]"),
                  ("max_position_error_m", "largest position error [m]"),
                  ("ratio_to_oracle", "× oracle"), ("detection_time_s", "detected [s]"),
                  ("false_alarms_per_hour", "false alarms [1/h]"),
                  ("isolation_channel", "isolated"), ("completed", "completed"))

_CSS = """body{font:14px/1.45 system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;
text-align:right}th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{color:#555}
pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:12px}dl{display:grid;
grid-template-columns:max-content auto;gap:2px 12px}dt{font-weight:600}dd{margin:0}"""


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            continue
    return out


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}" if v == 0 or abs(v) >= 1e-3 else f"{v:.3e}"
    return html.escape(str(v))


def metrics_table(controllers: dict[str, dict[str, Any]]) -> str:
    cols = [(k, h) for k, h in METRIC_COLUMNS if any(k in m for m in controllers.values())]
    head = "<tr><th>controller</th>" + "".join(f"<th>{html.escape(h)}</th>" for _, h in cols) + "</tr>"
    rows = "".join("<tr><td>" + html.escape(n) + "</td>" + "".join(f"<td>{_cell(m.get(k))}</td>"
                   for k, _ in cols) + "</tr>" for n, m in controllers.items())
    return f"<table>{head}{rows}</table>"


def provenance(doc: dict[str, Any], meta: dict[str, Any] | None = None) -> dict[str, str]:
    """What ran: plant, FMU, link, sensors, seed, command, versions (strings)."""
    info = doc.get("plant_info") or {}
    fmu = info.get("fmu") or {}
    m = meta or {}
    out = {"scenario": str(doc.get("scenario", "-")), "plant (link)": str(doc.get("plant", "-"))}
    if fmu:
        out["FMU"] = (f"{fmu.get('model_name')} (FMI {fmu.get('fmi_version')}), {fmu.get('path')}; "
                      f"guid/token {fmu.get('guid') or fmu.get('instantiation_token')}")
        out["plant mapping"] = str(info.get("mapping"))
    for k in ("served_plant", "profile", "mode", "interface", "channel", "pose_source", "plant_note"):
        if info.get(k):
            out[f"link: {k.replace('_', ' ')}"] = str(info[k])
    opts = (m.get("plant") or {}).get("options")
    if opts:
        out["link options"] = ", ".join(f"{k}={v}" for k, v in opts.items())
    for ch, r in (doc.get("realisation") or {}).items():
        out[f"channel {ch}"] = str(r.get("detail"))
    out["sensors"] = str(doc.get("sensors") or "-")
    sc = m.get("scenario") or {}
    if "seed" in sc:
        out["seed"] = str(sc["seed"])
    if m.get("dt_s"):
        out["period"] = f"{m['dt_s'] * 1e3:g} ms, {m.get('duration_s')} s"
    out["command"] = " ".join(["wmr-hil", *sys.argv[1:]]) if sys.argv else "-"
    out["written"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    out.update({f"version: {k}": v for k, v in versions().items()})
    return out


def _figure(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    name = html.escape(Path(path).stem.replace("_", " "))
    return (f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>")


def write_report(out_dir: str | Path, name: str, title: str, sections: list[tuple[str, str]],
                 figures: list[Path], prov: dict[str, str]) -> Path:
    """``DIR/<name>.html``: ``sections`` (heading, HTML) first, then the figures, then the
    provenance; every figure embedded."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = path_inside(out, safe_name(name, "report name") + ".html", "report")
    body = [f"<h1>{html.escape(title)}</h1>"]
    for head, content in sections:
        body.append(f"<h2>{html.escape(head)}</h2>{content}")
    if figures:
        body.append("<h2>Figures</h2>" + "".join(_figure(p) for p in figures))
    body.append("<h2>Provenance</h2><dl>" + "".join(
        f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in prov.items()) + "</dl>")
    page = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")
    path.write_text(page, encoding="utf-8")
    return path


def run_report(out_dir: str | Path, doc: dict[str, Any], figures: list[Path],
               meta: dict[str, Any] | None, table_text: str) -> Path:
    """The page of a ``run`` or ``compare`` document (its JSON), with the printed table."""
    sections = [("Results", metrics_table(doc.get("controllers") or {})),
                ("As printed", f"<pre>{html.escape(table_text)}</pre>")]
    obs = doc.get("observer") or {}
    if obs.get("fault_onset_s") is not None:
        sections.append(("Fault observer", "<dl>" + "".join(
            f"<dt>{html.escape(k.replace('_', ' '))}</dt><dd>{_cell(obs.get(k))}</dd>"
            for k in ("controller", "fault_onset_s", "fault_detection_time_s",
                      "rmse_dv_estimate_mps", "rmse_domega_estimate_radps") if k in obs) + "</dl>"))
    if doc.get("timing"):
        from wmr_hil.run.loop import format_timing
        sections.append(("Timing", f"<pre>{html.escape(format_timing(doc['timing']))}</pre>"))
    return write_report(out_dir, f"{doc.get('scenario', 'run')}_report",
                        f"wmr-hil: {doc.get('scenario')} on plant '{doc.get('plant')}'",
                        sections, figures, provenance(doc, meta))


def report_recordings(report_dir: str | Path, record_dir: str | Path, scenario: str,
                      controllers: list[str], plant: str, doc: dict[str, Any],
                      table_text: str) -> Path:
    """``--report DIR`` after a run or a scenario's compare: the figure set of its recordings
    (PNGs into DIR, beside the page), then the page."""
    import json

    from wmr_hil.cli.plot import plot_recordings
    from wmr_hil.run.recording import recording_name
    paths = [Path(record_dir) / (recording_name(scenario, n, plant) + ".csv") for n in controllers]
    paths = [p for p in paths if p.exists()]
    figures = plot_recordings(paths, report_dir, prefix=scenario) if paths else []
    meta = None
    if paths:
        try:
            meta = json.loads(paths[0].with_name(paths[0].name[:-4] + ".meta.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            meta = None
    return run_report(report_dir, doc, figures, meta, table_text)


def campaign_page(report_dir: str | Path, results_dir: str | Path, text: str,
                  figures: list[Path]) -> Path:
    """``campaign report DIR --report OUT``: the summary table, the report's figures and the
    campaign's provenance (its file, base scenarios, runs, the versions of each session)."""
    from wmr_hil.campaign.store import read_manifest
    manifest = read_manifest(results_dir)  # the report already read it: it is there
    prov = {"results folder": str(results_dir)}
    for k, label in (("name", "campaign"), ("campaign_file", "campaign file"),
                     ("campaign_sha256", "campaign file sha256"), ("runs", "runs"),
                     ("format", "rows format"), ("created", "created")):
        if manifest.get(k) is not None:
            prov[label] = str(manifest[k])
    if manifest.get("base_files"):
        prov["base scenarios"] = str(manifest["base_files"])
    if manifest.get("swept"):
        from wmr_hil.cli.labels import base_scenarios, field_label
        scen = base_scenarios(manifest)
        prov["swept"] = "; ".join(f"{k} = {field_label(k, scen)}" for k in manifest["swept"])
    for i, s in enumerate(manifest.get("sessions") or []):
        prov[f"session {i + 1}"] = ", ".join(f"{k} {v}" for k, v in (s.get("versions") or {}).items())
    prov["command"] = " ".join(["wmr-hil", *sys.argv[1:]])
    prov.update({f"version: {k}": v for k, v in versions().items()})
    name = str(manifest.get("name") or Path(results_dir).name)
    return write_report(report_dir, f"campaign_{name}_report", f"wmr-hil campaign {name}",
                        [("Summary", f"<pre>{html.escape(text)}</pre>")], figures, prov)
