"""Simulated CiA 402 drives (one node per wheel) serving the bench's plant.

Each drive is built from the same EDS as the controller end: canopen's ``LocalNode`` holds
its object dictionary and answers SDO; this module does the rest a drive does: NMT (boot-up,
states), its heartbeat (0x1017), the 402 state machine driven by the controlword, RPDOs
and TPDOs by the mappings written into 0x1400/0x1600 and 0x1800/0x1A00, and on every SYNC:
the bench steps the plant once with the torques the drives apply (zero unless Operation
Enabled in mode 10), then each drive sends its TPDOs and the localisation node its pose.
A plant error puts the drives in Fault and sends EMCY.

Misbehaviour for tests (``[sim] misbehave``, per wheel, ``"kind"`` or ``"kind@N"`` with N
SYNCs after the run's start): ``stays_disabled``, ``fault`` (in Fault at boot, its EMCY
0x2310 sent after the boot-up, as a drive that latched an over-current does; a fault reset,
controlword bit 7 rising, clears it and sends EMCY 0x0000),
``wrong_mode`` (0x6061 shows 9), ``no_heartbeat``, ``heartbeat_stops@N``, ``emcy@N``
(EMCY 0x2310 and Fault), ``slow@N`` (each SYNC's step takes N ms: a drive slower than the
clock, its answers late by more every cycle).
"""

from __future__ import annotations

import logging
import math
import struct
import time
from typing import Any

import can
import canopen

from ..bench import DriveOnBench, OnBench
from ..drives_config import WHEELS, WheelConfig
from . import objects as co
from .config import Cia402Config

log = logging.getLogger(__name__)

_DYNAMIC = (co.STATUSWORD, co.MODES_DISPLAY, co.VELOCITY_ACTUAL, co.POSITION_ACTUAL,
            co.TORQUE_ACTUAL, co.ERROR_REGISTER)


