"""Recording a run as it goes: a CSV time series plus the scenario and config beside it.

``DIR/<name>.csv`` has one row per tick (columns in :data:`COLUMNS`, units in the names)
and, last, the safe stop: zero torque commanded, at the time of the last measurement.
``DIR/<name>.meta.json`` is written when the recording opens, with the whole config
(``status: running``), so a killed run still describes itself; at the end it is completed
with the result, how the run ended and the row count.

Durability: rows are flushed to the operating system (one ``write``; a SIGKILL of the
process then loses nothing of them) when :data:`MAX_LOSS_S` of rows are buffered, judged
three ways: in rows of the control period (at 1 kHz, every 10 rows), in the rows' own
time stamps (the wall clock's on a wall-clock run), and in wall time per row measured at
each flush (a lockstep run slower than real time flushes more often). The check on each
row is a counter and a float comparison.

Formats (``formats``): ``csv`` (the default), ``mcap`` (:mod:`wmr_hil.run.mcap_record`, a
writer the rows fan out to, flushed with the CSV), or both.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from wmr_hil.config.inputs import path_inside, safe_name

#: at most this much of a run's rows is lost to a SIGKILL [s] (simulated and wall time)
MAX_LOSS_S = 0.010
#: recording formats (``--format``); ``both`` is csv and mcap; ``foxglove`` (Foxglove's
#: well-known schemas, :mod:`wmr_hil.run.foxglove`) and ``rosbag2`` (a ROS 2 bag,
#: :mod:`wmr_hil.run.rosbag`) write the CSV too (what ``--plot`` and ``--report`` read)
FORMATS = {"csv": ("csv",), "mcap": ("mcap",), "both": ("csv", "mcap"),
           "foxglove": ("csv", "foxglove"), "rosbag2": ("csv", "rosbag2")}
#: the sink of each format besides csv: (file name suffix, "module:class")
SINKS = {"mcap": (".mcap", "wmr_hil.run.mcap_record:McapSink"),
         "foxglove": (".foxglove.mcap", "wmr_hil.run.foxglove:FoxgloveSink"),
         "rosbag2": (".rosbag2", "wmr_hil.run.rosbag:RosbagSink")}

COLUMNS: tuple[str, ...] = (
    "t_s",
    "ref_x_m", "ref_y_m", "ref_theta_rad", "ref_v_mps", "ref_omega_radps",
    # the measurement as the controller received it (after any sensor or bus fault)
    "x_m", "y_m", "theta_rad",
    "v_mps", "omega_radps", "wheel_left_radps", "wheel_right_radps",
    "v_cmd_mps", "omega_cmd_radps", "v_ref_mps", "omega_ref_radps",
    # torques as commanded, and as applied to the drives (after actuator and bus faults)
    "tau_left_nm", "tau_right_nm", "tau_left_applied_nm", "tau_right_applied_nm",
    "dv_hat_mps", "domega_hat_radps", "dv_true_mps", "domega_true_radps",
    "F_hat_v_mps2", "F_hat_omega_radps2", "lyapunov",
    # what the plant really did (before sensor faults)
    "x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps",
    # plant-side channels as injected
    "delta_mass_kg", "delta_inertia_kgm2", "v_loss_frac", "omega_loss_frac",
    # the pose the controller acted on: the state estimator's, with its variances (now,
    # propagated); without an estimator the measured (or dead-reckoned) pose, variance 0
    "x_hat_m", "y_hat_m", "theta_hat_rad", "var_x_hat_m2", "var_y_hat_m2", "var_theta_hat_rad2",
)
#: column index by name (a writer or reader that needs one column, or a group of them)
COLUMN_INDEX: dict[str, int] = {name: i for i, name in enumerate(COLUMNS)}
#: the columns of the measurement the controller received, in Measurement's field order
MEASURED_COLUMNS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "wheel_left_radps",
                    "wheel_right_radps")
#: the torques as applied to the drives
APPLIED_COLUMNS = ("tau_left_applied_nm", "tau_right_applied_nm")
#: the commanded torques
COMMANDED_COLUMNS = ("tau_left_nm", "tau_right_nm")
#: what the plant really did, in Measurement's field order (x, y, theta, v, omega)
TRUE_COLUMNS = ("x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps")


def column_indices(names: tuple[str, ...]) -> tuple[int, ...]:
    """The indices of ``names`` in :data:`COLUMNS` (computed once by their users)."""
    return tuple(COLUMN_INDEX[n] for n in names)


def estimate_columns(controller: Any) -> Any:
    """A function giving the recording's estimate columns for ``controller`` after its
    tick: the state estimator's pose and variances (fused controllers), else the pose the
    controller used (measured, or dead-reckoned over stale samples) with variance 0."""
    est = getattr(controller, "est", None)
    if est is not None:
        def fused() -> tuple[float, ...]:
            return (controller.x_est, controller.y_est, controller.th_est,
                    *est.pose_variances())
        return fused
    if hasattr(controller, "x_est"):  # a fused controller without one (the ideal oracle)
        return lambda: (controller.x_est, controller.y_est, controller.th_est, 0.0, 0.0, 0.0)

    def measured() -> tuple[float, ...]:
        pose = controller._pose  # the controller's pose in use (wmr_hil/control/controllers.py)
        return (*pose, 0.0, 0.0, 0.0) if pose is not None else (0.0,) * 6
    return measured


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def recording_name(scenario: str, controller: str, plant: str) -> str:
    """``<scenario>_<controller>_<plant>``, each part made safe for a file name."""
    parts = [safe_name(n, w) for n, w in ((scenario, "scenario name"),
                                          (controller, "controller name"), (plant, "plant name"))]
    return safe_name("_".join(parts), "recording name")  # what Recorder makes of it, too


class Recorder:
    """CSV rows plus the meta JSON, in ``directory`` (created), named ``name`` (made safe).

    ``flush_every``: most rows buffered (default: :data:`MAX_LOSS_S` of rows at ``dt_s``,
    10 at 1 kHz); ``max_loss_s``: the time bound (row time stamps and wall time)."""

    def __init__(self, directory: str | Path, name: str, meta: dict[str, Any],
                 flush_every: int | None = None, *, dt_s: float | None = None,
                 max_loss_s: float = MAX_LOSS_S, formats: tuple[str, ...] = ("csv",)):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.name = safe_name(name, "recording name")
        self.csv_path = path_inside(self.dir, f"{self.name}.csv", "recording")
        self.meta_path = path_inside(self.dir, f"{self.name}.meta.json", "recording")
        self.meta = dict(meta)
        self.meta["columns"] = list(COLUMNS)
        self.meta["status"] = "running"
        self.meta["durability"] = {"max_loss_s": max_loss_s}
        self.formats = tuple(formats)
        bad = [f for f in self.formats if f != "csv" and f not in SINKS] or ([] if self.formats else ["none"])
        if bad:
            from wmr_hil.exceptions import ConfigError
            raise ConfigError(f"--format: must be one of {', '.join(FORMATS)}, got {bad[0]!r}")
        self.mcap_path = path_inside(self.dir, f"{self.name}.mcap", "recording") \
            if "mcap" in self.formats else None
        self.sink_paths = {f: path_inside(self.dir, self.name + SINKS[f][0], "recording")
                           for f in self.formats if f in SINKS}
        self.meta["files"] = ([self.csv_path.name] if "csv" in self.formats else []) + \
            [p.name for p in self.sink_paths.values()]
        self._write_meta()
        self._sinks: list[Any] = []
        self._f = None
        if "csv" in self.formats:
            self._f = open(self.csv_path, "w", encoding="utf-8", newline="")
            self._f.write(",".join(COLUMNS) + "\n")
            self._f.flush()
        for fmt, path in self.sink_paths.items():
            import importlib
            mod, cls = SINKS[fmt][1].split(":")
            try:
                self._sinks.append(getattr(importlib.import_module(mod), cls)(path, COLUMNS, self.meta))
            except BaseException:
                for s in self._sinks:
                    s.close(None)
                if self._f is not None:
                    self._f.close()
                raise
        self._buf: list[str] = []
        bound = 1_000_000 if dt_s is None or not dt_s > 0 else max(1, int(max_loss_s / dt_s + 1e-9))
        if dt_s is None and flush_every is None:
            bound = 10
        self._max_every = max(1, min(bound, flush_every if flush_every is not None else bound))
        self._every = self._max_every
        self._span = max_loss_s
        self._loss_ns = max_loss_s * 1e9
        self._flush_at = -math.inf  # the first row goes to disk at once
        self._flushed_ns = time.monotonic_ns()
        self.rows = 0
        self.flushes = 0
        self.final: str | None = None
        self.failure: str | None = None
        self.closed = False

    def add_sink(self, sink: Any) -> None:
        """One more writer the rows fan out to (``write``, ``flush``, ``close(result)``): the
        live view (:mod:`wmr_hil.run.live`)."""
        self._sinks.append(sink)

    def _write_meta(self) -> None:
        tmp = self.meta_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(_jsonable(self.meta), indent=2), encoding="utf-8")
        tmp.replace(self.meta_path)

    def write(self, row: tuple[float, ...]) -> None:
        for s in self._sinks:
            s.write(row)
        buf = self._buf
        buf.append(",".join(map(repr, row)) if self._f is not None else None)
        self.rows += 1
        if len(buf) >= self._every or row[0] >= self._flush_at:
            self._flush_at = row[0] + self._span
            self.flush()

    def due(self, t_s: float) -> None:
        """Wall clock, as a tick begins (before anything of it runs): the buffered rows go
        out when this tick's time reaches their bound, so a stall of the host before the
        tick's own row (a CAN drive thread holding the interpreter) does not lengthen what
        a SIGKILL loses beyond :data:`MAX_LOSS_S`."""
        if t_s >= self._flush_at and self._buf:
            self._flush_at = t_s + self._span
            self.flush()

    def flush(self) -> None:
        buf = self._buf
        n = len(buf)
        f = self._f
        if f is not None:
            if n:
                f.write("\n".join(buf) + "\n")
            f.flush()
        buf.clear()
        for s in self._sinks:
            s.flush()
        self.flushes += 1
        now = time.monotonic_ns()
        if n:  # wall time per row of this batch sets the next batch's size
            per_row = (now - self._flushed_ns) / n
            self._every = max(1, min(self._max_every, int(self._loss_ns // per_row) if per_row > 0
                                     else self._max_every))
        self._flushed_ns = now

    def mark_final(self, reason: str) -> None:
        """The row just written is the safe stop (zero torque); ``reason`` says why it ended."""
        self.final = reason
        self.flush()

    def close(self, result: dict[str, Any] | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.flush()
        finally:
            if self._f is not None:
                self._f.close()
            for s in self._sinks:
                try:
                    s.close(result)
                except Exception as exc:  # the CSV and the meta are still closed
                    self.failure = f"mcap not closed: {type(exc).__name__}: {exc}"
            if result is not None:
                self.meta["result"] = result
                self.meta["status"] = "completed" if result.get("completed") else "stopped"
            else:
                self.meta["status"] = "closed"
            self.meta["rows"] = self.rows
            if self.final is not None:
                self.meta["last_row"] = f"safe stop, zero torque commanded ({self.final})"
            if self.failure is not None:
                self.meta["failure"] = self.failure
            self._write_meta()


def load_recording(path: str | Path) -> tuple[dict[str, Any], dict[str, "Any"]]:
    """Read a recording (the .csv or the .meta.json, or the stem) -> (meta, columns as arrays).

    A missing, unreadable or malformed file is a :class:`~wmr_hil.exceptions.ConfigError`
    naming it (a partial last line, as a SIGKILL can leave, is dropped)."""
    import numpy as np

    from wmr_hil.exceptions import ConfigError
    from wmr_hil.config.inputs import read_text

    p = Path(path)
    stem = p.name
    for suffix in (".meta.json", ".csv"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    base = p.parent / stem
    csv_path = base.with_name(stem + ".csv")
    meta_path = base.with_name(stem + ".meta.json")
    if not csv_path.exists() and not p.exists():
        raise ConfigError(f"recording: file not found: '{csv_path}'")
    text = read_text(csv_path, "recording", max_bytes=None)
    meta: dict[str, Any] = {}
    if meta_path.exists():
        try:
            meta = json.loads(read_text(meta_path, "recording meta"))
        except ValueError as exc:
            raise ConfigError(f"recording meta: '{meta_path}' is not valid JSON: {exc}") from None
        if not isinstance(meta, dict):
            raise ConfigError(f"recording meta: '{meta_path}' must hold a JSON object, got "
                              f"{type(meta).__name__}")
    lines = text.split("\n")
    header = lines[0].strip().split(",")
    if not header or any(not h for h in header) or len(set(header)) != len(header) \
            or "t_s" not in header:
        raise ConfigError(f"recording: '{csv_path}' has no valid header (expected the columns "
                          f"{', '.join(COLUMNS[:3])}, ...; got {lines[0][:80]!r})")
    body = lines[1:]
    if body and not text.endswith("\n"):
        body = body[:-1]  # a partial last line (a killed run)
    rows = [ln.split(",") for ln in body if ln.strip()]
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise ConfigError(f"recording: '{csv_path}': row {i + 1} has {len(r)} values, the "
                              f"header {len(header)}")
    try:
        data = np.array(rows, dtype=float) if rows else np.zeros((0, len(header)))
    except ValueError as exc:
        raise ConfigError(f"recording: '{csv_path}': a row is not numbers: {exc}") from None
    cols = {name: data[:, i] for i, name in enumerate(header)}
    return meta, cols
