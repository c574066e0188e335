"""A recorded CAN log decoded whole with the shipped DBCs (issue 20), and ``validate`` on
the DBCs written for it.

Each profile's traffic is described by DBCs written from the published tables: ``cia402``
by ``cia402_cst.dbc`` (CiA 301/402 at node ids 1 and 2), ``odrive`` by ODrive's CAN Simple
layout of its firmware (``odrive_cansimple_0_5.dbc`` / ``_0_6``, per axis: node_id << 5 |
cmd), ``wmr`` by ``wmr.dbc``; the simulation-only traffic beside the real-drive profiles
(the simulated localisation node's pose, heartbeat and plant-fault frames) by
``sim_localisation.dbc``. :func:`decode_log` decodes every frame strictly (its id known, its
DLC the message's, every signal decoded; remote frames of known ids counted apart) and
checks the timestamps never go backwards.
"""

from __future__ import annotations

import collections
from pathlib import Path
from typing import Any, Iterable

from wmr_hil.resources import config_path

CIA402_DBC = config_path("can") / "cia402_cst.dbc"
SIM_DBC = config_path("can") / "sim_localisation.dbc"
WMR_DBC = config_path("can") / "wmr.dbc"
#: the message names by which ``validate`` knows each DBC written for a log
_KNOWN = {"TPDO1_1": "CAN database (cia402 CST frames, CiA 301/402, nodes 1 and 2)",
          "HeartbeatLocalisation": "CAN database (the simulated localisation node, node 3)"}


def dbc_problem(path: str | Path) -> str | None:
    """What is wrong with the DBC file at ``path`` read strictly by cantools (None: fine):
    empty, binary, or what the parser says (its line where it says one)."""
    import cantools

    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not raw.strip():
        return "is empty"
    if b"\0" in raw:
        return "is binary, not a DBC (a text file)"
    try:
        cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except Exception as exc:  # noqa: BLE001 - whatever the parser met: bad input
        return f"is not a readable DBC: {type(exc).__name__}: {' '.join(str(exc).split())}"
    return None


def check_dbc(path: Any) -> dict[str, Any] | None:
    """``wmr-hil validate`` on ``cia402_cst.dbc`` or ``sim_localisation.dbc`` (loaded
    strictly: overlapping signals, a signal beyond the DLC are errors); None for any other."""
    import cantools

    from wmr_hil.exceptions import LinkConfigError
    try:
        db = cantools.database.load_file(str(path))
    except Exception:
        return None  # not for us: the wmr check says what is wrong
    names = {m.name for m in db.messages}
    kind = next((k for n, k in _KNOWN.items() if n in names), None)
    if kind is None:
        return None
    try:
        cantools.database.load_file(str(path), strict=True)
    except Exception as exc:
        raise LinkConfigError(f"{path}: {exc}") from exc
    return {"kind": kind, "warnings": [], "lines": [f"{len(db.messages)} messages"]}


def profile_dbcs(profile: str, firmware: str = "0.5", pose_from_can: bool = True) -> list[Path]:
    """The shipped DBCs that describe every frame of a run of ``profile`` (default node ids)."""
    if profile == "wmr":
        return [WMR_DBC]
    if profile == "cia402":
        own = [CIA402_DBC]
    else:  # ODrive's CAN Simple layout of the firmware (the files odrive/proto.py names)
        own = [config_path("can") / f"odrive_cansimple_{firmware.replace('.', '_')}.dbc"]
    return own + ([SIM_DBC] if pose_from_can else [])


def decode_log(path: str | Path, dbcs: Iterable[str | Path], odrive_nodes: Iterable[int] = ()
               ) -> dict[str, Any]:
    """Every frame of the log at ``path`` decoded strictly with ``dbcs``: ``{"frames",
    "per_message": {name: count}, "remote", "undecodable": [(index, id, why)],
    "backwards": [(index, dt_s)]}``. ``odrive_nodes``: ids of ODrive axes, whose frames
    are looked up by their cmd id (node_id << 5 | cmd) in the CAN Simple DBC."""
    import can
    import cantools

    db = cantools.database.Database()
    for p in dbcs:
        db.add_dbc_file(str(p))
    by_id = {m.frame_id: m for m in db.messages}
    axes = set(odrive_nodes)
    per: collections.Counter = collections.Counter()
    bad: list[tuple[int, int, str]] = []
    back: list[tuple[int, float]] = []
    remote = n = 0
    last = None
    with can.LogReader(str(path)) as reader:
        for n, f in enumerate(reader, start=1):
            if last is not None and f.timestamp < last:
                back.append((n, f.timestamp - last))
            last = f.timestamp if last is None else max(last, f.timestamp)
            fid = f.arbitration_id
            m = by_id.get(fid)
            if m is None and (fid >> 5) in axes:
                m = by_id.get(fid & 0x1F)
            if m is None or f.is_extended_id:
                bad.append((n, fid, "no message of the DBCs has this id"))
                continue
            if f.is_remote_frame:
                remote += 1
                per[f"{m.name} (RTR)"] += 1
                continue
            if len(f.data) != m.length:
                bad.append((n, fid, f"{m.name}: DLC {len(f.data)}, the DBC says {m.length}"))
                continue
            try:
                m.decode(bytes(f.data), decode_choices=False)
            except Exception as exc:  # noqa: BLE001 - any decode failure is reported
                bad.append((n, fid, f"{m.name}: {exc}"))
                continue
            per[m.name] += 1
    return {"frames": n, "per_message": dict(per), "remote": remote, "undecodable": bad,
            "backwards": back}