class SimCia402Drive(DriveOnBench):
    """One simulated CiA 402 drive (one wheel)."""

    def __init__(self, group: "SimCia402Drives", wheel: WheelConfig, misbehave: str | None):
        super().__init__(group, wheel, misbehave)
        self.node = canopen.LocalNode(self.id, group.cfg.eds)
        self.node.network = group.net
        self.node.sdo.network = group.net
        self.node._write_callbacks.remove(self.node.nmt.on_write)  # our own heartbeat producer
        self.node.add_read_callback(self._read)
        self.node.add_write_callback(self._write)
        self.bench.handlers[0x600 + self.id] = lambda m: self.node.sdo.on_request(m.arbitration_id, m.data, m.timestamp)
        self.nmt = 0x00
        self.state = co.NOT_READY
        self.controlword = 0
        self.target = 0
        self.mode = 0
        self.error_register = 0
        #: motor shaft [rad]; from ``sim.position_start_turns`` at power-up and reset
        self.angle_rad = group.cfg.sim.position_start_turns * 2.0 * math.pi
        self.applied_permille = 0
        self.hb_period_s = 0.0
        self.hb_silent = self.kind == "no_heartbeat"
        self._rpdo: tuple[int, struct.Struct, list[int]] | None = None
        self._tpdos: list[tuple[int, int, struct.Struct, list[int]]] = []
        self.bench.add_timer(self._heartbeat, 0.01)

    # -- the object dictionary -------------------------------------------------------------
    def _od(self, index: int, sub: int = 0) -> int:
        return self.node.sdo[index].raw if sub == 0 and not isinstance(
            self.node.object_dictionary[index], (canopen.objectdictionary.ODRecord,
                                                 canopen.objectdictionary.ODArray)) \
            else self.node.sdo[index][sub].raw

    def statusword(self) -> int:
        return co.STATUSWORD_OF[self.state] | (0x0010 if self.state == co.OPERATION_ENABLED else 0)

    def mode_display(self) -> int:
        return 9 if self.kind == "wrong_mode" else self.mode

    def velocity_raw(self) -> int:
        m = self.bench.m
        if m is None:
            return 0
        w = m.wheel_left_radps if self.wheel.name == "left" else m.wheel_right_radps
        return int(round(self.wheel.motor_speed(w) / self.group.vel_unit))

    def position_raw(self) -> int:
        c = int(round(self.angle_rad * self.group.cfg.encoder_counts_per_rev / (2.0 * math.pi)))
        return (c + 2 ** 31) % 2 ** 32 - 2 ** 31

    def _value(self, index: int) -> int:
        if index == co.STATUSWORD:
            return self.statusword()
        if index == co.MODES_DISPLAY:
            return self.mode_display()
        if index == co.VELOCITY_ACTUAL:
            return self.velocity_raw()
        if index == co.POSITION_ACTUAL:
            return self.position_raw()
        if index == co.TORQUE_ACTUAL:
            return self.applied_permille
        if index == co.ERROR_REGISTER:
            return self.error_register
        return self._od(index)

    def _read(self, index: int, subindex: int, od: Any) -> int | None:
        return self._value(index) if index in _DYNAMIC else None

    def _write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        v = od.decode_raw(data)
        if index == co.CONTROLWORD:
            self.on_controlword(v)
        elif index == co.TARGET_TORQUE:
            self.target = v
        elif index == co.MODES_OF_OPERATION:
            self.mode = v
        elif index == co.PRODUCER_HEARTBEAT:
            self.hb_period_s = v / 1000.0

    # -- NMT, heartbeat, state machine -----------------------------------------------------
    def on_nmt(self, cmd: int) -> None:
        if cmd in (co.NMT_RESET_NODE, co.NMT_RESET_COMM):
            if cmd == co.NMT_RESET_NODE:
                self.bench.reset()
                self.state = co.FAULT if self.kind == "fault" else co.SWITCH_ON_DISABLED
                self.controlword = self.target = self.mode = 0
                self.error_register = 0
                self.angle_rad = self.group.cfg.sim.position_start_turns * 2.0 * math.pi
                self.node.data_store.clear()
                self.hb_period_s = self._od(co.PRODUCER_HEARTBEAT) / 1000.0
            self.nmt = 0x7F
            self.bench.send(0x700 + self.id, b"\x00")  # boot-up
            if self.state == co.FAULT:  # the fault it booted with, as a real drive reports it
                self.error_register = 0x03  # generic, current
                self.bench.send(0x80 + self.id, co.encode_emcy(0x2310, self.error_register))
        elif cmd == co.NMT_START:
            self.nmt = 0x05
            self._build_pdos()
        elif cmd == co.NMT_STOP:
            self.nmt = 0x04
        elif cmd == co.NMT_PRE_OPERATIONAL:
            self.nmt = 0x7F

    def _heartbeat(self, _now: float) -> float | None:
        if self.hb_period_s <= 0 or self.hb_silent or self.nmt == 0x00:
            return None
        self.bench.send(0x700 + self.id, bytes([self.nmt]))
        return self.hb_period_s

    def on_controlword(self, cw: int) -> None:
        prev, self.controlword = self.controlword, cw
        if self.kind == "stays_disabled" and self.state == co.SWITCH_ON_DISABLED and cw & 0x80 == 0:
            return
        if self.state == co.FAULT and cw & 0x80:
            if prev & 0x80:  # CiA 402: fault reset is the rising edge of bit 7, not its level
                return
            self.error_register = 0
            self.bench.send(0x80 + self.id, co.encode_emcy(0x0000, 0))  # error reset
        self.state = co.next_state(self.state, cw)

    # -- PDOs --------------------------------------------------------------------------------
    def _fields(self, map_index: int) -> tuple[struct.Struct, list[int]]:
        n = self._od(map_index, 0)
        entries = [co.split_entry(self._od(map_index, k)) for k in range(1, n + 1)]
        od = self.node.object_dictionary
        fmt = co.pdo_format([(bits, od[i].data_type in (0x2, 0x3, 0x4)) for i, _, bits in entries])
        return fmt, [i for i, _, _ in entries]

    def _build_pdos(self) -> None:
        cob = self._od(co.RPDO1_COMM, 1)
        self._rpdo = None
        if not cob & 0x80000000:
            fmt, idx = self._fields(co.RPDO1_MAP)
            self._rpdo = (cob & 0x7FF, fmt, idx)
            self.bench.handlers[cob & 0x7FF] = self._on_rpdo
        self._tpdos = []
        for comm, mp in ((co.TPDO1_COMM, co.TPDO1_MAP), (co.TPDO2_COMM, co.TPDO2_MAP)):
            cob = self._od(comm, 1)
            if cob & 0x80000000:
                continue
            fmt, idx = self._fields(mp)
            self._tpdos.append((cob & 0x7FF, self._od(comm, 2), fmt, idx))

    def _on_rpdo(self, msg: can.Message) -> None:
        if self.nmt != 0x05 or self._rpdo is None:
            return
        _, fmt, idx = self._rpdo
        if len(msg.data) != fmt.size:
            raise ValueError(f"RPDO of node {self.id}: {len(msg.data)} bytes, mapping has {fmt.size}")
        for index, v in zip(idx, fmt.unpack(msg.data)):
            if index == co.CONTROLWORD:
                if v != self.controlword:
                    self.on_controlword(v)
            elif index == co.TARGET_TORQUE:
                self.target = v
            else:
                self.node.data_store.setdefault(index, {})[0] = self.node.object_dictionary[index].encode_raw(v)

    def send_tpdos(self, sync_count: int) -> None:
        if self.nmt != 0x05:
            return
        for cob, ttype, fmt, idx in self._tpdos:
            if 1 <= ttype <= 240 and sync_count % ttype == 0:
                self.bench.send(cob, fmt.pack(*(self._value(i) for i in idx)))

    # -- the cycle ---------------------------------------------------------------------------
    def wheel_torque(self) -> float:
        """The wheel torque this drive applies over the coming step (the paper's sign)."""
        if self.nmt != 0x05 or self.state != co.OPERATION_ENABLED or self.mode_display() != co.MODE_CST:
            self.applied_permille = 0
            return 0.0
        mx = self._od(co.MAX_TORQUE)
        self.applied_permille = max(-mx, min(mx, self.target))
        return self.wheel.wheel_torque(co.permille_to_torque(self.applied_permille,
                                                             self._od(co.RATED_TORQUE)))

    def after_step(self, h_s: float) -> None:
        """The motor shaft's angle over the step: the trapezoid of the wheel speed at its
        start and end (exact for the paper's plant: constant torque, linear speed)."""
        b = self.bench
        left = self.wheel.name == "left"
        w = b.m.wheel_left_radps if left else b.m.wheel_right_radps
        p = b.m_prev
        w0 = w if p is None else (p.wheel_left_radps if left else p.wheel_right_radps)
        self.angle_rad += self.wheel.motor_speed(0.5 * (w0 + w)) * h_s

    def fault(self, code: int, register: int) -> None:
        self.state = co.FAULT
        self.error_register = register
        self.bench.send(0x80 + self.id, co.encode_emcy(code, register))


