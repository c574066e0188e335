"""Profile ``cia402``: CANopen CiA 402 drives in cyclic synchronous torque mode (CST), one
node per wheel, through the ``canopen`` package (SDO client, NMT, object dictionaries from
the drives' EDS). See ``docs/drives.md``.

Bring-up (per drive, at :meth:`start`): NMT reset node (``cia402.reset_on_start``) and its
boot-up; the PDOs configured by SDO (RPDO1: controlword + target torque; TPDO1 on SYNC:
statusword + velocity actual + torque actual; TPDO2 on SYNC: position actual, optional);
0x6060 = 10 checked in 0x6061; 0x60C2 = the control period (and 0x1006); 0x1017; NMT
operational; the 402 state machine to Operation Enabled (shutdown 0x06, switch on 0x07,
enable operation 0x0F), fault reset (0x80) on request. Every step has a timeout whose
error names the drive, the state reached and the statusword.

Cyclic (hot path): RPDO1 per drive (target torque in per mille of 0x6076, clamped to
0x6072), then SYNC; the answer is both TPDO1s (and the pose frames with ``pose.source =
"can"``). Supervision: the drives' heartbeats (our own consumer: a drive silent for
``cia402.heartbeat_timeout_s`` is a safe stop), EMCY (a safe stop naming the code and its
meaning), a statusword leaving Operation Enabled, a drive leaving NMT operational.
Stop: target torque 0, shutdown (0x06), NMT pre-operational.
"""

from __future__ import annotations

import logging
import struct
import time
from typing import Any

import can
import canopen

from wmr_hil.exceptions import LinkInitializationError

from ..realdrive import RealDriveProfile
from ..senders import FeedbackBudget, wall_cap
from . import objects as co
from .bringup import Cia402BringUp
from .config import Cia402Config, load_cia402_config

log = logging.getLogger(__name__)

_TPDO1 = struct.Struct("<Hih")   # statusword, velocity actual, torque actual
_RPDO1 = struct.Struct("<Hh")    # controlword, target torque


def decode_tpdo1(data: bytes) -> tuple[int, int, int]:
    """TPDO1 as this profile maps it: (statusword, velocity actual, torque actual)."""
    if len(data) != 8:
        raise ValueError(f"TPDO1: expected 8 bytes, got {len(data)}")
    return _TPDO1.unpack(data)


def encode_rpdo1(controlword: int, target_torque_permille: int) -> bytes:
    return _RPDO1.pack(controlword, target_torque_permille)


_I32 = struct.Struct("<i")


def _i32(v: int) -> int:
    """An SDO-read 0x6064 (canopen gives the EDS's INTEGER32 signed; be sure)."""
    return (v + 0x80000000) % 0x100000000 - 0x80000000

_K_TL, _K_TR, _K_HB, _K_EMCY, _K_POS = range(5)


class _LinkBus:
    """What canopen's Network sends through: the link's own (logged, fault-wrapped) send."""

    def __init__(self, link: Any):
        self._link = link

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._link.send(msg)


