"""The results table's declared schema: one Arrow type per column, fixed when the campaign
is loaded, so every part file of a results folder has the same schema and the folder
reads as one table (``pyarrow.parquet.read_table(OUT/rows)``, ``pyarrow.dataset``,
pandas, Dask, DuckDB), whatever mix of ok, stopped, error, timeout and crashed rows each
part holds. A column that is null in one part has the type it has in the others.

Types: ``string``, ``int64``, ``float64``, ``bool``; every column is nullable.

- parameters: ``scenario``, ``controller``, ``plant`` text; ``seed``, ``repeat`` integers;
  a field column from every value the campaign can give it (``[set]``, each grid value,
  a distribution's kind: ``uniform`` -> float64, ``integers`` -> int64, ``choice`` its
  values' type); numbers of both kinds -> float64; anything else -> string;
- status and timing columns: declared here (:data:`FIXED_TYPES`);
- metrics: the type of the probe run's value where it has one; a metric the probe
  reports as None (a detection time before any detection) by its unit suffix
  (``_s``, ``_m``, ``_mps`` ... -> float64), a few known counts (int64), else string;
- ``extra_json``: what a run reported that does not fit its declared column, or a column
  the schema does not have, as JSON (null when nothing): a row never loses a value.
"""

from __future__ import annotations

import json
from typing import Any, Iterable

from wmr_hil.campaign.results import plain_value
#: columns that differ between two runs of the same variant (when, where, how long)
TIMING_COLUMNS = ("wall_s", "cpu_s", "link_s", "link_reused", "worker", "pid", "started_at",
                  "finished_at")
STATUS_COLUMNS = ("status", "error", "completed", "ticks", "stop_reason")
EXTRA = "extra_json"
FIXED_TYPES = {"run_id": "string", "scenario": "string", "controller": "string", "plant": "string",
               "seed": "int64", "repeat": "int64",
               "status": "string", "error": "string", "completed": "bool", "ticks": "int64",
               "stop_reason": "string",
               "wall_s": "float64", "cpu_s": "float64", "link_s": "float64", "link_reused": "bool",
               "worker": "string",
               "pid": "int64", "started_at": "string", "finished_at": "string", EXTRA: "string"}
#: metric names that end in a unit: floats (the probe reports them None before a detection)
UNIT_SUFFIXES = ("_s", "_m", "_mps", "_radps", "_rad", "_per_hour", "_hours", "_kg", "_kgm2", "_nm",
                 "_frac", "_hz", "_m2", "_rad2")
INT_METRICS = ("false_alarms", "missed_detections", "false_alarms_before_evaluation",
               "alarm_episodes_total")


def row_columns(campaign: Any) -> list[str]:
    return ["run_id", *campaign.columns, *STATUS_COLUMNS, *campaign.metrics, *TIMING_COLUMNS]


def type_of(values: Iterable[Any]) -> str:
    """The one column type that holds every value (None fits everywhere)."""
    kinds = set()
    for v in values:
        if v is None:
            continue
        kinds.add("bool" if isinstance(v, bool) else "int64" if isinstance(v, int)
                  else "float64" if isinstance(v, float) else "string")
    if not kinds:
        return "string"
    if len(kinds) == 1:
        return kinds.pop()
    return "float64" if kinds == {"int64", "float64"} else "string"


def metric_type(name: str, probed: Iterable[Any]) -> str:
    vals = [v for v in probed if v is not None]
    if vals:
        t = type_of(vals)
        # a count the probe saw as 0 may be a float in a longer run (a rate): floats hold both
        return "float64" if t == "int64" and name not in INT_METRICS and name.endswith(UNIT_SUFFIXES) else t
    if name in INT_METRICS:
        return "int64"
    return "float64" if name.endswith(UNIT_SUFFIXES) else "string"


def _field_values(spec: Any, key: str) -> list[Any]:
    if key in spec.fixed:
        return [spec.fixed[key]]
    if key in spec.grid:
        return list(spec.grid[key])
    d = spec.sample.params[key]
    if d.uniform is not None or d.loguniform is not None:
        return [0.5]
    if d.integers is not None:
        return [1]
    return list(d.choice)


def column_types(camp: Any, bases: list[dict[str, Any]], targets: dict[str, Any]) -> dict[str, str]:
    """Every row column -> its declared type, in the rows' column order."""
    spec = camp.spec
    field_vals: dict[str, list[Any]] = {}
    for k, t in targets.items():
        vals = [plain_value(v) for v in _field_values(spec, k)]
        for f in t.fields:
            field_vals.setdefault(f, []).extend(vals)
    types: dict[str, str] = {}
    for col in row_columns(camp) + [EXTRA]:
        if col in FIXED_TYPES:
            types[col] = FIXED_TYPES[col]
        elif col in field_vals:
            types[col] = type_of(field_vals[col])
        else:
            types[col] = metric_type(col, [v for b in bases for v in b.get("probed", {}).get(col, [])])
    return types


def fits(t: str, v: Any) -> bool:
    if v is None:
        return True
    if t == "string":
        return isinstance(v, str)
    if t == "bool":
        return isinstance(v, bool)
    if t == "int64":
        return isinstance(v, int) and not isinstance(v, bool) and -2**63 <= v < 2**63
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def conform(row: dict[str, Any], types: dict[str, str]) -> dict[str, Any]:
    """``row`` with exactly the declared columns: a value that does not fit its column's
    type, and a key the schema lacks, go to ``extra_json`` (nothing is dropped)."""
    out: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    for col, t in types.items():
        if col == EXTRA:
            continue
        v = row.get(col)
        if fits(t, v):
            out[col] = float(v) if t == "float64" and v is not None else v
        else:
            out[col] = None
            extra[col] = v
    extra.update({k: v for k, v in row.items() if k not in types})
    out[EXTRA] = json.dumps(extra, sort_keys=True, default=str) if extra else row.get(EXTRA)
    return out


def arrow_schema(types: dict[str, str]):
    import pyarrow as pa

    of = {"string": pa.string(), "int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_()}
    return pa.schema([pa.field(c, of[t], nullable=True) for c, t in types.items()])
