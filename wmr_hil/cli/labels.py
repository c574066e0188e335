"""Axis labels by meaning and unit, for a config field path (``faults[1].value``,
``sensors.pose.noise_m``, ``seed``) and a scenario's channel names: what a campaign report's
axes and the HTML report's tables say instead of raw config keys."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

#: plant, actuator and sensor channels: (meaning, unit of a fault's value on it)
CHANNELS = {
    "v_loss_frac": ("velocity loss Δv/v", "-"), "omega_loss_frac": ("yaw-rate loss Δω/ω", "-"),
    "delta_mass_kg": ("mass change Δm", "kg"), "delta_inertia_kgm2": ("inertia change ΔI", "kg m²"),
    "tau_left": ("left wheel torque", "N m"), "tau_right": ("right wheel torque", "N m"),
    "wheel_left_radps": ("left wheel speed", "rad/s"), "wheel_right_radps": ("right wheel speed", "rad/s"),
    "v_mps": ("measured velocity", "m/s"), "omega_radps": ("measured yaw rate", "rad/s"),
    "x_m": ("measured x", "m"), "y_m": ("measured y", "m"), "theta_rad": ("measured heading", "rad"),
    "pose": ("pose", "-"), "bus": ("bus", "-"),
}
#: a fault entry's fields: (meaning, unit; None = the channel's unit)
FAULT_FIELDS = {"value": ("size", None), "start_s": ("onset", "s"), "end_s": ("end", "s"),
                "slope_per_s": ("ramp slope", "1/s"), "offset": ("offset", None),
                "amplitude": ("amplitude", None), "omega_radps": ("frequency", "rad/s"),
                "phase_rad": ("phase", "rad"), "ramp_in_s": ("ramp-in time", "s"),
                "probability": ("probability", "-"), "delay_s": ("delay", "s")}
#: unit suffixes of field names (longest first)
SUFFIXES = (("_kgm2", "kg m²"), ("_radps", "rad/s"), ("_mps2", "m/s²"), ("_mps", "m/s"),
            ("_rad2", "rad²"), ("_m2", "m²"), ("_nms", "N m s"), ("_nm", "N m"), ("_hz", "Hz"),
            ("_ms", "ms"), ("_kg", "kg"), ("_rad", "rad"), ("_frac", "-"), ("_m", "m"), ("_s", "s"))
METRICS = {"rmse_position_m": "RMS position error [m]",
           "rmse_position_after_fault_m": "RMS position error after the fault [m]",
           "max_position_error_m": "largest position error [m]",
           "fault_detection_time_s": "detection time [s]", "detection_delay_s": "detection delay [s]",
           "fault_onset_s": "fault onset [s]", "false_alarm_time_s": "first false alarm [s]",
           "rmse_dv_estimate_mps": "RMS error of Δv̂ [m/s]", "seed": "seed (sensor noise)"}


def _words(name: str) -> tuple[str, str | None]:
    for suf, unit in SUFFIXES:
        if name.endswith(suf):
            return name[: -len(suf)].replace("_", " "), unit
    return name.replace("_", " "), None


def base_scenarios(manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """The campaign's base scenario documents (from the manifest's ``base_files``), those
    that can be read; the report then names fault channels."""
    files = manifest.get("base_files") or []
    if isinstance(files, dict):  # path -> sha256
        files = list(files)
    out = []
    camp = Path(manifest.get("campaign_file") or ".").parent
    for f in files:
        p = Path(f if isinstance(f, str) else (f.get("path", "") if isinstance(f, dict) else ""))
        for cand in (p, camp / p):
            try:
                out.append(tomllib.loads(cand.read_text(encoding="utf-8")))
                break
            except (OSError, ValueError):
                continue
    return out


def field_label(key: str, scenarios: list[dict[str, Any]] | None = None) -> str:
    """``faults[1].value`` -> ``fault 2 (velocity loss Δv/v): size [-]``; a metric or any
    other field by its words and the unit its name ends in."""
    if key in METRICS:
        return METRICS[key]
    m = re.fullmatch(r"(faults|model_error)\[(\d+)\]\.(\w+)", key.split(",")[0].strip())
    if m:
        kind, i, field = m.group(1), int(m.group(2)), m.group(3)
        chan = None
        for sc in scenarios or []:
            entries = sc.get(kind) or []
            if i < len(entries):
                chan = entries[i].get("channel")
                break
        meaning, cunit = CHANNELS.get(chan, (chan, None)) if chan else (None, None)
        fname, funit = FAULT_FIELDS.get(field, (field.replace("_", " "), None))
        unit = funit if funit is not None else cunit
        what = f"{'fault' if kind == 'faults' else 'model error'} {i + 1}" + (f" ({meaning})" if meaning else "")
        together = " (and the others swept with it)" if "," in key else ""
        return f"{what}: {fname}{together}" + (f" [{unit}]" if unit else "")
    words, unit = _words(key.split(".")[-1])
    head = " ".join(key.split(".")[:-1]).replace("_", " ")
    return (f"{head}: " if head else "") + words + (f" [{unit}]" if unit else "")
