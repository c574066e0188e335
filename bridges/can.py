"""The ``can`` link: the controller and a two-wheel motor-driver node on a CAN bus.

Both ends of one protocol (``configs/can/wmr.dbc``, all encoding and decoding through
cantools), over any python-can interface:

- :class:`CanLink` is the controller end (the :class:`~wmr_hil.link.Link` the loop uses);
- :class:`CanDriveNode` is the plant end: a simulated motor-driver node that serves a
  plant link (the plant FMU through :class:`bridges.fmu.FmuLink`, or the pure-Python
  reference plant) on the bus, as a thread (``start_thread``) or as its own process
  (``python -m bridges.can node ...`` / ``wmr-hil bridge can ...``).

One control cycle (both modes; CANopen's cyclic synchronous torque mode does it so)::

    controller: [PlantFaultMass] [PlantFaultLoss] TorqueCmd SYNC(c)
    drive node:  steps its plant, then WheelFbLeft(c) WheelFbRight(c) PoseXY PoseTheta(c)

In ``lockstep`` the node steps by the ``dt`` it was started with and :meth:`CanLink.exchange`
waits for the answer carrying ``c`` (deterministic, virtual time). In ``wall`` the node steps
by its own clock's elapsed time and ``exchange`` sends the cycle and returns the freshest
complete measurement at once (a receive thread assembles the answers).

Bad frames (unknown ids, wrong length, undecodable or out-of-range payloads) are counted and
ignored; error frames and bus-off stop the run with :class:`LinkOperationError`; a node
that stops answering raises :class:`LinkTimeoutError` (lockstep) or goes stale (wall).
See ``docs/can.md``.
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
import warnings
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import can
import cantools

from wmr_hil.exceptions import (
    ConfigError,
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
)
from wmr_hil.link import Link
from wmr_hil.params import InitialState, RobotParams
from wmr_hil.resources import config_path
from wmr_hil.signals import PLANT_CHANNELS, Measurement

log = logging.getLogger(__name__)

CAN_CONFIG_DIR = config_path("can")
DEFAULT_CONFIG = CAN_CONFIG_DIR / "can.toml"
DEFAULT_DBC = CAN_CONFIG_DIR / "wmr.dbc"

#: never: python-can's udp_multicast leaves the loopback (house rule)
FORBIDDEN_INTERFACES = ("udp_multicast",)

# NodeCommand.command, HeartbeatDrive.nmt_state (CANopen NMT state values)
CMD_START, CMD_STOP = 1, 2
NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 4, 5, 127
MODE_CODE = {"lockstep": 0, "wall": 1}
# HeartbeatDrive.fault_flags
FAULT_PLANT, FAULT_ERROR_FRAME, FAULT_BAD_FRAME, FAULT_SYNC_GAP = 1, 2, 4, 8

#: the frames of one control cycle, in the order they are sent
CYCLE_TX = ("TorqueCmd", "SYNC")
CYCLE_RX = ("WheelFbLeft", "WheelFbRight", "PoseXY", "PoseTheta")
PLANT_FAULT_FRAMES = {"PlantFaultMass": ("delta_mass_kg", "delta_inertia_kgm2"),
                      "PlantFaultLoss": ("v_loss_frac", "omega_loss_frac")}
#: messages whose frame id is function code | node id, and whose node
NODE_OF = {"TorqueCmd": "drive", "PlantFaultMass": "drive", "PlantFaultLoss": "drive",
           "WheelFbLeft": "drive", "WheelFbRight": "drive", "NodeCommand": "drive",
           "HeartbeatDrive": "drive", "PoseXY": "localisation", "PoseTheta": "localisation"}
DBC_NODE_IDS = {"drive": 1, "localisation": 2}

# linux/can/error.h error classes, carried in an error frame's id
_ERROR_CLASSES = ((0x001, "TX timeout"), (0x002, "lost arbitration"),
                  (0x004, "controller problem"), (0x008, "protocol violation"),
                  (0x010, "transceiver status"), (0x020, "no ACK on transmission"),
                  (0x040, "bus-off"), (0x080, "bus error"), (0x100, "controller restarted"))


# -- settings -------------------------------------------------------------------------------

@dataclass(frozen=True)
class CanSettings:
    """Everything ``configs/can/can.toml`` sets; units in the names."""

    interface: str = "virtual"
    channel: str = "vcan0"
    bitrate: int = 1_000_000
    dbc: str = str(DEFAULT_DBC)
    drive_node_id: int = 1
    localisation_node_id: int = 2
    mode: str = "lockstep"
    node: str = "thread"
    plant: str = "fmu"
    response_timeout_s: float = 1.0
    start_timeout_s: float = 20.0
    stale_after_s: float = 0.005
    state_check_every: int = 100
    load_warn: float = 0.70
    load_refuse: float = 1.00
    latency_samples: int = 65536
    heartbeat_hz: float = 10.0
    counts_per_rev: int = 4096
    max_wall_step_s: float = 0.05


#: can.toml section.key -> CanSettings field
_TOML_KEYS = {
    ("bus", "interface"): "interface", ("bus", "channel"): "channel",
    ("bus", "bitrate"): "bitrate", ("bus", "dbc"): "dbc",
    ("nodes", "drive"): "drive_node_id", ("nodes", "localisation"): "localisation_node_id",
    **{("link", k): k for k in ("mode", "node", "plant", "response_timeout_s", "start_timeout_s",
                                "stale_after_s", "state_check_every", "load_warn", "load_refuse",
                                "latency_samples")},
    **{("node", k): k for k in ("heartbeat_hz", "counts_per_rev", "max_wall_step_s")},
}
_FIELD_WHERE = {v: f"{s}.{k}" for (s, k), v in _TOML_KEYS.items()}
_CHOICES = {"mode": ("lockstep", "wall"), "node": ("thread", "process", "external"),
            "plant": ("fmu", "reference")}


def load_settings(path: str | Path | None = None, **overrides: Any) -> CanSettings:
    """Read ``can.toml`` (default: ``configs/can/can.toml``), apply the non-None overrides,
    validate; every problem is reported at once (:class:`ConfigError`)."""
    src = Path(path) if path is not None else DEFAULT_CONFIG
    problems: list[str] = []
    values: dict[str, Any] = {}
    try:
        raw = tomllib.loads(src.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read CAN settings: {exc}", source=str(src)) from exc
    for section, table in raw.items():
        if not isinstance(table, dict):
            problems.append(f"{section}: expected a table, got {table!r}")
            continue
        for key, val in table.items():
            name = _TOML_KEYS.get((section, key))
            if name is None:
                known = ", ".join(f"{s}.{k}" for s, k in _TOML_KEYS)
                problems.append(f"{section}.{key}: unknown key; known keys are: {known}")
            else:
                values[name] = val
    if "dbc" in values and not Path(values["dbc"]).is_absolute():
        values["dbc"] = str((src.parent / values["dbc"]).resolve())
    for k, v in overrides.items():
        if v is not None:
            values[k] = v
    types = {f.name: f.type for f in fields(CanSettings)}
    clean: dict[str, Any] = {}
    for name, val in values.items():
        where = _FIELD_WHERE.get(name, name)
        t = types[name]
        if t == "str":
            if isinstance(val, Path):
                val = str(val)
            if not isinstance(val, str) or not val:
                problems.append(f"{where}: expected a non-empty string, got {val!r}")
                continue
        elif t == "int":
            if isinstance(val, bool) or not isinstance(val, int):
                problems.append(f"{where}: expected an integer, got {val!r}")
                continue
        elif t == "float":
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                problems.append(f"{where}: expected a finite number, got {val!r}")
                continue
            val = float(val)
        clean[name] = val
    s = replace(CanSettings(), **clean)
    # bounds, once the types are right
    def need(field: str, ok: bool, what: str) -> None:
        if field in clean or field not in values:
            if not ok:
                problems.append(f"{_FIELD_WHERE.get(field, field)}: {what}, got {getattr(s, field)!r}")
    need("interface", s.interface not in FORBIDDEN_INTERFACES,
         "python-can's udp_multicast is not allowed (loopback only); use virtual or socketcan")
    for f, choices in _CHOICES.items():
        need(f, getattr(s, f) in choices, f"must be one of {', '.join(choices)}")
    need("bitrate", 10_000 <= s.bitrate <= 1_000_000, "must be 10000..1000000 bit/s (classic CAN)")
    for f in ("drive_node_id", "localisation_node_id"):
        need(f, 1 <= getattr(s, f) <= 127, "must be a node id 1..127")
    if s.drive_node_id == s.localisation_node_id:
        problems.append(f"nodes.localisation: must differ from nodes.drive, both are {s.drive_node_id}")
    for f in ("response_timeout_s", "start_timeout_s", "stale_after_s", "heartbeat_hz",
              "max_wall_step_s", "load_warn", "load_refuse"):
        need(f, getattr(s, f) > 0, "must be > 0")
    for f in ("state_check_every", "latency_samples", "counts_per_rev"):
        need(f, getattr(s, f) >= 1, "must be >= 1")
    need("counts_per_rev", s.counts_per_rev <= 32768, "must be <= 32768 (a 16-bit encoder count)")
    need("load_warn", s.load_warn <= s.load_refuse, f"must be <= link.load_refuse ({s.load_refuse})")
    if not Path(s.dbc).is_file():
        problems.append(f"bus.dbc: no such file {s.dbc!r}")
    if problems:
        raise ConfigError(problems, source=str(src))
    return s


# -- the protocol -----------------------------------------------------------------------------

class Protocol:
    """The DBC, with frame ids remapped to the configured node ids; Message objects fetched once.

    A node-scoped frame id is ``(dbc_id & 0x780) | node_id`` (CANopen: 4-bit function
    code, 7-bit node id); SYNC keeps its id.
    """

    def __init__(self, dbc: str | Path = DEFAULT_DBC, drive_node_id: int = 1,
                 localisation_node_id: int = 2):
        try:
            self.db = cantools.database.load_file(str(dbc))
        except Exception as exc:
            raise LinkInitializationError(f"bus.dbc: cannot load {dbc}: {exc}") from exc
        self.node_ids = {"drive": drive_node_id, "localisation": localisation_node_id}
        needed = ("SYNC", *CYCLE_TX[:1], *CYCLE_RX, *PLANT_FAULT_FRAMES, "NodeCommand", "HeartbeatDrive")
        missing = [n for n in needed if n not in {m.name for m in self.db.messages}]
        if missing:
            raise LinkInitializationError(f"bus.dbc: {dbc} lacks message(s) {', '.join(missing)}")
        self.msg: dict[str, cantools.database.Message] = {n: self.db.get_message_by_name(n) for n in needed}
        self.frame_id: dict[str, int] = {}
        for n, m in self.msg.items():
            node = NODE_OF.get(n)
            fid = m.frame_id if node is None else (m.frame_id & 0x780) | self.node_ids[node]
            self.frame_id[n] = fid
        dup = collections.Counter(self.frame_id.values())
        clash = sorted(n for n, f in self.frame_id.items() if dup[f] > 1)
        if clash:
            raise LinkInitializationError(
                f"nodes: the node ids {self.node_ids} give frames {', '.join(clash)} the same id")
        self.name_of = {f: n for n, f in self.frame_id.items()}
        #: per message: (name, minimum, maximum) of every signal with bounds
        self.bounds = {n: tuple((s.name, s.minimum, s.maximum) for s in m.signals
                                if s.minimum is not None and s.maximum is not None)
                       for n, m in self.msg.items()}

    def length(self, name: str) -> int:
        return self.msg[name].length

    def frame(self, name: str, data: Mapping[str, float]) -> can.Message:
        """An outgoing frame, encoded by cantools (strict: values within the DBC's bounds)."""
        return can.Message(arbitration_id=self.frame_id[name], is_extended_id=False,
                           data=self.msg[name].encode(dict(data)), is_rx=False)

    def decode(self, frame_id: int, data: bytes) -> tuple[str, dict[str, Any]]:
        """Decode a frame by its (remapped) id; raises ``KeyError`` for an unknown id."""
        name = self.name_of[frame_id]
        return name, self.msg[name].decode(bytes(data), decode_choices=False)


# -- bus load -----------------------------------------------------------------------------------

def frame_bits_worst_case(dlc: int) -> int:
    """Worst-case bits on the wire of one classic CAN data frame with an 11-bit id.

    ``47 + 8 dlc`` bits of frame (SOF, id, control, data, CRC, delimiters, ACK, EOF, and
    the 3-bit interframe space) plus the worst-case stuff bits ``floor((34 + 8 dlc - 1)/4)``
    over the 34 + 8 dlc stuffable bits: Davis, Burns, Bril, Lukkien, "Controller Area
    Network (CAN) schedulability analysis: Refuted, revisited and revised", Real-Time
    Systems 35(3), 2007, sec. 3 (g = 34 for 11-bit ids). 8 bytes -> 135 bits.
    """
    if not 0 <= dlc <= 8:
        raise ValueError(f"dlc: must be 0..8 for classic CAN, got {dlc!r}")
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def schedule_load(protocol: Protocol, rate_hz: float, bitrate_bps: int,
                  heartbeat_hz: float = 10.0, warn: float = 0.70, refuse: float = 1.00) -> dict[str, Any]:
    """The load the control schedule puts on the bus, worst-case stuffing.

    Per tick: TorqueCmd, SYNC and the four feedback frames; the drive heartbeat at
    ``heartbeat_hz``. Plant-fault frames are sent only when a value changes (a simulated
    node only): ``load_with_plant_faults`` is the worst case of both every tick. The
    verdict (``status``: ok / warn / refuse) is on the nominal ``load``.
    """
    per_tick = [(n, protocol.length(n), frame_bits_worst_case(protocol.length(n)))
                for n in (*CYCLE_TX, *CYCLE_RX)]
    pf = [(n, protocol.length(n), frame_bits_worst_case(protocol.length(n))) for n in PLANT_FAULT_FRAMES]
    hb_bits = frame_bits_worst_case(protocol.length("HeartbeatDrive"))
    bits_tick = sum(b for _, _, b in per_tick)
    bits_s = bits_tick * rate_hz + hb_bits * heartbeat_hz
    pf_bits_s = sum(b for _, _, b in pf) * rate_hz
    load = bits_s / bitrate_bps
    status = "refuse" if load > refuse else "warn" if load > warn else "ok"
    return {
        "rate_hz": rate_hz, "bitrate_bps": bitrate_bps,
        "frames_per_tick": [{"name": n, "dlc": d, "bits_worst_case": b} for n, d, b in per_tick],
        "bits_per_tick": bits_tick,
        "heartbeat": {"name": "HeartbeatDrive", "hz": heartbeat_hz, "bits_worst_case": hb_bits},
        "bits_per_s": bits_s, "load": load, "load_percent": 100.0 * load,
        "plant_fault_frames": [{"name": n, "dlc": d, "bits_worst_case": b} for n, d, b in pf],
        "load_with_plant_faults": (bits_s + pf_bits_s) / bitrate_bps,
        "warn_above": warn, "refuse_above": refuse, "status": status,
    }


def _load_text(d: dict[str, Any]) -> str:
    return (f"{d['bits_per_tick']} bit/tick x {d['rate_hz']:g} Hz + heartbeat = "
            f"{d['bits_per_s']:.0f} bit/s on {d['bitrate_bps']} bit/s: {d['load_percent']:.1f} % "
            f"(worst-case stuffing; {100 * d['load_with_plant_faults']:.1f} % with plant-fault "
            f"frames every tick)")


# -- helpers ------------------------------------------------------------------------------------

def describe_error_frame(msg: can.Message) -> str:
    classes = [name for bit, name in _ERROR_CLASSES if msg.arbitration_id & bit]
    what = ", ".join(classes) if classes else "unspecified class"
    return f"CAN error frame received ({what}; id 0x{msg.arbitration_id:X}, data {msg.data.hex() or '-'})"


class FaultInjectingBus:
    """A python-can bus wrapper at the bus interface: the fault layer's faults on frames.

    CAN-only faults, in the FMI-LS-BUS CAN operations' vocabulary:

    - ``error_frame`` (Bus Error): the next receive returns an error frame (bus error,
      protocol violation), as a controller reports one on a real bus;
    - ``bus_off`` (Status: bus-off): from then on the state is ``BusState.ERROR``, the next
      receive returns a bus-off error frame and sending fails.

    Frame faults (wall-clock runs; see :meth:`CanLink.install_frame_faults`), each frame
    in each direction decided by its own seeded stream, inside the fault's window of the
    loop's time ``fault_time_s``:

    - ``loss`` / ``burst_loss``: the frame is not delivered (received) or not sent;
    - ``corruption``: the frame fails its CRC and is discarded by the controller (counted
      as ``crc_errors``; classic CAN would also flag an error frame, which here would stop
      the run: the discard alone is what a corrupted frame costs the data stream);
    - ``delay``: the frame arrives ``delay_s`` late (received) or leaves late (sent);
    - ``reorder``: a received frame is held back and delivered after the next one.

    Everything else is delegated to the wrapped bus.
    """

    def __init__(self, bus: can.BusABC):
        self._bus = bus
        self._pending: collections.deque[can.Message] = collections.deque()
        self._off = False
        self.injected: list[str] = []
        self.fault_time_s = 0.0
        self._rx_faults: list[Any] = []
        self._tx_faults: list[Any] = []
        self._rx_delayed: collections.deque = collections.deque()  # (due_ns, msg)
        self._tx_delayed: collections.deque = collections.deque()
        self._held: can.Message | None = None
        self.frame_counts = collections.Counter()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

    def inject(self, kind: str) -> None:
        if kind == "error_frame":
            err_id = 0x080 | 0x008
        elif kind == "bus_off":
            err_id = 0x040
            self._off = True
        else:
            raise ValueError(f"can fault: unknown kind '{kind}'; expected error_frame or bus_off")
        self.injected.append(kind)
        self._pending.append(can.Message(arbitration_id=err_id, is_error_frame=True,
                                         data=bytes(8), timestamp=time.time()))

    def set_frame_faults(self, rx: list[Any], tx: list[Any]) -> None:
        """``rx``/``tx``: the fault layer's per-direction fault states (wmr_hil.faults)."""
        self._rx_faults, self._tx_faults = rx, tx

    def _verdict(self, faults: list[Any], direction: str) -> tuple[str, float]:
        """What happens to the next frame: ("pass"|"drop"|"delay"|"hold", delay_s)."""
        t = self.fault_time_s
        for f in faults:
            if not (f.a <= t < f.b):
                continue
            k = f.kind
            if k in ("loss", "burst_loss", "corruption") and f.lost():
                self.frame_counts[f"{direction}_{'crc_errors' if k == 'corruption' else k}"] += 1
                return "drop", 0.0
            if k == "delay":
                return "delay", f.spec.delay_s
            if k == "reorder" and f.rng.random() < f.p:
                return "hold", 0.0
        return "pass", 0.0

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._pending:
            return self._pending.popleft()
        if not self._rx_faults:
            return self._bus.recv(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic_ns()
            if self._rx_delayed and self._rx_delayed[0][0] <= now:
                return self._rx_delayed.popleft()[1]
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            if self._rx_delayed:
                due = (self._rx_delayed[0][0] - now) * 1e-9
                wait = due if wait is None else min(wait, due)
            f = self._bus.recv(wait)
            if f is None:
                if self._rx_delayed and self._rx_delayed[0][0] <= time.monotonic_ns():
                    continue
                if self._held is not None and (deadline is None or time.monotonic() >= deadline):
                    held, self._held = self._held, None  # nothing overtook it: deliver it now
                    return held
                if deadline is None or time.monotonic() < deadline:
                    continue
                return None
            if f.is_error_frame:
                return f
            verdict, delay = self._verdict(self._rx_faults, "rx")
            if verdict == "drop":
                continue
            if verdict == "delay":
                self._rx_delayed.append((time.monotonic_ns() + int(delay * 1e9), f))
                continue
            if verdict == "hold" and self._held is None:
                self._held = f
                self.frame_counts["rx_reordered"] += 1
                continue
            if self._held is not None:  # the newer frame overtakes the held one
                held, self._held = self._held, None
                self._pending.append(held)
            return f

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._off:
            raise can.CanOperationError("bus-off: the controller does not transmit")
        if self._tx_faults:
            now = time.monotonic_ns()
            while self._tx_delayed and self._tx_delayed[0][0] <= now:
                self._bus.send(self._tx_delayed.popleft()[1], timeout)
            verdict, delay = self._verdict(self._tx_faults, "tx")
            if verdict == "drop":
                return
            if verdict == "delay":
                self._tx_delayed.append((now + int(delay * 1e9), msg))
                return
        self._bus.send(msg, timeout)

    @property
    def state(self) -> can.BusState:
        return can.BusState.ERROR if self._off else self._bus.state

    def shutdown(self) -> None:
        self._bus.shutdown()


def open_bus(interface: str, channel: str, bitrate: int | None = None, **extra: Any) -> can.BusABC:
    """``can.Bus`` with our errors. The bitrate is passed only where the interface sets it."""
    if interface in FORBIDDEN_INTERFACES:
        raise LinkInitializationError(
            f"bus.interface: '{interface}' is not allowed (loopback only); use virtual or socketcan")
    kw: dict[str, Any] = dict(interface=interface, channel=channel, **extra)
    if bitrate and interface not in ("virtual", "socketcan"):
        kw["bitrate"] = bitrate
    try:
        return can.Bus(**kw)
    except Exception as exc:  # interfaces raise CanError, OSError, ValueError, ImportError...
        raise LinkInitializationError(
            f"bus: cannot open interface '{interface}' channel '{channel}': {exc}") from exc


def channel_mask(channels: frozenset[str] | set[str]) -> int:
    return sum(1 << i for i, c in enumerate(PLANT_CHANNELS) if c in channels)


def channels_of(mask: int) -> frozenset[str]:
    return frozenset(c for i, c in enumerate(PLANT_CHANNELS) if mask >> i & 1)


def make_plant_factory(plant: str, robot: RobotParams, initial: InitialState,
                       plant_config: Any = None, rk4_step_s: float = 1e-3) -> Callable[[], Link]:
    """A factory of the plant link a node serves: ``fmu`` (bridges.fmu) or ``reference``."""
    if plant == "reference":
        from wmr_hil.plant import ReferencePlantLink
        return lambda: ReferencePlantLink(robot, initial, rk4_step_s)
    if plant == "fmu":
        from .fmu import FmuLink
        return lambda: FmuLink(robot, initial, plant_config=plant_config, rk4_step_s=rk4_step_s)
    raise LinkInitializationError(f"link.plant: must be one of fmu, reference, got {plant!r}")


class _FrameLog:
    """Every frame, both ways, through a python-can writer chosen by suffix (.blf .asc .log)."""

    SUFFIXES = (".blf", ".asc", ".log")

    def __init__(self, path: str | Path, channel: Any):
        p = Path(path)
        if p.suffix.lower() not in self.SUFFIXES:
            raise LinkInitializationError(
                f"log_file: must end in {', '.join(self.SUFFIXES)}, got {str(path)!r}")
        try:
            self.writer = can.Logger(str(p))
        except Exception as exc:
            raise LinkInitializationError(f"log_file: cannot open {str(path)!r}: {exc}") from exc
        if p.suffix.lower() == ".blf":
            # BLF stores a 16-bit channel number, which python-can takes from the channel
            # name's trailing digits ('test-<uuid>' may end in a huge one): number it 1
            from can.util import channel2int
            n = channel2int(channel)
            channel = n if n is not None and 0 <= n <= 0xFFFF else 1
        self.channel = channel
        self.lock = threading.Lock()

    def tx(self, msg: can.Message) -> None:
        msg.timestamp = time.time()
        msg.is_rx = False
        msg.channel = self.channel
        with self.lock:
            self.writer.on_message_received(msg)

    def rx(self, msg: can.Message) -> None:
        msg.channel = self.channel
        with self.lock:
            self.writer.on_message_received(msg)

    def close(self) -> None:
        with self.lock:
            self.writer.stop()


# -- the plant end ------------------------------------------------------------------------------

class CanDriveNode:
    """A simulated two-wheel motor-driver node (and localisation) serving a plant link.

    Latches TorqueCmd, honours the plant-fault frames, and on every SYNC steps its plant
    (lockstep: by the commanded dt; wall: by the time since its last step on its own
    ``perf_counter_ns`` clock, at most ``max_wall_step_s``) and answers with the four
    feedback frames carrying the SYNC counter. Sends HeartbeatDrive at ``heartbeat_hz``
    and at once after a NodeCommand. Bad frames are counted, never fatal.
    """

    def __init__(self, plant_factory: Callable[[], Link], *, interface: str = "virtual",
                 channel: str = "vcan0", bitrate: int | None = None, drive_node_id: int = 1,
                 localisation_node_id: int = 2, heartbeat_hz: float = 10.0,
                 counts_per_rev: int = 4096, max_wall_step_s: float = 0.05,
                 dbc: str | Path = DEFAULT_DBC, bus: can.BusABC | None = None):
        self.proto = Protocol(dbc, drive_node_id, localisation_node_id)
        self._factory = plant_factory
        self.plant = plant_factory()
        self._plant_started = False
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.counts_per_rev = counts_per_rev
        self.max_wall_step_ns = int(max_wall_step_s * 1e9)
        self._own_bus = bus is None
        self.bus = bus if bus is not None else open_bus(interface, channel, bitrate)
        self.state = NMT_PRE_OPERATIONAL
        self.mode = "lockstep"
        self.dt_s = 1e-3
        self.config_seq = 0
        self.fault_flags = 0
        self.tau = [0.0, 0.0]
        self._pf: dict[str, float] = {}
        self._angle = [0.0, 0.0]
        self._last_sync: int | None = None
        self._last_step_ns = 0
        self.counts = collections.Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        p = self.proto
        self._id = {n: p.frame_id[n] for n in p.frame_id}
        self._m = p.msg
        self._handlers = {p.frame_id["SYNC"]: self._on_sync, p.frame_id["TorqueCmd"]: self._on_torque,
                          p.frame_id["PlantFaultMass"]: self._on_plant_fault,
                          p.frame_id["PlantFaultLoss"]: self._on_plant_fault,
                          p.frame_id["NodeCommand"]: self._on_command}

    # lifecycle
    def start_thread(self) -> "CanDriveNode":
        self._thread = threading.Thread(target=self.serve, name="can-drive-node", daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        self._stop.set()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop serving (joins the thread), release the plant and the bus. Safe twice."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._close()

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.plant.shutdown()
        finally:
            if self._own_bus:
                self.bus.shutdown()

    def serve(self, duration_s: float | None = None) -> None:
        """Serve until :meth:`request_stop` (or ``duration_s``): the node's main loop."""
        recv = self.bus.recv
        handlers = self._handlers
        end = None if duration_s is None else time.monotonic() + duration_s
        next_hb = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_hb:
                    self._send_heartbeat()
                    next_hb = now + self.heartbeat_period_s
                if end is not None and now >= end:
                    break
                msg = recv(min(0.1, max(0.0, next_hb - now)))
                if msg is None:
                    continue
                self.counts["rx"] += 1
                if msg.is_error_frame:
                    self.counts["error_frames"] += 1
                    self.fault_flags |= FAULT_ERROR_FRAME
                    continue
                h = None if (msg.is_extended_id or msg.is_remote_frame) else handlers.get(msg.arbitration_id)
                if h is None:
                    if msg.arbitration_id not in self.proto.name_of or msg.is_extended_id:
                        self.counts["unknown_id"] += 1
                    continue
                name = self.proto.name_of[msg.arbitration_id]
                m = self._m[name]
                if len(msg.data) != m.length:
                    self.counts["bad_length"] += 1
                    self.fault_flags |= FAULT_BAD_FRAME
                    continue
                try:
                    d = m.decode(msg.data, decode_choices=False)
                except Exception:
                    d = None
                if d is None or not all(lo <= d[s] <= hi for s, lo, hi in self.proto.bounds[name]):
                    self.counts["bad_payload"] += 1
                    self.fault_flags |= FAULT_BAD_FRAME
                    continue
                h(name, d)
        except can.CanError as exc:
            if not self._stop.is_set():
                log.error("can drive node: bus failed: %s", exc)
        finally:
            if self._thread is None:  # served in the caller's thread (a process node)
                self._close()

    # frames
    def _send(self, name: str, data: dict[str, Any]) -> None:
        self.bus.send(can.Message(arbitration_id=self._id[name], is_extended_id=False,
                                  data=self._m[name].encode(data, strict=False)))
        self.counts["tx"] += 1

    def _send_heartbeat(self) -> None:
        self._send("HeartbeatDrive", {
            "nmt_state": self.state, "drive_mode": MODE_CODE[self.mode],
            "fault_flags": self.fault_flags,
            "plant_channels": channel_mask(self.plant.plant_channels),
            "config_seq": self.config_seq})

    def _on_command(self, _name: str, d: dict[str, Any]) -> None:
        self.tau = [0.0, 0.0]
        if d["command"] == CMD_START:
            self.mode = "wall" if d["drive_mode"] == 1 else "lockstep"
            self.dt_s = d["dt_ns"] / 1e9
            self.fault_flags = 0
            try:
                if self._plant_started:  # a fresh plant for every run
                    self.plant.shutdown()
                    self.plant = self._factory()
                self._plant_started = True
                self._pf = {}
                m = self.plant.start()
            except Exception as exc:
                log.error("can drive node: plant start failed: %s", exc)
                self.fault_flags |= FAULT_PLANT
                self.state = NMT_STOPPED
                self.config_seq = d["config_seq"]
                self._send_heartbeat()
                return
            self._angle = [0.0, 0.0]
            self._last_sync = 0
            self.state = NMT_OPERATIONAL
            self.config_seq = d["config_seq"]
            self._send_heartbeat()
            self._answer(m, 0)
            self._last_step_ns = time.perf_counter_ns()
        elif d["command"] == CMD_STOP:
            self.state = NMT_STOPPED
            self.config_seq = d["config_seq"]
            self._send_heartbeat()

    def _on_torque(self, _name: str, d: dict[str, Any]) -> None:
        self.tau = [d["tau_left_nm"], d["tau_right_nm"]]

    def _on_plant_fault(self, name: str, d: dict[str, Any]) -> None:
        offered = self.plant.plant_channels
        for ch in PLANT_FAULT_FRAMES[name]:
            if ch in offered and self._pf.get(ch) != d[ch]:
                self.plant.set_plant_input(ch, d[ch])
                self._pf[ch] = d[ch]

    def _on_sync(self, _name: str, d: dict[str, Any]) -> None:
        if self.state != NMT_OPERATIONAL:
            return
        c = d["sync_counter"]
        if self._last_sync is not None and (c - self._last_sync) & 0xFF != 1:
            self.counts["sync_gaps"] += 1
            self.fault_flags |= FAULT_SYNC_GAP
        self._last_sync = c
        if self.mode == "lockstep":
            h = self.dt_s
        else:
            now = time.perf_counter_ns()
            h_ns = now - self._last_step_ns
            self._last_step_ns = now
            if h_ns > self.max_wall_step_ns:
                self.counts["clamped_steps"] += 1
                h_ns = self.max_wall_step_ns
            h = h_ns / 1e9
        try:
            m = self.plant.exchange(self.tau[0], self.tau[1], h)
            if not all(math.isfinite(v) for v in m):
                raise ValueError(f"non-finite measurement {tuple(m)}")
        except Exception as exc:
            log.error("can drive node: plant step failed: %s", exc)
            self.fault_flags |= FAULT_PLANT
            self.state = NMT_STOPPED
            self._send_heartbeat()
            return
        self.counts["steps"] += 1
        a = self._angle
        a[0] += m.wheel_left_radps * h
        a[1] += m.wheel_right_radps * h
        self._answer(m, c)

    def _answer(self, m: Measurement, c: int) -> None:
        k = self.counts_per_rev / (2.0 * math.pi)
        el = (int(round(self._angle[0] * k)) + 0x8000) % 0x10000 - 0x8000
        er = (int(round(self._angle[1] * k)) + 0x8000) % 0x10000 - 0x8000
        self._send("WheelFbLeft", {"wheel_left_radps": m.wheel_left_radps,
                                   "encoder_left_counts": el, "counter_left": c})
        self._send("WheelFbRight", {"wheel_right_radps": m.wheel_right_radps,
                                    "encoder_right_counts": er, "counter_right": c})
        self._send("PoseXY", {"x_m": m.x_m, "y_m": m.y_m})
        self._send("PoseTheta", {"theta_rad": m.theta_rad, "pose_counter": c})

    def stats(self) -> dict[str, int]:
        return dict(self.counts)


# -- the controller end -------------------------------------------------------------------------

_K_FBL, _K_FBR, _K_PXY, _K_PTH, _K_HB = range(5)


class CanLink(Link):
    """The plant behind a CAN bus: two wheel drives and a pose source (see the module doc).

    ``mode``: ``lockstep`` (SYNC-driven, deterministic) or ``wall`` (node on its own clock,
    :meth:`exchange` never blocks). ``node``: ``thread`` / ``process`` starts a simulated
    :class:`CanDriveNode` serving ``plant`` (``fmu`` or ``reference``); ``external`` expects
    one on the bus. Settings come from ``link_config`` (default ``configs/can/can.toml``);
    keywords override them. ``bus`` (tests) injects an already open python-can bus.
    """

    name = "can"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 dt_s: float = 1e-3, plant_config: Any = None, mode: str | None = None,
                 interface: str | None = None, channel: str | None = None,
                 bitrate: int | None = None, node: str | None = None, plant: str | None = None,
                 log_file: str | Path | None = None, link_config: str | Path | None = None,
                 rk4_step_s: float = 1e-3, bus: can.BusABC | None = None,
                 **overrides: Any):
        known = {f.name for f in fields(CanSettings)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            log.debug("can link: ignoring unknown options %s", unknown)
        self.settings = s = load_settings(
            link_config, mode=mode, interface=interface, channel=channel, bitrate=bitrate,
            node=node, plant=plant, **{k: v for k, v in overrides.items() if k in known})
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise LinkInitializationError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self.dt_ns = int(round(dt_s * 1e9))
        if not 1 <= self.dt_ns < 2 ** 32:
            raise LinkInitializationError(f"dt_s: must be 1 ns .. 4.29 s (NodeCommand.dt_ns), got {dt_s!r}")
        self.robot = robot if robot is not None else RobotParams()
        self.initial = initial if initial is not None else InitialState()
        self.time_mode = s.mode
        self.plant_channels = frozenset()
        self.proto = Protocol(s.dbc, s.drive_node_id, s.localisation_node_id)
        self._load = schedule_load(self.proto, 1.0 / self.dt_s, s.bitrate, s.heartbeat_hz,
                                   s.load_warn, s.load_refuse)
        if self._load["status"] == "refuse":
            raise LinkInitializationError(
                f"can: the schedule does not fit the bus: {_load_text(self._load)} > "
                f"{100 * s.load_refuse:.0f} %; lower the rate or raise bus.bitrate")
        if self._load["status"] == "warn":
            warnings.warn(f"can: bus load above {100 * s.load_warn:.0f} %: {_load_text(self._load)}",
                          RuntimeWarning, stacklevel=2)
        log.info("can: bus load %s", _load_text(self._load))

        # state, counters
        self.counts = collections.Counter()
        self.rx_count = 0
        self.rx_monotonic_ns = 0
        self.frames_lost = 0
        self.latency_ns: collections.deque[int] = collections.deque(maxlen=s.latency_samples)
        self.drive_state: dict[str, int] | None = None
        self.encoder_counts: tuple[int, int] = (0, 0)
        self._error: str | None = None
        self._cycle = 0
        self._t = 0.0
        self._t0_ns = 0
        self._expect: int | None = None
        self._slots: list[Any] = [None, None, None, None]
        self._last_c: list[int | None] = [None, None, None, None]
        self._latest: Measurement | None = None
        self._latest_rx = 0
        self._returned_rx = 0
        self._tx_wall = [0.0] * 256
        self._pf_values = {c: 0.0 for c in PLANT_CHANNELS}
        self._pf_dirty: set[str] = set()
        self._config_seq = 0
        self._acked = False
        self._started = False
        self._n_exchange = 0
        self._node: CanDriveNode | None = None
        self._node_stats: dict[str, int] | None = None
        self._proc: subprocess.Popen | None = None
        self._flog: _FrameLog | None = None
        self._own_bus = bus is None
        self._bus: can.BusABC | None = None

        p = self.proto
        self._id = dict(p.frame_id)
        self._m = p.msg
        self._sync_payload = [p.msg["SYNC"].encode({"sync_counter": c}) for c in range(256)]
        self._rx_kind = {p.frame_id["WheelFbLeft"]: (_K_FBL, "WheelFbLeft"),
                         p.frame_id["WheelFbRight"]: (_K_FBR, "WheelFbRight"),
                         p.frame_id["PoseXY"]: (_K_PXY, "PoseXY"),
                         p.frame_id["PoseTheta"]: (_K_PTH, "PoseTheta"),
                         p.frame_id["HeartbeatDrive"]: (_K_HB, "HeartbeatDrive")}
        self._rx_spec = {fid: (k, p.msg[n], p.msg[n].length, p.bounds[n]) for fid, (k, n) in self._rx_kind.items()}
        self._r = self.robot.wheel_radius_m
        self._R = self.robot.half_track_m
        try:
            self._bus = bus if bus is not None else open_bus(s.interface, s.channel, s.bitrate)
            if log_file is not None:
                self._flog = _FrameLog(log_file, s.channel)
            self._start_node(plant_config, rk4_step_s)
            self._wait_heartbeat()
        except BaseException:
            self._release()
            raise

    # -- set-up -----------------------------------------------------------------------------
    def _start_node(self, plant_config: Any, rk4_step_s: float) -> None:
        s = self.settings
        if s.node == "thread":
            factory = make_plant_factory(s.plant, self.robot, self.initial, plant_config, rk4_step_s)
            self._node = CanDriveNode(
                factory, interface=s.interface, channel=s.channel, bitrate=s.bitrate,
                drive_node_id=s.drive_node_id, localisation_node_id=s.localisation_node_id,
                heartbeat_hz=s.heartbeat_hz, counts_per_rev=s.counts_per_rev,
                max_wall_step_s=s.max_wall_step_s, dbc=s.dbc).start_thread()
        elif s.node == "process":
            if s.interface == "virtual":
                raise LinkInitializationError(
                    "link.node: 'process' cannot serve the virtual interface (it exists inside one "
                    "process only); use node='thread', or a real bus such as socketcan vcan0")
            cmd = [sys.executable, "-m", "wmr_hil.bridges.can", "node", *node_cli_args(
                s, self.robot, self.initial, plant_config, rk4_step_s)]
            try:
                self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                              stdout=subprocess.DEVNULL)
            except OSError as exc:
                raise LinkInitializationError(f"link.node: cannot start {cmd[:4]}: {exc}") from exc

    def _wait_heartbeat(self) -> None:
        """The node's first heartbeat tells which plant channels it serves."""
        deadline = time.monotonic() + self.settings.start_timeout_s
        while self.drive_state is None:
            if self._proc is not None and self._proc.poll() is not None:
                raise LinkInitializationError(
                    f"link.node: the node process exited with status {self._proc.returncode} before "
                    f"its first heartbeat")
            rem = deadline - time.monotonic()
            if rem <= 0:
                raise LinkInitializationError(
                    f"can: no heartbeat from drive node {self.settings.drive_node_id} (frame id "
                    f"0x{self._id['HeartbeatDrive']:X}) on {self.settings.interface} "
                    f"'{self.settings.channel}' within {self.settings.start_timeout_s} s")
            self._recv_one(min(rem, 0.1))
        self._error = None  # a fault of an earlier run of an external node does not count
        self.plant_channels = channels_of(self.drive_state["plant_channels"])

    # -- receive ------------------------------------------------------------------------------
    def _recv_one(self, timeout: float) -> bool:
        try:
            f = self._bus.recv(timeout)
        except can.CanError as exc:
            self._fail(f"can: receive failed on {self.settings.interface} '{self.settings.channel}': {exc}")
            return False
        return f is not None and self._on_frame(f)

    def _fail(self, reason: str) -> None:
        if self._error is None:
            self._error = reason
            log.error("%s", reason)

    def _on_frame(self, f: can.Message) -> bool:
        """Count, check, decode one frame; True when it completed the awaited measurement."""
        counts = self.counts
        counts["rx"] += 1
        if self._flog is not None:
            self._flog.rx(f)
        if f.is_error_frame:
            counts["error_frames"] += 1
            self._fail(f"can: {describe_error_frame(f)} on {self.settings.interface} "
                       f"'{self.settings.channel}'; stopping the run")
            return False
        spec = None if (f.is_extended_id or f.is_remote_frame) else self._rx_spec.get(f.arbitration_id)
        if spec is None:
            if not f.is_extended_id and f.arbitration_id in self.proto.name_of and not f.is_remote_frame:
                counts["unexpected"] += 1  # one of ours in the other direction (another controller?)
            else:
                counts["unknown_id"] += 1
            return False
        kind, msg, length, bounds = spec
        data = f.data
        if len(data) != length:
            counts["bad_length"] += 1
            return False
        try:
            d = msg.decode(data, decode_choices=False)
        except Exception:
            counts["bad_payload"] += 1
            return False
        for s, lo, hi in bounds:
            if not lo <= d[s] <= hi:  # also NaN
                counts["bad_payload"] += 1
                return False
        slots = self._slots
        if kind == _K_PXY:
            slots[_K_PXY] = (d["x_m"], d["y_m"])
            return False
        if kind == _K_HB:
            self._on_heartbeat(d)
            return False
        if kind == _K_FBL:
            c = d["counter_left"]
            val = (c, d["wheel_left_radps"], d["encoder_left_counts"])
        elif kind == _K_FBR:
            c = d["counter_right"]
            val = (c, d["wheel_right_radps"], d["encoder_right_counts"])
        else:
            c = d["pose_counter"]
            val = (c, d["theta_rad"])
        exp = self._expect
        if exp is not None:
            if c != exp:
                counts["stale"] += 1  # an answer to another cycle
                return False
        last = self._last_c[kind]
        if last is not None:
            step = (c - last) & 0xFF
            if step == 0:
                counts["duplicate"] += 1
                return False
            if step >= 128:
                counts["stale"] += 1  # older than what we have
                return False
            if step > 1:
                self.frames_lost += step - 1
        self._last_c[kind] = c
        slots[kind] = val
        fl, fr, pxy, pth = slots
        if fl is None or fr is None or pth is None or not (fl[0] == fr[0] == pth[0]):
            return False
        if pxy is None:
            counts["incomplete"] += 1  # PoseXY of this cycle lost: the set cannot be trusted
            self.frames_lost += 1
            slots[0] = slots[1] = slots[3] = None
            return False
        now = time.monotonic_ns()
        r, R = self._r, self._R
        wl, wr = fl[1], fr[1]
        t = self._t + self.dt_s if exp is not None else (now - self._t0_ns) * 1e-9
        self._latest = Measurement(t, pxy[0], pxy[1], pth[1], r * (wl + wr) * 0.5,
                                   r * (wl - wr) / (2.0 * R), wl, wr)
        self.encoder_counts = (fl[2], fr[2])
        self._slots = [None, None, None, None]
        self.rx_count += 1
        self.rx_monotonic_ns = now
        self._latest_rx = self.rx_count
        tx = self._tx_wall[c]
        if tx:  # command-to-feedback on the bus: the completing frame's timestamp
            lat = f.timestamp - tx
            if 0.0 <= lat < 10.0:  # an interface with its own (hardware) time base: skip
                self.latency_ns.append(int(lat * 1e9))
        return True

    def _on_heartbeat(self, d: dict[str, Any]) -> None:
        self.drive_state = d
        if d["config_seq"] == self._config_seq:
            if self._started and d["nmt_state"] == NMT_OPERATIONAL:
                self._acked = True
            if self._acked and d["fault_flags"] & FAULT_PLANT:
                self._fail(f"can: drive node {self.settings.drive_node_id} reports a plant error "
                           f"(heartbeat fault_flags 0x{d['fault_flags']:02X}); stopping the run")
            elif self._started and d["nmt_state"] == NMT_STOPPED and not self._is_shutdown:
                self._fail(f"can: drive node {self.settings.drive_node_id} stopped "
                           f"(heartbeat nmt_state {d['nmt_state']}); stopping the run")

    def _raise_error(self) -> None:
        raise LinkOperationError(self._error, t_s=self._t if self.time_mode == "lockstep" else None)

    # -- fault layer hooks (CAN-only bus faults, see wmr_hil.faults) ---------------------------
    def install_bus_faults(self, specs: Any) -> None:
        """Put a :class:`FaultInjectingBus` between this link and its bus."""
        if not isinstance(self._bus, FaultInjectingBus):
            self._bus = FaultInjectingBus(self._bus)

    def trigger_bus_fault(self, kind: str) -> None:
        self._bus.inject(kind)

    def install_frame_faults(self, rx: list[Any], tx: list[Any]) -> collections.Counter:
        """Frame-level loss, delay, reordering, corruption (wall-clock runs only: in
        lockstep a lost SYNC would stop the plant's time, so there the fault layer acts on
        samples instead)."""
        self.install_bus_faults(())
        self._bus.set_frame_faults(rx, tx)
        return self._bus.frame_counts  # the fault layer reads it, also after shutdown

    def set_fault_time(self, t_s: float) -> None:
        self._bus.fault_time_s = t_s


    # -- send ---------------------------------------------------------------------------------
    def _send(self, msg: can.Message) -> None:
        if self._flog is not None:
            self._flog.tx(msg)
        try:
            self._bus.send(msg)
        except can.CanError as exc:
            self._fail(f"can: send of frame 0x{msg.arbitration_id:X} failed on "
                       f"{self.settings.interface} '{self.settings.channel}': {exc}; stopping the run")
            self._raise_error()
        self.counts["tx"] += 1

    def _send_named(self, name: str, data: dict[str, Any], strict: bool = False) -> None:
        self._send(can.Message(arbitration_id=self._id[name], is_extended_id=False,
                               data=self._m[name].encode(data, strict=strict), is_rx=False))

    def _send_cycle(self, tau_left_nm: float, tau_right_nm: float) -> int:
        for frame, chans in PLANT_FAULT_FRAMES.items():
            if self._pf_dirty.intersection(chans):
                self._send_named(frame, {c: self._pf_values[c] for c in chans})
        self._pf_dirty.clear()
        if not (math.isfinite(tau_left_nm) and math.isfinite(tau_right_nm)):
            self.counts["nonfinite_commands"] += 1  # brake rather than send NaN to a drive
            tau_left_nm = tau_right_nm = 0.0
        c = self._cycle = (self._cycle + 1) & 0xFF
        self._tx_wall[c] = time.time()
        self._send_named("TorqueCmd", {"tau_left_nm": tau_left_nm, "tau_right_nm": tau_right_nm})
        self._send(can.Message(arbitration_id=self._id["SYNC"], is_extended_id=False,
                               data=self._sync_payload[c], is_rx=False))
        return c

    def _check_state(self) -> None:
        self._n_exchange += 1
        if self._n_exchange % self.settings.state_check_every:
            return
        st = self._bus.state
        if st == can.BusState.ERROR:
            self._fail(f"can: interface {self.settings.interface} '{self.settings.channel}' reports "
                       f"bus state ERROR (bus-off); stopping the run")
        elif st == can.BusState.PASSIVE and not self.counts["passive"]:
            self.counts["passive"] += 1
            log.warning("can: interface %s '%s' is error-passive", self.settings.interface,
                        self.settings.channel)

    # -- the seam -------------------------------------------------------------------------------
    def start(self) -> Measurement:
        """Start the node's plant at its initial state (NodeCommand start); first measurement."""
        if self._is_shutdown:
            raise LinkOperationError("can link: start() after shutdown()")
        s = self.settings
        self._config_seq = (self._config_seq + 1) & 0xFF or 1
        self._started, self._acked = True, False
        self._cycle, self._t = 0, 0.0
        self._slots = [None, None, None, None]
        self._last_c = [None, None, None, None]
        self._expect = 0
        self._send_named("NodeCommand", {"command": CMD_START, "drive_mode": MODE_CODE[s.mode],
                                         "config_seq": self._config_seq, "dt_ns": self.dt_ns},
                         strict=True)
        deadline = time.monotonic() + s.start_timeout_s
        got = False
        while not (got and self._acked):
            if self._error is not None:
                self._raise_error()
            rem = deadline - time.monotonic()
            if rem <= 0:
                raise LinkTimeoutError(
                    f"can: drive node {s.drive_node_id} did not start within {s.start_timeout_s} s "
                    f"(acknowledged: {self._acked}, initial feedback: {got})")
            got = self._recv_one(min(rem, 0.1)) or got
        m = self._latest._replace(t_s=0.0)
        self._t0_ns = time.monotonic_ns()
        if s.mode == "wall":
            self._expect = None
        self._returned_rx = self.rx_count
        return m

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        if self._error is not None:
            self._raise_error()
        self._check_state()
        if self.time_mode == "wall":
            return self._exchange_wall(tau_left_nm, tau_right_nm)
        if abs(dt_s - self.dt_s) > 1e-12 * max(1.0, self.dt_s):
            raise LinkOperationError(f"can: exchange dt_s {dt_s!r} differs from the link's dt_s "
                                     f"{self.dt_s!r} (the node steps by the dt it was started with)",
                                     t_s=self._t)
        c = self._send_cycle(tau_left_nm, tau_right_nm)
        self._expect = c
        timeout = self.settings.response_timeout_s
        deadline = time.monotonic() + timeout
        recv, on_frame, mono = self._bus.recv, self._on_frame, time.monotonic
        while True:
            rem = deadline - mono()
            f = recv(rem) if rem > 0 else None
            if f is None:
                self.counts["timeouts"] += 1
                got = [n for n, sl in zip(CYCLE_RX, self._slots) if sl is not None]
                raise LinkTimeoutError(
                    f"can: no feedback for SYNC {c} from drive node {self.settings.drive_node_id} "
                    f"within link.response_timeout_s = {timeout} s (at t = {self._t:.6f} s; had "
                    f"{', '.join(got) or 'no frame'} of {', '.join(CYCLE_RX)})")
            if on_frame(f):
                break
            if self._error is not None:
                self._raise_error()
        self._t += dt_s
        return self._latest

    def _exchange_wall(self, tau_left_nm: float, tau_right_nm: float) -> Measurement:
        # drain what arrived since the last tick (never blocks), then send this cycle
        recv, on_frame = self._bus.recv, self._on_frame
        try:
            while (f := recv(0.0)) is not None:
                on_frame(f)
        except can.CanError as exc:
            self._fail(f"can: receive failed on {self.settings.interface} "
                       f"'{self.settings.channel}': {exc}; stopping the run")
        if self._error is not None:
            self._raise_error()
        self._send_cycle(tau_left_nm, tau_right_nm)
        m = self._latest
        if self.rx_count == self._returned_rx:
            self.counts["stale_exchanges"] += 1
            age_s = (time.monotonic_ns() - self.rx_monotonic_ns) * 1e-9
            if age_s > self.settings.stale_after_s:
                self.counts["stale_age_exchanges"] += 1
                if age_s > self.settings.response_timeout_s:
                    raise LinkTimeoutError(
                        f"can: no feedback from drive node {self.settings.drive_node_id} for "
                        f"{age_s:.3f} s (> link.response_timeout_s = {self.settings.response_timeout_s} s)")
        self._returned_rx = self.rx_count
        return m

    def feedback_age_s(self) -> float:
        """Seconds since the last complete measurement arrived."""
        return (time.monotonic_ns() - self.rx_monotonic_ns) * 1e-9

    def is_stale(self) -> bool:
        return self.feedback_age_s() > self.settings.stale_after_s

    def set_plant_input(self, channel: str, value: float) -> None:
        if channel not in self.plant_channels:
            super().set_plant_input(channel, value)
        v = float(value)
        if self._pf_values.get(channel) != v:
            self._pf_values[channel] = v
            self._pf_dirty.add(channel)

    def command_zero(self) -> None:
        """Zero torque on the bus now (the node latches it at once)."""
        if self._bus is None:
            return
        try:
            msg = can.Message(arbitration_id=self._id["TorqueCmd"], is_extended_id=False,
                              data=self._m["TorqueCmd"].encode({"tau_left_nm": 0.0, "tau_right_nm": 0.0}),
                              is_rx=False)
            if self._flog is not None:
                self._flog.tx(msg)
            self._bus.send(msg)
            self.counts["tx"] += 1
        except Exception as exc:  # a dead bus must not hide the run's own error
            log.error("can: could not command zero torque: %s", exc)

    def bus_load(self) -> dict[str, Any]:
        """The schedule's bus load (worst-case stuffing); see :func:`schedule_load`."""
        return dict(self._load)

    def stats(self) -> dict[str, Any]:
        c = self.counts
        out = {k: c[k] for k in ("rx", "tx", "unknown_id", "bad_length", "bad_payload", "error_frames")}
        out["lost"] = self.frames_lost
        out.update({k: c[k] for k in ("stale", "duplicate", "unexpected", "incomplete", "timeouts",
                                       "stale_exchanges", "stale_age_exchanges")})
        out["measurements"] = self.rx_count
        if self._node is not None:
            out["node"] = self._node.stats()
        elif self._node_stats is not None:
            out["node"] = self._node_stats
        return out

    def _shutdown(self) -> None:
        self._release()

    def _release(self) -> None:
        """Stop the node we started, the logger and the bus (each once)."""
        try:
            if self._bus is not None and self._started:
                try:
                    self._config_seq = (self._config_seq + 1) & 0xFF or 1
                    self._send_named("NodeCommand", {"command": CMD_STOP, "drive_mode": 0,
                                                     "config_seq": self._config_seq, "dt_ns": self.dt_ns})
                except Exception as exc:
                    log.debug("can: stop command not sent: %s", exc)
            self._started = False
        finally:
            try:
                if self._node is not None:
                    self._node.stop()
                    self._node_stats = self._node.stats()
                    self._node = None
                if self._proc is not None:
                    _stop_process(self._proc)
                    self._proc = None
            finally:
                try:
                    if self._flog is not None:
                        self._flog.close()
                        self._flog = None
                finally:
                    if self._bus is not None and self._own_bus:
                        self._bus.shutdown()
                    self._bus = None


def _stop_process(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout_s)


# -- the node as its own process ------------------------------------------------------------------

def node_cli_args(s: CanSettings, robot: RobotParams, initial: InitialState,
                  plant_config: Any = None, rk4_step_s: float = 1e-3) -> list[str]:
    """The ``bridge can`` / ``python -m bridges.can node`` arguments serving these settings."""
    args = ["--interface", s.interface, "--channel", s.channel, "--bitrate", str(s.bitrate),
            "--dbc", s.dbc, "--drive-node-id", str(s.drive_node_id),
            "--localisation-node-id", str(s.localisation_node_id), "--plant", s.plant,
            "--heartbeat-hz", repr(s.heartbeat_hz), "--counts-per-rev", str(s.counts_per_rev),
            "--max-wall-step-s", repr(s.max_wall_step_s), "--rk4-step-s", repr(rk4_step_s),
            "--robot-json", json.dumps(asdict(robot)), "--initial-json", json.dumps(asdict(initial))]
    if plant_config is not None:
        if not isinstance(plant_config, (str, Path)):
            raise LinkInitializationError(
                f"plant_config: a node process needs a file path, got {type(plant_config).__name__}")
        args += ["--plant-config", str(Path(plant_config).resolve())]
    return args


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-config", help="CAN settings file (default: configs/can/can.toml)")
    p.add_argument("--interface", help="python-can interface (default from the settings: virtual)")
    p.add_argument("--channel", help="channel, e.g. vcan0")
    p.add_argument("--bitrate", type=int, help="bit/s (interfaces that set it)")
    p.add_argument("--dbc", help="the protocol DBC (default: configs/can/wmr.dbc)")
    p.add_argument("--drive-node-id", type=int, help="node id of the drive node (1..127)")
    p.add_argument("--localisation-node-id", type=int, help="node id of the pose source (1..127)")
    p.add_argument("--plant", choices=_CHOICES["plant"], help="what the node serves (default: fmu)")
    p.add_argument("--plant-config", help="plant mapping file for the FMU")
    p.add_argument("--robot", help="robot file (default: configs/robot.toml)")
    p.add_argument("--robot-json", help=argparse.SUPPRESS)
    p.add_argument("--initial-json", help="initial state as JSON, e.g. '{\"x_m\": 0.0}'")
    p.add_argument("--rk4-step-s", type=float, default=1e-3, help="plant RK4 step [s]")
    p.add_argument("--heartbeat-hz", type=float, help="heartbeat rate [Hz]")
    p.add_argument("--counts-per-rev", type=int, help="simulated encoder counts per revolution")
    p.add_argument("--max-wall-step-s", type=float, help="wall mode: longest plant step [s]")
    p.add_argument("--duration", type=float, help="serve this long [s], then exit (default: until stopped)")


def register_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bridge can``: serve a simulated drive node on a bus until stopped."""
    p = subparsers.add_parser("can", help="serve a simulated two-wheel drive node on a CAN bus",
                              description=node_main.__doc__)
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    return p


def node_main(args: argparse.Namespace) -> int:
    """Serve the plant as a CAN drive node (SIGTERM / Ctrl-C stop it cleanly)."""
    s = load_settings(args.link_config, interface=args.interface, channel=args.channel,
                      bitrate=args.bitrate, dbc=args.dbc, drive_node_id=args.drive_node_id,
                      localisation_node_id=args.localisation_node_id, plant=args.plant,
                      heartbeat_hz=args.heartbeat_hz, counts_per_rev=args.counts_per_rev,
                      max_wall_step_s=args.max_wall_step_s)
    if s.interface == "virtual":
        log.warning("bridge can: the virtual interface reaches this process only")
    try:
        if args.robot_json:
            robot = RobotParams(**json.loads(args.robot_json))
        elif args.robot:
            from wmr_hil.config import load_robot
            robot = load_robot(args.robot)
        else:
            robot = RobotParams()
        initial = InitialState(**json.loads(args.initial_json)) if args.initial_json else InitialState()
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"--robot-json/--initial-json: {exc}") from exc
    factory = make_plant_factory(s.plant, robot, initial, args.plant_config, args.rk4_step_s)
    node = CanDriveNode(factory, interface=s.interface, channel=s.channel, bitrate=s.bitrate,
                        drive_node_id=s.drive_node_id, localisation_node_id=s.localisation_node_id,
                        heartbeat_hz=s.heartbeat_hz, counts_per_rev=s.counts_per_rev,
                        max_wall_step_s=s.max_wall_step_s, dbc=s.dbc)

    def _stop(signum: int, _frame: Any) -> None:
        node.request_stop()

    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        print(f"can drive node {s.drive_node_id} serving '{s.plant}' on {s.interface} "
              f"'{s.channel}'", file=sys.stderr, flush=True)
        node.serve(args.duration)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    print(f"can drive node stopped: {node.stats()}", file=sys.stderr, flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bridges.can")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("node", help="serve a simulated two-wheel drive node on a CAN bus")
    add_node_arguments(p)
    p.add_argument("--log-level", default="WARNING")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return node_main(args)
    except (ConfigError, LinkInitializationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
