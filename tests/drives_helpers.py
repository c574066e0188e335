"""Helpers of the drive-profile tests: link configs varied from the shipped ones, a bus
listener, short runs."""

from __future__ import annotations

import threading
import time
import tomllib
import uuid
from pathlib import Path
from typing import Any

import can

from wmr_hil.bridges.can import CanLink
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR
from wmr_hil.control.params import InitialState, RobotParams

ROBOT, INITIAL, DT = RobotParams(), InitialState(), 1e-3
PROFILES = ("cia402", "odrive")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)


def dump_toml(d: dict[str, Any]) -> str:
    out: list[str] = []

    def table(prefix: str, t: dict[str, Any]) -> None:
        scalars = {k: v for k, v in t.items() if not (isinstance(v, dict) and k in SUBTABLES.get(prefix, ()))}
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
        out.append("")
        for k, v in t.items():
            if isinstance(v, dict) and k in SUBTABLES.get(prefix, ()):
                table(f"{prefix}.{k}" if prefix else k, v)

    SUBTABLES = {"": tuple(k for k, v in d.items() if isinstance(v, dict)), "wheels": ("left", "right")}
    table("", d)
    return "\n".join(out)


def link_config(tmp_path: Path, profile: str, **sections: dict[str, Any]) -> Path:
    """The shipped ``configs/can/<profile>.toml`` with ``sections`` merged in (a key set to
    None is removed), absolute paths, written to ``tmp_path``."""
    d = tomllib.loads((CAN_CONFIG_DIR / f"{profile}.toml").read_text(encoding="utf-8"))
    if "cia402" in d:
        d["cia402"]["eds"] = str((CAN_CONFIG_DIR / d["cia402"]["eds"]).resolve())
    for sec, vals in sections.items():
        node = d
        parts = sec.split(".")
        for p in parts:
            node = node.setdefault(p, {})
        for k, v in vals.items():
            if v is None:
                node.pop(k, None)
            else:
                node[k] = v
    f = tmp_path / f"{profile}_{uuid.uuid4().hex[:6]}.toml"
    f.write_text(dump_toml(d), encoding="utf-8")
    return f


def make_link(tmp_path: Path, profile: str, bus_cfg: dict[str, str] | None = None,
              sections: dict[str, dict[str, Any]] | None = None, **kw: Any) -> CanLink:
    cfg = link_config(tmp_path, profile, **(sections or {}))
    bus_cfg = bus_cfg or {"interface": "virtual", "channel": f"drv-{uuid.uuid4().hex[:8]}"}
    kw.setdefault("plant", "reference")
    return CanLink(ROBOT, INITIAL, DT, link_config=cfg, **bus_cfg, **kw)


class Listener:
    """Another bus object on the same channel, recording every frame in its own thread."""

    def __init__(self, bus_cfg: dict[str, str]):
        self.bus = can.Bus(**bus_cfg)
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            m = self.bus.recv(0.05)
            if m is not None:
                self.frames.append(m)

    def drain(self) -> list[can.Message]:
        """Everything seen once the bus has been quiet for 0.2 s (bounded: 10 s)."""
        end = time.monotonic() + 10.0
        n = -1
        while n != len(self.frames) and time.monotonic() < end:
            n = len(self.frames)
            self._stop.wait(0.2)
        self._stop.set()
        self._thread.join(5.0)
        self.bus.shutdown()
        return list(self.frames)
