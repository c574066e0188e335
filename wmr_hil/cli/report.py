"""What ``run`` and ``compare`` print and write: the results table (with the plant's header
lines) and the JSON document (non-finite numbers as null)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def _fmt(v: Any, width: int = 12) -> str:
    if v is None:
        return "-".rjust(width)
    if isinstance(v, float):
        return (f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}").rjust(width)
    return str(v).rjust(width)


def format_table(doc: dict[str, Any]) -> str:
    keys = ("rmse_x_m", "rmse_y_m", "rmse_theta_rad", "rmse_position_m",
            "max_position_error_m", "rmse_position_after_fault_m")
    heads = ("rmse x [m]", "rmse y [m]", "rmse θ [rad]", "rmse pos [m]", "max pos [m]",
             "after fault")
    sens = doc.get("sensors")
    oracle = doc.get("ratio_to_oracle_of")
    lines = [f"scenario {doc['scenario']} on plant '{doc.get('plant', '?')}'",
             *plant_lines(doc), *([f"  sensors: {sens}"] if sens else []),
             "controller".ljust(11) + "".join(h.rjust(13) for h in heads)
             + ("   x oracle" if oracle else "") + "  false/h  detected [s]  isolated"]
    for name, m in doc["controllers"].items():
        iso = m.get("isolation_channel")
        iso_s = f"{iso} at {m['isolation_time_s']:.3f} s" if iso else "-"
        fa = m.get("false_alarms_per_hour")
        line = (name.ljust(11) + "".join(_fmt(m.get(k), 13) for k in keys)
                + (_fmt(m.get("ratio_to_oracle"), 11) if oracle else "")
                + _fmt(fa, 9) + _fmt(m.get("detection_time_s"), 14) + "  " + iso_s)
        if m.get("completed") is False:
            line += f"  [stopped at tick {m.get('ticks')}: {m.get('stop_reason')}]"
        lines.append(line)
    obs = doc.get("observer") or {}
    if obs.get("fault_onset_s") is not None:
        det = obs.get("fault_detection_time_s")
        delay = f" ({(det - obs['fault_onset_s']) * 1e3:.1f} ms after onset)" if det is not None else ""
        lines.append(
            f"observer ({obs.get('controller', '-')}): onset {obs['fault_onset_s']} s, detected at "
            f"{_fmt(det, 0).strip()} s{delay}; rmse Δv̂ {_fmt(obs.get('rmse_dv_estimate_mps'), 0).strip()} m/s, "
            f"rmse Δω̂ {_fmt(obs.get('rmse_domega_estimate_radps'), 0).strip()} rad/s")
    return "\n".join(lines)


def plant_lines(doc: dict[str, Any]) -> list[str]:
    """The table header's plant lines: the FMU in use, and how each plant channel of the
    scenario is realised on it (native, emulated)."""
    out = []
    fmu = (doc.get("plant_info") or {}).get("fmu")
    if fmu:
        tok = ("guid", fmu["guid"]) if "guid" in fmu else ("instantiationToken", fmu.get("instantiation_token"))
        note = (doc["plant_info"].get("plant_note") or "")
        out.append(f"  FMU: {fmu['model_name']} (FMI {fmu['fmi_version']}, {tok[0]} {tok[1]}), "
                   f"{fmu['path']}; mapping {doc['plant_info'].get('mapping')}"
                   + (f" ({note})" if note else ""))
    info = doc.get("plant_info") or {}
    if not fmu and info.get("served_plant"):  # a bus node serving the reference plant, or external
        note = info.get("plant_note")
        out.append(f"  plant behind the {info.get('link')} link: {info['served_plant']}"
                   + (f" ({note})" if note else ""))
    if info.get("profile"):
        pose = info.get("pose_source")
        src = (f"localisation node {info.get('pose_node_id')}" if pose == "can" else
               f"the state estimator's wheel odometry from the drives' {info.get('odometry_input')}")
        out.append(f"  CAN: profile {info['profile']}, {info.get('mode')}, {info.get('interface')} "
                   f"'{info.get('channel')}'; pose source {pose} ({src})")
    for ch, r in (doc.get("realisation") or {}).items():
        line = f"  {ch} ({', '.join(r['declared_in'])}): {r['detail']}"
        out.append(line + (f"; {r['note']}" if r.get("note") else ""))
    return out


def _json_default(o: Any) -> Any:
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def _clean(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write_json(path: str | Path, doc: dict[str, Any]) -> None:
    Path(path).write_text(json.dumps(_clean(doc), indent=2, default=_json_default) + "\n",
                          encoding="utf-8")
