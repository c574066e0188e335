"""MCAP recordings (``--record DIR --format mcap|both``): the Recorder's rows as JSON
channels with JSON schemas, written with the ``mcap`` library as the run goes, so
Foxglove and PlotJuggler open them.

One message per channel per row, ``log_time`` = ``publish_time`` = the row's ``t_s`` in
ns (simulation time; the wall clock's in a wall-clock run). Each message carries ``t_s``
and the recording's own column names, units in the names, so the MCAP holds exactly the
CSV's rows (``tests/test_mcap.py`` reads one back with the mcap reader):

- ``/reference``: the reference pose and velocities (``ref_*``);
- ``/pose/measured``: the pose and wheel speeds the controller received;
- ``/pose/true``: what the plant did (``*_true_*``);
- ``/commands``: the outer loop's v, omega commands and the inner loop's references;
- ``/torques``: torques commanded and applied (after actuator and bus faults);
- ``/estimates``: the observer's fault estimates, the i-PID's F_hat, the Lyapunov function,
  the pose the controller acted on (the state estimator's) and its variances;
- ``/faults``: the faults injected (true Delta_v, Delta_omega; the plant channels);
- ``/timing``: ``t_s`` and ``wall_s``, the monotonic wall time since the recording opened;
- ``/other``: any column not listed above (none today).

Metadata records: ``wmr-hil`` (the run's config, as the ``.meta.json``) when it opens,
``result`` (metrics, how it ended, rows) when it closes. Chunks (zstd) are closed and
written whenever the Recorder flushes its CSV rows, so a stopped run keeps what it had.
"""

from __future__ import annotations

import json
import math
import struct
import time
from operator import itemgetter
from pathlib import Path
from typing import Any, Sequence

#: channel -> the recording columns it carries (besides t_s)
CHANNELS: dict[str, tuple[str, ...]] = {
    "/reference": ("ref_x_m", "ref_y_m", "ref_theta_rad", "ref_v_mps", "ref_omega_radps"),
    "/pose/measured": ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps",
                       "wheel_left_radps", "wheel_right_radps"),
    "/pose/true": ("x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps"),
    "/commands": ("v_cmd_mps", "omega_cmd_radps", "v_ref_mps", "omega_ref_radps"),
    "/torques": ("tau_left_nm", "tau_right_nm", "tau_left_applied_nm", "tau_right_applied_nm"),
    "/estimates": ("dv_hat_mps", "domega_hat_radps", "F_hat_v_mps2", "F_hat_omega_radps2",
                   "lyapunov", "x_hat_m", "y_hat_m", "theta_hat_rad", "var_x_hat_m2",
                   "var_y_hat_m2", "var_theta_hat_rad2"),
    "/faults": ("dv_true_mps", "domega_true_radps", "delta_mass_kg", "delta_inertia_kgm2",
                "v_loss_frac", "omega_loss_frac"),
}
TIMING = "/timing"
OTHER = "/other"
_DESCRIPTION = {
    "/reference": "reference trajectory sample", "/pose/measured": "pose and wheel speeds as the controller received them",
    "/pose/true": "pose and velocities the plant really had", "/commands": "outer-loop commands, inner-loop references",
    "/torques": "wheel torques commanded and applied", "/estimates": "fault estimates, F_hat, Lyapunov function, estimated pose and its variances",
    "/faults": "faults injected", TIMING: "row time and wall time", OTHER: "further recording columns",
}


def _schema(channel: str, fields: Sequence[str]) -> bytes:
    props = {f: {"type": "number"} for f in fields}
    return json.dumps({"title": f"wmr_hil{channel.replace('/', '.')}", "type": "object",
                       "description": _DESCRIPTION.get(channel, ""), "properties": props,
                       "required": list(fields)}).encode()