class Cia402Profile(Cia402BringUp, RealDriveProfile):
    name = "cia402"
    BRIDGE_HELP = "serve two simulated CiA 402 drives (CST) and a localisation node on a CAN bus"
    SIM = "wmr_hil.bridges.can.cia402.sim:SimCia402Drives"
    load_config = staticmethod(load_cia402_config)

    def __init__(self, link: Any, config: Cia402Config | None):
        super().__init__(link, config)
        cfg = self.config
        self.net = canopen.Network(_LinkBus(link))
        self.nodes: list[canopen.RemoteNode] = []
        for w in self.wheels:
            node = canopen.RemoteNode(w.node_id, cfg.eds)
            node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout_s
            node.sdo.MAX_RETRIES = 2
            self.net.add_node(node)
            self.nodes.append(node)
        self.vel_unit = cfg.velocity_unit_radps()
        #: wheel rad/s per unit of 0x606C, sign and gear included, per wheel
        self._vel_k = [w.wheel_speed_per_motor(self.vel_unit) for w in self.wheels]
        #: motor N m per wheel N m, per wheel
        self._tau_k = [w.motor_torque_per_wheel() for w in self.wheels]
        self.rated_mnm = [1000, 1000]
        self.max_permille = [1000, 1000]
        ids = [w.node_id for w in self.wheels]
        kind = {0x180 + ids[0]: _K_TL, 0x180 + ids[1]: _K_TR,
                0x700 + ids[0]: _K_HB, 0x700 + ids[1]: _K_HB,
                0x080 + ids[0]: _K_EMCY, 0x080 + ids[1]: _K_EMCY}
        if cfg.position:
            kind[0x280 + ids[0]] = kind[0x280 + ids[1]] = _K_POS
        self._kind = kind
        self._wheel_of = {i: k for k, i in enumerate(ids)}
        tpdos = {0x180 + n: f"TPDO1 of {self._who(k)}" for k, n in enumerate(ids)}
        if cfg.position:
            tpdos.update({0x280 + n: f"TPDO2 of {self._who(k)}" for k, n in enumerate(ids)})
        # wall clock: a drive (or this host's drive thread) late by many cycles answers
        # them in a burst; those answers are lateness, not a second sender, so the grants
        # reach over the whole late horizon (a lag beyond it is the loop's plant-lag stop)
        self._budget = FeedbackBudget(link, tpdos, 2 if self._lockstep else
                                      wall_cap(link.dt_s, link.settings.response_timeout_s),
                                      "one per SYNC sent (transmission type 1)")
        self._sdo_ids = {0x580 + i for i in ids}
        self._rpdo_ids = [0x200 + i for i in ids]
        self._sync_data = b"" if not cfg.sync_counter_overflow else None
        self._sync_n = 0
        self.statusword = [0, 0]
        self.position_raw = [0, 0]
        #: wheel rad (the paper's sense) per increment of 0x6064, per wheel; the position
        #: unwrapped (int32 increments summed since the start)
        self._pos_k = [w.wheel_angle_per_count(cfg.encoder_counts_per_rev) for w in self.wheels]
        self._pos_sum = [0, 0]
        self.torque_actual = [0, 0]
        self._hb_state: list[int | None] = [None, None]
        self._boot = [False, False]
        #: per drive, the EMCYs seen outside the cyclic phase (code, error register, data),
        #: reported at bring-up; what bring-up found and did, for the report and the JSON
        self.emcy_history: list[list[tuple[int, int, bytes]]] = [[], []]
        self.bringup_faults: list[str] = []

    # -- set-up ----------------------------------------------------------------------------
    def _find_drives(self, deadline: float) -> None:
        """Both drives (0x1000 by SDO: a CiA 402 device); 0x6076 / 0x6072 / 0x6502 read."""
        lk = self.link
        s = lk.settings
        for k in range(2):
            while True:
                lk.check_process()
                try:
                    dev = self.nodes[k].sdo[co.DEVICE_TYPE].raw
                    break
                except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
                    if time.monotonic() > deadline:
                        raise LinkInitializationError(
                            f"{self._who(k)}: no answer to an SDO read of 0x1000 on "
                            f"{s.interface} '{s.channel}' within {s.start_timeout_s} s ({exc})") from exc
            if dev & 0xFFFF != co.PROFILE_402:
                raise LinkInitializationError(
                    f"{self._who(k)}: 0x1000 device type 0x{dev:08X} is not a CiA 402 drive "
                    f"(low word 0x{co.PROFILE_402:04X} expected)")
            modes = self._sdo_read(k, co.SUPPORTED_MODES)
            if not modes & co.SUPPORTED_CST_BIT:
                raise LinkInitializationError(
                    f"{self._who(k)}: 0x6502 supported drive modes 0x{modes:08X} lack cyclic "
                    f"synchronous torque (bit 9)")
            self.rated_mnm[k] = self._sdo_read(k, co.RATED_TORQUE)
            self.max_permille[k] = self._sdo_read(k, co.MAX_TORQUE)
            if self.rated_mnm[k] <= 0:
                raise LinkInitializationError(f"{self._who(k)}: 0x6076 motor rated torque is "
                                              f"{self.rated_mnm[k]} mN m (must be > 0)")

    def _new_start(self) -> None:
        self._hb_state = [None, None]
        self._sync_n = 0
        self.bringup_faults = []
        if self.config.reset_on_start:  # a new boot: what it reports is the history now
            self.emcy_history = [[], []]

    def _bring_up(self) -> tuple[float, float]:
        cfg = self.config
        if cfg.reset_on_start:
            self._boot = [False, False]
            for k, w in enumerate(self.wheels):
                self.net.send_message(0x000, bytes([co.NMT_RESET_NODE, w.node_id]))
            self._wait(lambda: all(self._boot), cfg.state_timeout_s,
                       lambda: f"cia402: no boot-up after NMT reset node from "
                               f"{', '.join(self._who(k) for k in range(2) if not self._boot[k])}")
        else:
            for w in self.wheels:
                self.net.send_message(0x000, bytes([co.NMT_PRE_OPERATIONAL, w.node_id]))
        for k in range(2):
            self._configure(k)
        if cfg.sync_counter_overflow:
            for k in range(2):
                self._sdo_write(k, co.SYNC_OVERFLOW, cfg.sync_counter_overflow)
        t0 = time.monotonic()
        self._wait(lambda: all(s is not None for s in self._hb_state), cfg.state_timeout_s,
                   lambda: "cia402: no heartbeat after 0x1017 was written from "
                           + ", ".join(self._who(k) for k in range(2) if self._hb_state[k] is None))
        for w in self.wheels:
            self.net.send_message(0x000, bytes([co.NMT_START, w.node_id]))
        for k in range(2):
            self._enable(k)
        wl, wr = (self._sdo_read(k, co.VELOCITY_ACTUAL) * self._vel_k[k] for k in range(2))
        if cfg.position:
            self.position_raw = [_i32(self._sdo_read(k, co.POSITION_ACTUAL)) for k in range(2)]
            self._pos_sum = [0, 0]
            self._q = [0.0, 0.0]
        log.info("cia402: both drives in OPERATION ENABLED after %.3f s", time.monotonic() - t0)
        self._sync_n = 0
        return wl, wr

    # -- the cycle (hot path) --------------------------------------------------------------
    def send_cycle(self, tau_left_nm: float, tau_right_nm: float) -> None:
        if self._pf_dirty:
            self._send_plant_faults()
        p, k, rated, mx = co.torque_to_permille, self._tau_k, self.rated_mnm, self.max_permille
        send = self.link.send
        send(can.Message(arbitration_id=self._rpdo_ids[0], is_extended_id=False, is_rx=False,
                         data=_RPDO1.pack(co.CW_ENABLE_OPERATION, p(tau_left_nm * k[0], rated[0], mx[0]))))
        send(can.Message(arbitration_id=self._rpdo_ids[1], is_extended_id=False, is_rx=False,
                         data=_RPDO1.pack(co.CW_ENABLE_OPERATION, p(tau_right_nm * k[1], rated[1], mx[1]))))
        self._sync_n = n = self._sync_n + 1
        ov = self.config.sync_counter_overflow
        self._mark_tx()
        self._budget.grant(self._tx_wall)
        send(can.Message(arbitration_id=0x080, is_extended_id=False, is_rx=False,
                         data=self._sync_data if ov == 0 else bytes([(n - 1) % ov + 1])))

    def _on_own(self, f: can.Message, fid: int, k: Any, data: bytes) -> bool:
        if self._cyclic and k != _K_HB and k != _K_EMCY and not self._budget.admit(fid, data, f.timestamp):
            return False  # a TPDO no SYNC of ours explains (two senders: counted, judged)
        if k == _K_TL or k == _K_TR:
            w = 0 if k == _K_TL else 1
            sw, vel, tq = decode_tpdo1(data)
            self.statusword[w] = sw
            self.torque_actual[w] = tq
            if self._cyclic and sw & 0x6F != 0x27:
                self._left_enabled(w, sw)
            if w == 0:
                self._wl = vel * self._vel_k[0]
            else:
                self._wr = vel * self._vel_k[1]
        elif k == _K_HB:
            self._on_heartbeat(self._wheel_of[fid - 0x700], data, f.timestamp)
            return False
        elif k == _K_EMCY:
            self._on_emcy(self._wheel_of[fid - 0x080], data)
            return False
        else:  # _K_POS
            if len(data) != 4:
                raise ValueError(f"TPDO2: expected 4 bytes, got {len(data)}")
            w = self._wheel_of[fid - 0x280]
            raw = _I32.unpack(data)[0]
            # int32 increments wrap: the step since the last one, modulo 2^32
            self._pos_sum[w] += (raw - self.position_raw[w] + 0x80000000) % 0x100000000 - 0x80000000
            self.position_raw[w] = raw
            self._q[w] = self._pos_sum[w] * self._pos_k[w]
        return True

    def _unlisted(self, f: can.Message, fid: int, data: bytes) -> None:
        if fid in self._sdo_ids and not f.is_remote_frame:
            self.net.notify(fid, data, f.timestamp)  # SDO (bring-up, drives check)
        else:
            self.link.count("unknown_id")

    @staticmethod
    def reports_position(config: Any) -> bool:
        return bool(config.position)  # 0x6064 in TPDO2, on SYNC

    @classmethod
    def check_dbc(cls, path: Any) -> dict[str, Any] | None:
        """``validate``: the DBCs written for this profile's logs (logdecode.py)."""
        from ..logdecode import check_dbc
        return check_dbc(path)

    def _left_enabled(self, w: int, sw: int) -> None:
        st = co.state_of(sw) if self._valid(sw) else "no 402 state"
        self.link.fail(f"{self._who(w)}: statusword 0x{sw:04X} shows {st}: the drive left "
                        f"OPERATION ENABLED; stopping the run")

    def _on_heartbeat(self, w: int, data: bytes, ts: float) -> None:
        if len(data) != 1:
            raise ValueError(f"heartbeat: expected 1 byte, got {len(data)}")
        state = data[0]
        if state == 0x00:  # boot-up
            self._boot[w] = True
            if self._cyclic:
                self.link.fail(f"{self._who(w)}: booted (reset) during the run; stopping the run")
            return
        self._hb_state[w] = state
        self._heartbeat_seen(w, ts)
        if self._cyclic and state != 0x05:
            self.link.fail(f"{self._who(w)}: heartbeat shows NMT {co.NMT_STATES.get(state, hex(state))}, "
                            f"not OPERATIONAL; stopping the run")

    def _on_emcy(self, w: int, data: bytes) -> None:
        code, reg, extra = co.decode_emcy(data)
        if not self._cyclic:  # bring-up, attach: kept, and judged with the drive's state
            h = self.emcy_history[w]
            h.append((code, reg, extra))
            del h[:-8]
            if code:
                log.warning("%s: EMCY 0x%04X (%s), error register 0x%02X, outside the run",
                            self._who(w), code, co.emcy_meaning(code), reg)
            return
        if code == 0x0000:
            return  # error reset / no error
        self.link.fail(f"{self._who(w)}: EMCY 0x{code:04X} ({co.emcy_meaning(code)}), error register "
                        f"0x{reg:02X}, data {extra.hex()}; stopping the run")

    # -- stop ------------------------------------------------------------------------------
    def _rpdos(self, cw: int) -> None:
        self._budget.grant(time.time())  # the SYNC below: one more TPDO of each drive
        for rid in self._rpdo_ids:
            self.link.send_quiet(can.Message(arbitration_id=rid, is_extended_id=False, is_rx=False,
                                              data=_RPDO1.pack(cw, 0)))
        self.link.send_quiet(can.Message(arbitration_id=0x080, is_extended_id=False, is_rx=False,
                                          data=b"" if not self.config.sync_counter_overflow else b"\x01"))

    def command_zero(self) -> None:
        """Target torque 0 on both drives (RPDO, then a SYNC so a synchronous RPDO applies)."""
        self._rpdos(co.CW_ENABLE_OPERATION)

    def stop(self) -> None:
        """Torque 0, then shutdown (0x06: the power stage off), then NMT pre-operational."""
        self._cyclic = False
        self._rpdos(co.CW_ENABLE_OPERATION)
        self._rpdos(co.CW_SHUTDOWN)
        for w in self.wheels:
            self.link.send_quiet(can.Message(arbitration_id=0x000, is_extended_id=False, is_rx=False,
                                              data=bytes([co.NMT_PRE_OPERATIONAL, w.node_id])))

    # -- reporting -------------------------------------------------------------------------
    def schedule(self) -> dict[str, Any]:
        per = [("RPDO1 left", 4), ("RPDO1 right", 4), ("SYNC", 1 if self.config.sync_counter_overflow else 0),
               ("TPDO1 left", 8), ("TPDO1 right", 8)]
        if self.config.position:
            per += [("TPDO2 left", 4), ("TPDO2 right", 4)]
        pose, on_change = self._pose_schedule()
        hz = 1000.0 / self.config.heartbeat_period_ms
        periodic = [("Heartbeat left", 1, hz), ("Heartbeat right", 1, hz)]
        return {"per_tick": per + pose, "periodic": periodic, "on_change": on_change}

    def report(self) -> list[dict[str, Any]]:
        """Each drive, read by SDO: NMT state, mode, statusword, heartbeat period, errors."""
        out = []
        with self.pumping():
            time.sleep(1.5e-3 * self.config.heartbeat_period_ms)  # a heartbeat of the present state
            for k, w in enumerate(self.wheels):
                d: dict[str, Any] = {"drive": self._who(k), "wheel": w.name, "node_id": w.node_id}
                try:
                    sw = self._sdo_read(k, co.STATUSWORD)
                    d.update(statusword=f"0x{sw:04X}", state=co.state_of(sw) if self._valid(sw) else "?",
                             mode=self._sdo_read(k, co.MODES_DISPLAY),
                             heartbeat_ms=self._sdo_read(k, co.PRODUCER_HEARTBEAT),
                             error_register=f"0x{self._sdo_read(k, co.ERROR_REGISTER):02X}",
                             rated_torque_mnm=self.rated_mnm[k], max_torque_permille=self.max_permille[k])
                except LinkInitializationError as exc:
                    d["error"] = str(exc)
                st = self._hb_state[k]
                d["nmt_state"] = co.NMT_STATES.get(st, "no heartbeat seen" if st is None else hex(st))
                d["emcy_seen"] = self.emcy_text(k)
                found = [n for n in self.bringup_faults if n.startswith(self._who(k) + ":")]
                d["at_bring_up"] = "; ".join(found) or "no fault"
                out.append(d)
        return out

    def stats(self) -> dict[str, Any]:
        return {"syncs": self._sync_n}
