"""A campaign's results folder: rows appended as runs finish, and what produced them.

::

    OUT/campaign.toml      the campaign file, byte for byte
    OUT/campaign.json      manifest: name, the file's sha256, the base files' sha256,
                           format, columns, one entry per session (start, end, cluster, counts)
    OUT/versions.json      package versions: this process, and the scheduler's and workers'
    OUT/rows/part-SSS-NNNNN.parquet   (format "parquet") rows, a part file per flush
    OUT/runs.csv                      (format "csv") rows, one line per run, flushed per run

Parquet parts are written whole (to a temporary name, then renamed), at most
``flush_s`` apart while runs finish and at every stop, so a reader never sees half a part
and a hard kill loses at most the rows of the last ``flush_s``; ``--resume`` runs those
again. A row is never rewritten: the results of a session are only ever added to.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError
from wmr_hil.campaign.schema import EXTRA, STATUS_COLUMNS, arrow_schema, conform, row_columns  # noqa: F401
from wmr_hil.campaign.task import TIMING_COLUMNS

MANIFEST, CAMPAIGN_COPY, VERSIONS = "campaign.json", "campaign.toml", "versions.json"
ROWS_DIR, ROWS_CSV = "rows", "runs.csv"
PACKAGES = ("wmr-hil", "numpy", "pydantic", "fmpy", "matplotlib", "dask", "distributed",
            "pyarrow", "tqdm", "cloudpickle", "tornado", "msgpack", "bokeh")


def package_versions() -> dict[str, Any]:
    out: dict[str, Any] = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _write_json(path: Path, doc: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _table(rows: list[dict[str, Any]], columns: list[str], types: dict[str, str] | None = None):
    """A part file's table: with the declared ``types`` (every part the same schema), or,
    for a folder begun before the schema was declared, each column's type from its values."""
    import pyarrow as pa

    if types is not None:
        schema = arrow_schema(types)
        rows = [conform(r, types) for r in rows]
        return pa.Table.from_arrays([pa.array([r[c] for r in rows], f.type) for c, f in zip(types, schema)],
                                    schema=schema)

    cols = list(columns) + [k for r in rows for k in r if k not in columns]
    cols = list(dict.fromkeys(cols))
    arrays = []
    for c in cols:
        vals = [r.get(c) for r in rows]
        try:
            arrays.append(pa.array(vals))
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types: keep them as text
            arrays.append(pa.array([None if x is None else str(x) for x in vals], pa.string()))
    return pa.Table.from_arrays(arrays, names=cols)


_CONVERT = {"int64": int, "float64": float, "bool": lambda t: t == "True", "string": str}


