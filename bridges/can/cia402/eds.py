"""An EDS as input (issue 20): read it without a traceback whatever the file holds, and check
it has every object the ``cia402`` profile uses, with the type and access it needs.

A file that is not an EDS (binary, empty, truncated, no section headers, a bad value) is a
problem naming the file and what the reader said (its line where it says one); an object
missing, of another type, or without the access the profile needs, names the object.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import objects as co

# CiA 301 data type codes (the EDS's DataType), by name
U8, U16, U32, I8, I16, I32 = 0x05, 0x06, 0x07, 0x02, 0x03, 0x04
_TYPE_NAMES = {0x01: "BOOLEAN", I8: "INTEGER8", I16: "INTEGER16", I32: "INTEGER32",
               U8: "UNSIGNED8", U16: "UNSIGNED16", U32: "UNSIGNED32", 0x08: "REAL32"}
_READ = {"ro", "rw", "rwr", "rww", "const"}
_WRITE = {"rw", "wo", "rwr", "rww"}

#: (index, subindex or None for a variable, what it is, data type, access: r / w)
_ALWAYS = [
    (co.DEVICE_TYPE, None, "device type", U32, "r"),
    (co.ERROR_REGISTER, None, "error register", U8, "r"),
    (co.COMM_CYCLE_PERIOD, None, "communication cycle period", U32, "w"),
    (co.PRODUCER_HEARTBEAT, None, "producer heartbeat time", U16, "w"),
    (co.RPDO1_COMM, 1, "RPDO1 COB-ID", U32, "w"), (co.RPDO1_COMM, 2, "RPDO1 transmission type", U8, "w"),
    (co.RPDO1_MAP, 0, "RPDO1 mapped objects", U8, "w"),
    (co.RPDO1_MAP, 1, "RPDO1 mapping 1", U32, "w"), (co.RPDO1_MAP, 2, "RPDO1 mapping 2", U32, "w"),
    (co.TPDO1_COMM, 1, "TPDO1 COB-ID", U32, "w"), (co.TPDO1_COMM, 2, "TPDO1 transmission type", U8, "w"),
    (co.TPDO1_MAP, 0, "TPDO1 mapped objects", U8, "w"),
    (co.TPDO1_MAP, 1, "TPDO1 mapping 1", U32, "w"), (co.TPDO1_MAP, 2, "TPDO1 mapping 2", U32, "w"),
    (co.TPDO1_MAP, 3, "TPDO1 mapping 3", U32, "w"),
    (co.TPDO2_COMM, 1, "TPDO2 COB-ID", U32, "w"),
    (co.CONTROLWORD, None, "controlword", U16, "w"), (co.STATUSWORD, None, "statusword", U16, "r"),
    (co.MODES_OF_OPERATION, None, "modes of operation", I8, "w"),
    (co.MODES_DISPLAY, None, "modes of operation display", I8, "r"),
    (co.VELOCITY_ACTUAL, None, "velocity actual value", I32, "r"),
    (co.TARGET_TORQUE, None, "target torque", I16, "w"),
    (co.MAX_TORQUE, None, "max torque", U16, "r"),
    (co.RATED_TORQUE, None, "motor rated torque", U32, "r"),
    (co.TORQUE_ACTUAL, None, "torque actual value", I16, "r"),
    (co.INTERPOLATION_PERIOD, 1, "interpolation time period value", U8, "w"),
    (co.INTERPOLATION_PERIOD, 2, "interpolation time index", I8, "w"),
    (co.SUPPORTED_MODES, None, "supported drive modes", U32, "r"),
]
_POSITION = [(co.TPDO2_COMM, 2, "TPDO2 transmission type", U8, "w"),
             (co.TPDO2_MAP, 0, "TPDO2 mapped objects", U8, "w"), (co.TPDO2_MAP, 1, "TPDO2 mapping 1", U32, "w"),
             (co.POSITION_ACTUAL, None, "position actual value", I32, "r")]
_SYNC_COUNTER = [(co.SYNC_OVERFLOW, None, "synchronous counter overflow value", U8, "w")]


def read_eds(path: str | Path) -> tuple[Any, str | None]:
    """canopen's object dictionary of ``path``, or None and what is wrong with the file."""
    import canopen

    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    if not raw.strip():
        return None, "is empty"
    if b"\0" in raw:
        return None, "is binary, not an EDS (a text file of [sections])"
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return None, (f"is not UTF-8 text (byte 0x{raw[exc.start]:02X} at offset {exc.start}; "
                      f"the EDS reader takes UTF-8: convert a Latin-1 EDS first)")
    try:
        od = canopen.import_od(str(p))
    except Exception as exc:  # noqa: BLE001 - whatever the reader met: the file is bad input
        text = " ".join(str(exc).split())
        return None, f"is not a readable EDS: {type(exc).__name__}: {text}"
    return od, None


def eds_problems(path: str | Path, *, position: bool = False, sync_counter: bool = False,
                 field: str = "cia402.eds") -> list[str]:
    """Every problem of the EDS at ``path`` for the ``cia402`` profile (empty: fine)."""
    od, why = read_eds(path)
    if od is None:
        return [f"{field}: {path} {why}"]
    need = _ALWAYS + (_POSITION if position else []) + (_SYNC_COUNTER if sync_counter else [])
    out = []
    for index, sub, what, dtype, access in need:
        where = f"0x{index:04X}" + ("" if sub is None else f".{sub}") + f" ({what})"
        try:
            obj = od[index]
            var = obj if sub is None else obj[sub]
        except (KeyError, TypeError, IndexError):
            out.append(f"{field}: {path} lacks object {where}, which the cia402 profile uses")
            continue
        got_type = getattr(var, "data_type", None)
        if got_type != dtype:
            out.append(f"{field}: {path}: object {where} has data type "
                       f"{_TYPE_NAMES.get(got_type, got_type)}, the profile needs {_TYPE_NAMES[dtype]}")
        acc = getattr(var, "access_type", None)
        ok = acc in (_READ if access == "r" else _WRITE)
        if not ok:
            out.append(f"{field}: {path}: object {where} has access {acc!r}, the profile needs it "
                       f"{'readable' if access == 'r' else 'writable'}")
    return out
