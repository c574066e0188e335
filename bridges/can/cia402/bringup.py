"""The ``cia402`` profile's bring-up steps, all by SDO in pre-operational: the PDO
configuration (CiA 301: disable, clear, map, count, transmission type, enable), the mode
(0x6060 = 10, checked in 0x6061), the interpolation period (0x60C2, 0x1006), the producer
heartbeat (0x1017), and the 402 state machine to Operation Enabled with each transition
checked. Every step's error names the drive, the state reached and the statusword.
"""

from __future__ import annotations

import logging
import time

import canopen

from wmr_hil.exceptions import LinkInitializationError

from . import objects as co

log = logging.getLogger(__name__)


class Cia402BringUp:
    """Mixed into :class:`~.profile.Cia402Profile` (``nodes``, ``wheels``, ``config``,
    ``statusword``, ``link``, ``_who``)."""

    def _sdo_read(self, k: int, index: int, sub: int | None = None) -> int:
        node = self.nodes[k]
        try:
            v = node.sdo[index].raw if sub is None else node.sdo[index][sub].raw
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise LinkInitializationError(
                f"{self._who(k)}: SDO read of 0x{index:04X}{'' if sub is None else f'.{sub}'} failed: {exc}") from exc
        return v

    def _sdo_write(self, k: int, index: int, value: int, sub: int | None = None) -> None:
        node = self.nodes[k]
        try:
            if sub is None:
                node.sdo[index].raw = value
            else:
                node.sdo[index][sub].raw = value
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise LinkInitializationError(
                f"{self._who(k)}: SDO write of 0x{index:04X}{'' if sub is None else f'.{sub}'} = "
                f"{value} failed: {exc}") from exc

    def _configure(self, k: int) -> None:
        """PDOs, mode, interpolation period, heartbeat: all by SDO, in pre-operational."""
        cfg, w, dt = self.config, self.wheels[k], self.link.dt_s
        n = w.node_id
        rp = [co.mapping_entry(co.CONTROLWORD, 0, 16), co.mapping_entry(co.TARGET_TORQUE, 0, 16)]
        tp1 = [co.mapping_entry(co.STATUSWORD, 0, 16), co.mapping_entry(co.VELOCITY_ACTUAL, 0, 32),
               co.mapping_entry(co.TORQUE_ACTUAL, 0, 16)]
        self._pdo(k, co.RPDO1_COMM, co.RPDO1_MAP, 0x200 + n, cfg.rpdo_transmission_type, rp)
        self._pdo(k, co.TPDO1_COMM, co.TPDO1_MAP, 0x180 + n, 1, tp1)
        if cfg.position:
            self._pdo(k, co.TPDO2_COMM, co.TPDO2_MAP, 0x280 + n, 1, [co.mapping_entry(co.POSITION_ACTUAL, 0, 32)])
        else:
            self._sdo_write(k, co.TPDO2_COMM, 0x80000000 | (0x280 + n), 1)
        self._sdo_write(k, co.TARGET_TORQUE, 0)
        self._sdo_write(k, co.MODES_OF_OPERATION, co.MODE_CST)
        end = time.monotonic() + cfg.state_timeout_s
        while (shown := self._sdo_read(k, co.MODES_DISPLAY)) != co.MODE_CST:
            if time.monotonic() > end:
                raise LinkInitializationError(
                    f"{self._who(k)}: 0x6061 shows mode {shown}, not {co.MODE_CST} (cyclic synchronous "
                    f"torque), {cfg.state_timeout_s} s after 0x6060 = {co.MODE_CST} was written "
                    f"(statusword 0x{self._sdo_read(k, co.STATUSWORD):04X})")
            time.sleep(0.002)
        value, index = co.interpolation_period(dt)
        self._sdo_write(k, co.INTERPOLATION_PERIOD, value, 1)
        self._sdo_write(k, co.INTERPOLATION_PERIOD, index, 2)
        self._sdo_write(k, co.COMM_CYCLE_PERIOD, int(round(dt * 1e6)))
        self._sdo_write(k, co.PRODUCER_HEARTBEAT, cfg.heartbeat_period_ms)

    def _pdo(self, k: int, comm: int, mapping: int, cob: int, ttype: int, entries: list[int]) -> None:
        """CiA 301 PDO configuration: disable, clear, map, count, transmission type, enable."""
        self._sdo_write(k, comm, 0x80000000 | cob, 1)
        self._sdo_write(k, mapping, 0, 0)
        for i, e in enumerate(entries, start=1):
            self._sdo_write(k, mapping, e, i)
        self._sdo_write(k, mapping, len(entries), 0)
        self._sdo_write(k, comm, ttype, 2)
        self._sdo_write(k, comm, cob, 1)

    def emcy_text(self, k: int) -> str:
        """The drive's EMCYs since its boot (or attach), oldest first: "EMCY 0x2310
        (continuous over-current; ...), error register 0x03"; "no EMCY seen"."""
        h = [(c, r) for c, r, _ in self.emcy_history[k]]
        if not h:
            return "no EMCY seen"
        return ", ".join(f"EMCY 0x{c:04X} ({co.emcy_meaning(c)}), error register 0x{r:02X}" for c, r in h)

    def _enable(self, k: int) -> None:
        """The 402 state machine to Operation Enabled, each transition checked. A drive found
        in Fault is reported with its EMCY history, then reset (controlword bit 7, rising
        edge: 0x00 then 0x80) with ``cia402.fault_reset``, else refused; the message depends
        on the drive's state only, not on which frame arrived first."""
        sw = self._sdo_read(k, co.STATUSWORD)
        st = co.state_of(sw) if self._valid(sw) else "?"
        if st == co.FAULT_REACTION_ACTIVE:  # the drive is still reacting: wait for FAULT
            end = time.monotonic() + self.config.state_timeout_s
            while st == co.FAULT_REACTION_ACTIVE and time.monotonic() < end:
                time.sleep(0.002)
                sw = self._sdo_read(k, co.STATUSWORD)
                st = co.state_of(sw) if self._valid(sw) else "?"
        if st in (co.FAULT, co.FAULT_REACTION_ACTIVE):
            found = (f"{self._who(k)}: in {st} at bring-up (statusword 0x{sw:04X}, error register "
                     f"0x{self._sdo_read(k, co.ERROR_REGISTER):02X}; {self.emcy_text(k)})")
            if not self.config.fault_reset:
                raise LinkInitializationError(
                    f"{found}; not reset: set cia402.fault_reset = true to send a fault reset "
                    f"(controlword bit 7 rising edge, 0x00 then 0x80)")
            self.bringup_faults.append(f"{found}; fault reset sent (cia402.fault_reset = true)")
            log.warning("%s", self.bringup_faults[-1])
            self._sdo_write(k, co.CONTROLWORD, 0x0000)
            self._step(k, co.CW_FAULT_RESET, co.SWITCH_ON_DISABLED, "fault reset (0x80)")
        elif any(c for c, _, _ in self.emcy_history[k]):  # an EMCY, the drive not in Fault
            self.bringup_faults.append(f"{self._who(k)}: {st} at bring-up after {self.emcy_text(k)}")
            log.warning("%s", self.bringup_faults[-1])
        for cw, want, what in ((co.CW_SHUTDOWN, co.READY_TO_SWITCH_ON, "shutdown (0x06)"),
                               (co.CW_SWITCH_ON, co.SWITCHED_ON, "switch on (0x07)"),
                               (co.CW_ENABLE_OPERATION, co.OPERATION_ENABLED, "enable operation (0x0F)")):
            self._step(k, cw, want, what)

    @staticmethod
    def _valid(sw: int) -> bool:
        try:
            co.state_of(sw)
            return True
        except ValueError:
            return False

    def _step(self, k: int, cw: int, want: str, what: str) -> None:
        self._sdo_write(k, co.CONTROLWORD, cw)
        end = time.monotonic() + self.config.state_timeout_s
        while True:
            sw = self._sdo_read(k, co.STATUSWORD)
            st = co.state_of(sw) if self._valid(sw) else "no 402 state"
            if st == want:
                self.statusword[k] = sw
                return
            if time.monotonic() > end:
                raise LinkInitializationError(
                    f"{self._who(k)}: did not reach {want} within {self.config.state_timeout_s} s "
                    f"after {what}: state reached {st}, statusword 0x{sw:04X}")
            time.sleep(0.002)