def _parse(text: str, kind: str | None = None) -> Any:
    if text == "":
        return None
    if kind is not None:
        return _CONVERT[kind](text)
    if text in ("True", "False"):
        return text == "True"
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def read_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every row in a results folder, in the order written (the last row of a run id wins),
    as the runs returned them (values kept in ``extra_json`` put back in their columns)."""
    out = Path(out)
    rows: list[dict[str, Any]] = []
    parts = sorted((out / ROWS_DIR).glob("part-*.parquet")) if (out / ROWS_DIR).is_dir() else []
    if parts:
        import pyarrow.parquet as pq

        for part in parts:
            rows += pq.read_table(part).to_pylist()
    if (out / ROWS_CSV).is_file():
        with open(out / ROWS_CSV, newline="", encoding="utf-8") as f:
            text = f.read()
        if not text.endswith("\n"):  # a line cut short by a hard kill is not a row
            text = text[:text.rfind("\n") + 1]
        types = _declared_types(out)
        rows += [{k: _parse(v, types.get(k)) for k, v in r.items()}
                 for r in csv.DictReader(io.StringIO(text, newline=""))
                 if None not in r.values() and None not in r]
    by_id: dict[str, dict[str, Any]] = {}
    for r in rows:
        extra = r.pop(EXTRA, None)  # what did not fit the declared columns: back as it was
        if extra:
            r.update(json.loads(extra))
        by_id.pop(r["run_id"], None)
        by_id[r["run_id"]] = r
    return list(by_id.values())


def _declared_types(out: Path) -> dict[str, str]:
    try:
        return read_manifest(out).get("types") or {}
    except ConfigError:
        return {}


def read_manifest(out: str | Path) -> dict[str, Any]:
    p = Path(out) / MANIFEST
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{str(out)!r}: not a campaign results folder (no {MANIFEST})") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON: {exc}") from None


def _drop_partial_line(path: Path) -> None:
    with open(path, "rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


class ResultStore:
    """The results folder of one campaign, opened for a session (a first run or a resume)."""

    def __init__(self, out: str | Path, campaign: Any, fmt: str | None = None, resume: bool = False,
                 flush_s: float = 2.0, flush_rows: int = 500):
        self.out = Path(out)
        self.campaign = campaign
        self.flush_s = flush_s
        self.flush_rows = flush_rows
        self._buf: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()
        self._seq = 0
        self._csv = None
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out: {str(self.out)!r} is a file, expected a folder")
        if (self.out / MANIFEST).exists():
            self.manifest = read_manifest(self.out)
            if not resume:
                raise ConfigError(
                    f"--out: {str(self.out)!r} already holds results of campaign "
                    f"{self.manifest.get('name')!r}; add --resume to run only what is missing, "
                    "or choose another folder")
            self._check_same(fmt)
        else:
            if self.out.exists() and any(self.out.iterdir()):
                raise ConfigError(f"--out: {str(self.out)!r} is a folder with other files in it "
                                  "and no campaign results; choose an empty or new folder")
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / CAMPAIGN_COPY).write_text(campaign.text, encoding="utf-8")
            self.manifest = {
                "name": campaign.name, "campaign_file": str(campaign.path),
                "campaign_sha256": campaign.sha256, "base_files": campaign.base_files,
                "format": fmt or campaign.spec.campaign.format, "runs": len(campaign.variants),
                "columns": list(campaign.types), "types": campaign.types,
                "parameters": campaign.columns,
                "swept": campaign.swept, "metrics": campaign.metrics,
                "timing_columns": list(TIMING_COLUMNS), "report": campaign.spec.report.model_dump(),
                "created": _now(), "sessions": [],
            }
        self.format = self.manifest["format"]
        self.columns = self.manifest["columns"]
        #: the declared column types (None: a folder begun before they were declared)
        self.types = self.manifest.get("types")
        self.session = len(self.manifest["sessions"])
        self.manifest["sessions"].append({"started": _now(), "versions": package_versions()})
        _write_json(self.out / MANIFEST, self.manifest)
        self.record_versions(None)
        if self.format == "csv":
            new = not (self.out / ROWS_CSV).exists()
            if not new:  # a line a hard kill cut short goes: the run has no row, it runs again
                _drop_partial_line(self.out / ROWS_CSV)
            self._csv_file = open(self.out / ROWS_CSV, "a", newline="", encoding="utf-8")
            self._csv = csv.DictWriter(self._csv_file, fieldnames=self.columns, extrasaction="ignore",
                                       restval="")
            if new:
                self._csv.writeheader()
                self._csv_file.flush()
        else:
            (self.out / ROWS_DIR).mkdir(exist_ok=True)
            for tmp in (self.out / ROWS_DIR).glob("*.tmp"):  # a part a hard kill left unfinished
                tmp.unlink()

    def _check_same(self, fmt: str | None) -> None:
        m, c = self.manifest, self.campaign
        if m.get("campaign_sha256") != c.sha256:
            raise ConfigError(
                f"--resume: {str(self.out)!r} holds campaign {m.get('name')!r} from another campaign "
                f"file (sha256 {str(m.get('campaign_sha256'))[:12]}, this one {c.sha256[:12]}); "
                f"the original is {self.out / CAMPAIGN_COPY}")
        for f, sha in m.get("base_files", {}).items():
            if c.base_files.get(f) != sha:
                raise ConfigError(f"--resume: {f} changed since the campaign started "
                                  "(its rows would not be comparable); restore it or start a new --out")
        if fmt is not None and fmt != m["format"]:
            raise ConfigError(f"--format: {fmt!r}, but {str(self.out)!r} holds {m['format']!r} results")

    def record_versions(self, cluster: dict[str, Any] | None) -> None:
        doc = {"client": package_versions()}
        if cluster is not None:
            doc["cluster"] = cluster
        _write_json(self.out / VERSIONS, doc)

    def note(self, **info: Any) -> None:
        """Add to this session's entry in the manifest (cluster address, counts...)."""
        self.manifest["sessions"][self.session].update(info)
        _write_json(self.out / MANIFEST, self.manifest)

    def done_ids(self) -> set[str]:
        return {r["run_id"] for r in read_rows(self.out)}

    def append(self, row: dict[str, Any]) -> None:
        if self._csv is not None:
            self._csv.writerow(conform(row, self.types) if self.types else row)
            self._csv_file.flush()
            return
        self._buf.append(row)
        if len(self._buf) >= self.flush_rows or time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        if not self._buf:
            return
        import pyarrow.parquet as pq

        rows, self._buf = self._buf, []
        name = f"part-{self.session:03d}-{self._seq:05d}.parquet"
        self._seq += 1
        tmp = self.out / ROWS_DIR / (name + ".tmp")
        pq.write_table(_table(rows, self.columns, self.types), tmp)
        os.replace(tmp, self.out / ROWS_DIR / name)

    def close(self, **summary: Any) -> None:
        try:
            self.flush()
        finally:
            if self._csv is not None:
                self._csv_file.close()
                self._csv = None
            self.note(finished=_now(), **summary)