def jsonable(obj: Any) -> Any:
    """JSON-safe: non-finite floats become None, keys str, tuples lists, the unknown its str
    (used by the zenoh telemetry publisher too)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    return obj if isinstance(obj, (str, int, float, bool)) or obj is None else str(obj)


def json_template(fields: Sequence[str]) -> str:
    """A ``%``-template of one JSON object of ``fields`` (the repr of a finite float is
    JSON, so a row of finite values is ``template % values``: the recorders' fast path)."""
    return "{" + ",".join(f'"{f}":%r' for f in fields) + "}"


def json_with_nulls(fields: Sequence[str], vals: Sequence[float]) -> bytes:
    """A row with NaN or inf (a faulted sensor) as JSON: null, as JSON has no such numbers."""
    return json.dumps({f: (v if math.isfinite(v) else None) for f, v in zip(fields, vals)}).encode()


class McapSink:
    """Writes the Recorder's rows (in ``columns`` order) to ``path`` as MCAP."""

    def __init__(self, path: str | Path, columns: Sequence[str], meta: dict[str, Any]):
        try:
            from mcap.writer import CompressionType, Writer
        except ImportError as exc:  # pragma: no cover - the extra is not installed
            from wmr_hil.exceptions import ConfigError
            raise ConfigError(f"--format: MCAP recordings need the mcap package "
                              f"(pip install 'wmr-hil[mcap]'): {exc}") from None
        self.path = Path(path)
        self.columns = tuple(columns)
        idx = {c: i for i, c in enumerate(self.columns)}
        claimed = {c for cols in CHANNELS.values() for c in cols} | {"t_s"}
        layout = {ch: tuple(c for c in cols if c in idx) for ch, cols in CHANNELS.items()}
        other = tuple(c for c in self.columns if c not in claimed)
        if other:
            layout[OTHER] = other
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self._w.start(profile="", library="wmr-hil")
        self._w.add_metadata("wmr-hil", {"meta": json.dumps(jsonable(meta))})
        self._out = []  # (channel id, row indices, "%r" template)
        for ch, cols in layout.items():
            if not cols:
                continue
            fields = ("t_s", *cols)
            sid = self._w.register_schema(name=f"wmr_hil{ch.replace('/', '.')}", encoding="jsonschema",
                                          data=_schema(ch, fields))
            cid = self._w.register_channel(topic=ch, message_encoding="json", schema_id=sid)
            tmpl = json_template(fields)
            self._out.append((cid, itemgetter(idx["t_s"], *(idx[c] for c in cols)), tmpl, fields))
        sid = self._w.register_schema(name="wmr_hil.timing", encoding="jsonschema",
                                      data=_schema(TIMING, ("t_s", "wall_s")))
        self._timing = self._w.register_channel(topic=TIMING, message_encoding="json", schema_id=sid)
        self._t0 = time.monotonic()
        self._it = idx["t_s"]
        self.rows = 0
        self.messages = 0
        self.closed = False

    def write(self, row: Sequence[float]) -> None:
        t = row[self._it]
        ns = max(0, int(round(t * 1e9)))
        seq = self.rows  # the row number: rows of one time stamp stay apart
        self.rows = seq + 1
        add = self._w.add_message
        for cid, get, tmpl, fields in self._out:
            vals = get(row)
            s = sum(vals)
            if s - s == 0.0:  # all finite: repr is JSON
                data = (tmpl % vals).encode()
            else:  # NaN or inf (a faulted sensor)
                data = json_with_nulls(fields, vals)
            add(cid, log_time=ns, data=data, publish_time=ns, sequence=seq)
        add(self._timing, log_time=ns, publish_time=ns, sequence=seq,
            data=('{"t_s":%r,"wall_s":%r}' % (t, time.monotonic() - self._t0)).encode())
        self.messages += len(self._out) + 1

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the operating system."""
        if not self.closed:
            self._w.flush()

    def close(self, result: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            if result is not None:
                self._w.add_metadata("result", {"result": json.dumps(jsonable(result))})
            self._w.finish()
        finally:
            self._f.close()


def _messages(f):
    """(schema, channel, message) of a finished MCAP; of a killed run's (no summary, an open
    last chunk) every message up to where it ends."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader, make_reader

    n = 0
    try:
        for m in make_reader(f).iter_messages(log_time_order=False):
            n += 1
            yield m
        return
    except (McapError, ValueError, EOFError, OSError, struct.error):
        if n:
            raise
    f.seek(0)
    try:
        yield from NonSeekingReader(f).iter_messages(log_time_order=False)
    except (McapError, ValueError, EOFError, OSError, struct.error):  # a killed run's open end
        return


def read_mcap_rows(path: str | Path) -> list[dict[str, float]]:
    """The rows of an MCAP recording, rebuilt from its channels with the mcap reader (one
    dict per row, by the recording's column names; the same rows as the CSV of the same
    run). ``/timing``'s ``wall_s`` is left out: the CSV has no such column. A killed run's
    file (no summary) gives the rows of its complete chunks."""
    rows: dict[int, dict[str, float]] = {}
    with open(path, "rb") as f:
        for _schema_, channel, message in _messages(f):
            if channel.topic == TIMING:
                continue
            rec = rows.setdefault(message.sequence, {})
            for k, v in json.loads(message.data).items():
                rec[k] = math.nan if v is None else v
    return [rows[k] for k in sorted(rows)]