class SimCia402Drives(OnBench):
    """The two simulated drives of one bench, and what they share: SYNC and NMT."""

    def add_drives(self, cfg: Cia402Config, mode: str, dt_s: float) -> None:
        # dt_s: unused, a CiA 402 drive takes its step from 0x60C2
        self.net = canopen.Network(self.bench.bus)  # SDO responses go out through it; no notifier
        self.vel_unit = cfg.velocity_unit_radps()
        self.drives = [SimCia402Drive(self, cfg.wheels[w], cfg.sim.misbehave.get(w)) for w in WHEELS]
        self.by_id = {d.id: d for d in self.drives}
        self.bench.handlers[0x000] = self._on_nmt
        self.bench.handlers[0x080] = self._on_sync
        self.sync_count = 0
        self.bench.on_reset.append(self._on_reset)
        for d in self.drives:  # power-on: boot-up, then pre-operational
            d.on_nmt(co.NMT_RESET_NODE)

    def _on_reset(self) -> None:
        self.sync_count = 0

    def _on_nmt(self, msg: can.Message) -> None:
        if len(msg.data) != 2:
            raise ValueError(f"NMT: expected 2 bytes, got {len(msg.data)}")
        cmd, target = msg.data[0], msg.data[1]
        for d in self.drives:
            if target in (0, d.id):
                d.on_nmt(cmd)

    def _on_sync(self, msg: can.Message) -> None:
        drives = self.drives
        if not any(d.nmt == 0x05 for d in drives):
            return
        b = self.bench
        if b.plant_error is not None:
            return
        self.sync_count += 1
        n = self.sync_count
        for d in drives:  # misbehaviour scheduled in SYNCs after the run's start
            if d.after and n == d.after:
                if d.kind == "emcy":
                    d.fault(0x2310, 0x03)
                elif d.kind == "heartbeat_stops":
                    d.hb_silent = True
        for d in drives:
            if d.kind == "slow":
                time.sleep(d.after * 1e-3)
        tl, tr = drives[0].wheel_torque(), drives[1].wheel_torque()
        dl = drives[0]
        period = dl._od(co.INTERPOLATION_PERIOD, 1) * 10.0 ** dl._od(co.INTERPOLATION_PERIOD, 2)
        h = b.step_h(period)
        if b.step(tl, tr, h) is None:
            for d in drives:
                d.fault(0xFF00, 0x01)  # device specific: the simulated plant failed
            return
        for d in drives:
            d.after_step(h)
            d.send_tpdos(n)
        b.send_pose(n & 0xFF)  # the localisation node counts SYNCs since the run's start

    def stats(self) -> dict[str, int]:
        out = super().stats()
        out["syncs"] = self.sync_count
        return out

