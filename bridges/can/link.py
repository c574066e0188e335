"""The controller end: :class:`CanLink`, the :class:`~wmr_hil.link.Link` the loop uses."""

from __future__ import annotations

import collections
import logging
import math
import subprocess
import sys
import time
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any

import can

from wmr_hil.exceptions import LinkInitializationError, LinkOperationError, LinkTimeoutError
from wmr_hil.link import Link
from wmr_hil.params import InitialState, RobotParams
from wmr_hil.signals import PLANT_CHANNELS, Measurement

from .cli import node_cli_args
from .busload import _load_text, schedule_load
from .faultbus import FaultInjectingBus, describe_error_frame, open_bus
from .framelog import _FrameLog
from .node import CanDriveNode
from .plants import channels_of, make_plant_factory
from .protocol import Protocol
from .settings import (
    CMD_START,
    CMD_STOP,
    CYCLE_RX,
    FAULT_PLANT,
    MODE_CODE,
    NMT_OPERATIONAL,
    NMT_STOPPED,
    PLANT_FAULT_FRAMES,
    CanSettings,
    load_settings,
)

log = logging.getLogger(__name__)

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
