"""Profile ``wmr``: the project's own DBC (``configs/can/wmr.dbc``) spoken to the simulated
two-wheel drive node :class:`wmr_hil.bridges.can.wmr.node.CanDriveNode` (see ``docs/can.md``).

One cycle: ``[PlantFaultMass] [PlantFaultLoss] TorqueCmd SYNC(c)``, answered by
``WheelFbLeft(c) WheelFbRight(c) PoseXY PoseTheta(c)``. The node's heartbeat carries its NMT
state, fault flags and the plant channels it serves; NodeCommand start/stop begin and end a
run (the node makes a fresh plant for every start).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any, Callable

import can

from wmr_hil.exceptions import LinkInitializationError, LinkTimeoutError
from wmr_hil.control.signals import PLANT_CHANNELS, Measurement

from ..frames import (
    CMD_START,
    CMD_STOP,
    CYCLE_RX,
    FAULT_PLANT,
    MODE_CODE,
    NMT_OPERATIONAL,
    NMT_STOPPED,
    PLANT_FAULT_FRAMES,
)
from ..plants import channels_of
from ..port import LinkPort
from ..profile import DriveProfile
from ..senders import TWIN_LIMIT, TWIN_WINDOW
from .protocol import Protocol, wmr_schedule

log = logging.getLogger(__name__)

_K_FBL, _K_FBR, _K_PXY, _K_PTH, _K_HB = range(5)


class WmrProfile(DriveProfile):
    """The ``wmr`` protocol (controller end)."""

    name = "wmr"
    BRIDGE_COMMAND = "can"
    PROCESS_COMMAND = "node"
    BRIDGE_HELP = "serve a simulated two-wheel drive node on a CAN bus"

    # -- class side ------------------------------------------------------------------------
    @classmethod
    def make_sim(cls, settings: Any, plant_factory: Callable[[], Any], *,
                 bus: can.BusABC | None = None, dt_s: float = 1e-3) -> Any:
        """The drive node (it takes its step from NodeCommand.dt_ns)."""
        from .cli import node_from_settings
        return node_from_settings(settings, plant_factory, bus)

    @classmethod
    def add_bridge_arguments(cls, p: Any) -> None:
        from .cli import add_node_arguments
        add_node_arguments(p)

    @classmethod
    def bridge_main(cls, args: Any) -> int:
        """Serve the plant as a CAN drive node (SIGTERM / Ctrl-C stop it cleanly)."""
        from .cli import node_main
        return node_main(args)

    @classmethod
    def describe_config(cls, settings: Any) -> list[str]:
        from ..check import settings_head
        s = settings
        proto = Protocol(s.dbc, s.drive_node_id, s.localisation_node_id)
        return [f"{settings_head(s)}, drive node {s.drive_node_id}, localisation node "
                f"{s.localisation_node_id}",
                f"  bus.dbc {s.dbc}: the protocol's {len(proto.msg)} messages present, "
                f"frame ids " + ", ".join(f"{n} 0x{f:X}" for n, f in proto.frame_id.items())]

    @classmethod
    def check_dbc(cls, path: Any) -> dict[str, Any]:
        """Any other DBC is judged as the wmr protocol's (this one says what is missing)."""
        proto = Protocol(path)
        return {"kind": "CAN database (wmr protocol)", "warnings": [], "lines": [
            f"{len(proto.db.messages)} messages; the protocol's {len(proto.msg)} are present"]}

    # -- instance side ---------------------------------------------------------------------
    def __init__(self, link: LinkPort, config: Any = None):
        super().__init__(link, config)
        s = link.settings
        self.proto = p = Protocol(s.dbc, s.drive_node_id, s.localisation_node_id)
        self.drive_state: dict[str, int] | None = None
        self.encoder_counts: tuple[int, int] = (0, 0)
        self._id = dict(p.frame_id)
        self._m = p.msg
        self._sync_payload = [p.msg["SYNC"].encode({"sync_counter": c}) for c in range(256)]
        kinds = {"WheelFbLeft": _K_FBL, "WheelFbRight": _K_FBR, "PoseXY": _K_PXY,
                 "PoseTheta": _K_PTH, "HeartbeatDrive": _K_HB}
        self._rx_spec = {p.frame_id[n]: (k, p.codec[n].decode, p.msg[n].length, p.checks[n])
                         for n, k in kinds.items()}
        self._hb_names = p.codec["HeartbeatDrive"].names
        self._name_of = p.name_of
        self._cycle = 0
        self._expect: int | None = None
        self._slots: list[Any] = [None, None, None, None]
        self._last_c: list[int | None] = [None, None, None, None]
        self._last_data: list[Any] = [None, None, None, None]
        self._twins: list[int] = []  # cycles of identical repeats (see TWIN_LIMIT)
        self._tx_wall = [0.0] * 256
        #: wall clock: each counter's send time (monotonic ns) and the counter last answered,
        #: the plant's time for the loop's plant-lag supervision (None: not on the wall clock)
        self._tx_mono = [0] * 256
        self._answered_c: int | None = None
        self._pf_values = {c: 0.0 for c in PLANT_CHANNELS}
        self._config_seq = 0
        self._acked = False
        self._started = False
        self._torque_msg = p.msg["TorqueCmd"]
        self._torque_encode = p.codec["TorqueCmd"].encode
        # (frame id, encode, channels in the message's signal order) per plant-fault frame
        self._pf_frames = [(p.frame_id[n], p.codec[n].encode, p.codec[n].names)
                           for n in PLANT_FAULT_FRAMES]
        self._torque_id = p.frame_id["TorqueCmd"]
        self._sync_id = p.frame_id["SYNC"]
        self._lockstep = s.mode == "lockstep"

    # -- set-up ----------------------------------------------------------------------------
    def sim_command(self) -> list[str]:
        from .cli import node_cli_args
        lk = self.link
        return [self.process_command(), *node_cli_args(lk.settings, lk.robot, lk.initial,
                                                       lk.plant_config, lk.rk4_step_s)]

    def attach(self) -> None:
        """The node's first heartbeat tells which plant channels it serves."""
        lk = self.link
        s = lk.settings
        deadline = time.monotonic() + s.start_timeout_s
        while self.drive_state is None:
            lk.check_process()
            rem = deadline - time.monotonic()
            if rem <= 0:
                raise LinkInitializationError(
                    f"can: no heartbeat from drive node {s.drive_node_id} (frame id "
                    f"0x{self._id['HeartbeatDrive']:X}) on {s.interface} "
                    f"'{s.channel}' within {s.start_timeout_s} s")
            lk.receive(min(rem, 0.1))
        lk.clear_failure()  # a fault of an earlier run of an external node does not count
        self.plant_channels = channels_of(self.drive_state["plant_channels"])

    def start(self) -> Measurement:
        """Start the node's plant at its initial state (NodeCommand start); first measurement."""
        lk = self.link
        s = lk.settings
        self._config_seq = (self._config_seq + 1) & 0xFF or 1
        self._started, self._acked = True, False
        self._answered_c = None
        self._cycle = 0
        self._slots = [None, None, None, None]
        self._last_c = [None, None, None, None]
        self._last_data = [None, None, None, None]
        self._twins = []
        self._expect = 0
        self._send_named("NodeCommand", {"command": CMD_START, "drive_mode": MODE_CODE[s.mode],
                                         "config_seq": self._config_seq, "dt_ns": lk.dt_ns},
                         strict=True)
        deadline = time.monotonic() + s.start_timeout_s
        got = False
        while not (got and self._acked):
            lk.raise_failure()
            rem = deadline - time.monotonic()
            if rem <= 0:
                raise LinkTimeoutError(
                    f"can: drive node {s.drive_node_id} did not start within {s.start_timeout_s} s "
                    f"(acknowledged: {self._acked}, initial feedback: {got})")
            got = lk.receive(min(rem, 0.1)) or got
        if s.mode == "wall":
            self._expect = None
            self._tx_mono[self._cycle] = time.monotonic_ns()
            self._answered_c = self._cycle
        return lk.latest

    def plant_time_ns(self) -> int | None:
        """Wall clock: the send time of the cycle the latest feedback answers (its counter;
        an answer 128 or more cycles old is refused as stale, so the lag then grows)."""
        c = self._answered_c
        return None if c is None or self._lockstep else self._tx_mono[c]

    # -- the cycle -------------------------------------------------------------------------
    def send_cycle(self, tau_left_nm: float, tau_right_nm: float) -> None:
        lk = self.link
        if self._pf_dirty:
            for fid, encode, chans in self._pf_frames:
                if self._pf_dirty.intersection(chans):
                    pf = self._pf_values
                    lk.send(can.Message(arbitration_id=fid, is_extended_id=False,
                                         data=encode(*[pf[c] for c in chans]), is_rx=False))
            self._pf_dirty.clear()
        if not (math.isfinite(tau_left_nm) and math.isfinite(tau_right_nm)):
            lk.count("nonfinite_commands")  # brake rather than send NaN to a drive
            tau_left_nm = tau_right_nm = 0.0
        c = self._cycle = (self._cycle + 1) & 0xFF
        if self._lockstep:
            self._expect = c  # lockstep: the next complete measurement answers this cycle
        self._tx_wall[c] = time.time()
        if not self._lockstep:
            self._tx_mono[c] = time.monotonic_ns()
        send = lk.send
        send(can.Message(arbitration_id=self._torque_id, is_extended_id=False,
                         data=self._torque_encode(tau_left_nm, tau_right_nm), is_rx=False))
        send(can.Message(arbitration_id=self._sync_id, is_extended_id=False,
                         data=self._sync_payload[c], is_rx=False))

    def on_frame(self, f: can.Message) -> bool:
        link = self.link
        spec = None if (f.is_extended_id or f.is_remote_frame) else self._rx_spec.get(f.arbitration_id)
        if spec is None:
            if not f.is_extended_id and f.arbitration_id in self._name_of and not f.is_remote_frame:
                link.count("unexpected")  # one of ours in the other direction (another controller?)
            else:
                link.count("unknown_id")
            return False
        kind, decode, length, checks = spec
        data = f.data
        if len(data) != length:
            link.count("bad_length")
            return False
        try:
            d = decode(data)  # a tuple in the message's signal order (see the DBC)
        except Exception:
            link.count("bad_payload")
            return False
        for i, lo, hi in checks:
            if not lo <= d[i] <= hi:  # also NaN
                link.count("bad_payload")
                return False
        slots = self._slots
        if kind == _K_PXY:
            slots[_K_PXY] = d  # x_m, y_m
            return False
        if kind == _K_HB:
            self._on_heartbeat(dict(zip(self._hb_names, d)))
            return False
        if kind == _K_PTH:
            c = d[1]  # theta_rad, pose_counter
            val = (c, d[0])
        else:
            c = d[2]  # wheel_*_radps, encoder_*_counts, counter_*
            val = (c, d[0], d[1])
        last = self._last_c[kind]
        if c == last:  # this frame's counter was accepted already: a second sender?
            self._repeat(kind, c, f)
            return False
        exp = self._expect
        if exp is not None:
            if c != exp:
                link.count("stale")  # an answer to another cycle
                return False
        if last is not None:
            step = (c - last) & 0xFF
            if step >= 128:
                link.count("stale")  # older than what we have
                return False
            if step > 1:
                link.lost(step - 1)
        self._last_c[kind] = c
        self._last_data[kind] = data
        slots[kind] = val
        fl, fr, pxy, pth = slots
        if fl is None or fr is None or pth is None or not (fl[0] == fr[0] == pth[0]):
            return False
        if pxy is None:
            link.count("incomplete")  # PoseXY of this cycle lost: the set cannot be trusted
            link.lost(1)
            slots[0] = slots[1] = slots[3] = None
            return False
        self.encoder_counts = (fl[2], fr[2])
        self._slots = [None, None, None, None]
        self._answered_c = c
        link.complete(pxy[0], pxy[1], pth[1], fl[1], fr[1], f.timestamp,
                            self._tx_wall[c], exp is not None)
        return True

    def _repeat(self, kind: int, c: int, f: can.Message) -> None:
        """A feedback frame whose counter was already accepted. CAN has no sender
        authentication, so two nodes with one node id are told apart by what they send:
        other data under the same counter is a bus fault at once; identical repeats are a
        bus fault when more than CAN's own double reception explains (:data:`TWIN_LIMIT`)."""
        lk = self.link
        lk.count("duplicate")
        name = CYCLE_RX[kind]
        where = (f"{name} (id 0x{f.arbitration_id:03X}) on {lk.settings.interface} "
                 f"'{lk.settings.channel}'")
        if bytes(f.data) != bytes(self._last_data[kind]):
            lk.count("conflicting")
            lk.fail(f"can: bus fault: two senders of {where}: counter {c} arrived again with "
                     f"other data ({bytes(self._last_data[kind]).hex()} then {f.data.hex()}); "
                     f"another node answers as drive node {lk.settings.drive_node_id}; "
                     "stopping the run")
            return
        tw = self._twins
        tw.append(self._cycle)
        while tw and (self._cycle - tw[0]) & 0xFF >= TWIN_WINDOW:
            tw.pop(0)
        if len(tw) >= TWIN_LIMIT:
            lk.fail(f"can: bus fault: two senders of {where}: {len(tw)} identical repeats "
                     f"within {TWIN_WINDOW} cycles (counter {c}); another node answers as "
                     f"drive node {lk.settings.drive_node_id}; stopping the run")

    def timeout_message(self, timeout_s: float, t_s: float) -> str:
        got = [n for n, sl in zip(CYCLE_RX, self._slots) if sl is not None]
        return (f"can: no feedback for SYNC {self._expect} from drive node "
                f"{self.link.settings.drive_node_id} within link.response_timeout_s = {timeout_s} s "
                f"(at t = {t_s:.6f} s; had {', '.join(got) or 'no frame'} of {', '.join(CYCLE_RX)})")

    def _on_heartbeat(self, d: dict[str, Any]) -> None:
        self.drive_state = d
        lk = self.link
        if d["config_seq"] == self._config_seq:
            if self._started and d["nmt_state"] == NMT_OPERATIONAL:
                self._acked = True
            if self._acked and d["fault_flags"] & FAULT_PLANT:
                lk.fail(f"can: drive node {lk.settings.drive_node_id} reports a plant error "
                         f"(heartbeat fault_flags 0x{d['fault_flags']:02X}); stopping the run")
            elif self._started and d["nmt_state"] == NMT_STOPPED and not lk.stopping:
                lk.fail(f"can: drive node {lk.settings.drive_node_id} stopped "
                         f"(heartbeat nmt_state {d['nmt_state']}); stopping the run")

    # -- send helpers, stop ----------------------------------------------------------------
    def _send_named(self, name: str, data: dict[str, Any], strict: bool = False) -> None:
        self.link.send(can.Message(arbitration_id=self._id[name], is_extended_id=False,
                                    data=self._m[name].encode(data, strict=strict), is_rx=False))

    def command_zero(self) -> None:
        """Zero torque on the bus now (the node latches it at once)."""
        self.link.send_quiet(can.Message(
            arbitration_id=self._torque_id, is_extended_id=False, is_rx=False,
            data=self._torque_msg.encode({"tau_left_nm": 0.0, "tau_right_nm": 0.0})))

    def stop(self) -> None:
        if self._started:
            self._config_seq = (self._config_seq + 1) & 0xFF or 1
            self.link.send_quiet(can.Message(
                arbitration_id=self._id["NodeCommand"], is_extended_id=False, is_rx=False,
                data=self._m["NodeCommand"].encode({"command": CMD_STOP, "drive_mode": 0,
                                                    "config_seq": self._config_seq,
                                                    "dt_ns": self.link.dt_ns})))
        self._started = False

    # -- reporting -------------------------------------------------------------------------
    def schedule(self) -> dict[str, Any]:
        return wmr_schedule(self.proto, self.link.settings.heartbeat_hz)

    def report(self) -> list[dict[str, Any]]:
        d = self.drive_state or {}
        return [{"drive": f"wmr node {self.link.settings.drive_node_id}",
                 "nmt_state": d.get("nmt_state"), "mode": d.get("drive_mode"),
                 "fault_flags": d.get("fault_flags"),
                 "plant_channels": sorted(self.plant_channels)}]

    def stats(self) -> dict[str, Any]:
        return {}


__all__ = ["WmrProfile"]
