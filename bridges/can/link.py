"""The controller end: :class:`CanLink`, the :class:`~wmr_hil.seam.link.Link` the loop uses.

The link owns the bus (opened here, or injected), the frame log, the fault-injecting bus
wrapper, the simulated drive side it starts (a thread or a process) and the loop's timing;
the drive profile (``link.profile``, one of :data:`~.registry.DRIVE_PROFILES`) owns the
protocol and reaches the link only through :class:`~.port.LinkPort` (implemented in
:mod:`.linkport`). In lockstep the link sends the cycle and blocks until the profile says
the measurement is complete; in wall mode it drains what arrived (never blocking), sends
the cycle and returns the freshest measurement.
"""

from __future__ import annotations

import collections
import logging
import math
import subprocess
import sys
import time
import warnings
from dataclasses import fields
from inspect import signature
from pathlib import Path
from typing import Any

import can

from wmr_hil.exceptions import LinkConfigError, LinkInitializationError, LinkOperationError, LinkTimeoutError
from wmr_hil.seam.link import ConfigKind, Link
from wmr_hil.control.kinematics import Kinematics
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.run.procs import spawn, stop as stop_child
from wmr_hil.control.signals import Measurement

from .busload import load_text, profile_load
from .check import check_link_config
from .faultbus import FaultInjectingBus, open_bus
from .framelog import _FrameLog
from .linkport import LinkPortMixin
from .plants import make_plant_factory, served_plant
from .registry import profile_class
from .settings import CanSettings, load_settings

log = logging.getLogger(__name__)


class CanLink(LinkPortMixin, Link):
    """The plant behind a CAN bus: two wheel drives and a pose source (see the module doc).

    ``mode``: ``lockstep`` (cycle-triggered, deterministic) or ``wall`` (drives on their own
    clock, :meth:`exchange` never blocks). ``node``: ``thread`` / ``process`` starts the
    profile's simulated drive side serving ``plant`` (``fmu`` or ``reference``);
    ``external`` expects drives on the bus. Settings come from ``link_config`` (default
    ``configs/can/can.toml``); keywords override them. ``bus`` (tests) injects an already
    open python-can bus. ``log_file`` (.blf .asc .log) records every frame both ways.
    """

    #: ``wmr-hil validate`` on a link config (through the link registry)
    check_config = staticmethod(check_link_config)
    config_kinds = (ConfigKind("CAN database", "a CAN database (.dbc)", suffixes=(".dbc",), rank=20),
                    ConfigKind("CAN link config", "a CAN link config ([bus], [nodes], [link])",
                               any_of=frozenset(("bus", "nodes", "link")), not_in_scenario=True,
                               rank=50))
    cli_options = {"plant_config": "plant_config", "link_config": "link_config",
                   "can_log": "log_file"}
    node_cli = "wmr_hil.bridges.can.cli:register_cli"

    name = "can"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 dt_s: float = 1e-3, plant_config: Any = None, mode: str | None = None,
                 interface: str | None = None, channel: str | None = None,
                 bitrate: int | None = None, node: str | None = None, plant: str | None = None,
                 log_file: str | Path | None = None, link_config: str | Path | None = None,
                 rk4_step_s: float = 1e-3, bus: can.BusABC | None = None,
                 **overrides: Any):
        known = {f.name for f in fields(CanSettings)} - {"profile_config"}
        unknown = sorted(set(overrides) - known)
        if unknown:  # refused by name, never dropped
            takes = {p for p in signature(CanLink.__init__).parameters if p not in ("self", "overrides")}
            raise LinkConfigError(
                f"can link: unknown option(s) {', '.join(unknown)}; the can link takes: "
                f"{', '.join(sorted(takes | known))}")
        self.settings = s = load_settings(
            link_config, mode=mode, interface=interface, channel=channel, bitrate=bitrate,
            node=node, plant=plant, **overrides)
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise LinkConfigError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self.dt_ns = int(round(dt_s * 1e9))
        if not 1 <= self.dt_ns < 2 ** 32:
            raise LinkConfigError(f"dt_s: must be 1 ns .. 4.29 s (NodeCommand.dt_ns), got {dt_s!r}")
        self.robot = robot if robot is not None else RobotParams()
        self.initial = initial if initial is not None else InitialState()
        if plant_config is not None and (s.node == "external" or s.plant != "fmu"):
            raise LinkConfigError(  # a plant file that nothing here would read
                f"plant_config: {plant_config!s}: the drive node "
                + ("is external (not started by this link)" if s.node == "external" else
                   f"serves the '{s.plant}' plant (link.plant)")
                + ", so the plant file would do nothing; it is for link.plant = 'fmu' with a "
                "node this link starts")
        self.plant_config = plant_config
        self._served: dict[str, Any] | None = None
        self.link_config = link_config
        self.log_file = log_file
        self.rk4_step_s = rk4_step_s
        self.time_mode = s.mode
        self.plant_channels = frozenset()

        # state, counters (the profile updates them through the LinkPort)
        self.counts = collections.Counter()
        self.rx_count = 0
        self.rx_monotonic_ns = 0
        self.frames_lost = 0
        self.latency_ns: collections.deque[int] = collections.deque(maxlen=s.latency_samples)
        self._error: str | None = None
        self._t = 0.0
        self._t0_ns = 0
        self._latest: Measurement | None = None
        self._returned_rx = 0
        self._n_exchange = 0
        self._started = False
        self._node: Any = None
        #: an inline simulated node's service call (see _start_node), else None
        self._pump: Any = None
        self._node_stats: dict[str, int] | None = None
        self._proc: subprocess.Popen | None = None
        self._flog: _FrameLog | None = None
        self._own_bus = bus is None
        self._bus: can.BusABC | None = None
        self._kin_body = Kinematics.of(self.robot).body

        self.profile = profile_class(s.profile)(self, s.profile_config)
        self._pon = self.profile.on_frame
        self._sup_tick = bool(self.profile.supervise_every_tick)
        self._load = profile_load(self.profile.schedule(), 1.0 / self.dt_s, s.bitrate,
                                  s.load_warn, s.load_refuse)
        if self._load["status"] == "refuse":  # bad input: the settings cannot carry the rate
            raise LinkConfigError(
                f"can: the schedule does not fit the bus: {load_text(self._load)} > "
                f"{100 * s.load_refuse:.0f} %; lower the rate or raise bus.bitrate")
        if self._load["status"] == "warn":
            warnings.warn(f"can: bus load above {100 * s.load_warn:.0f} %: {load_text(self._load)}",
                          RuntimeWarning, stacklevel=2)
        log.info("can: bus load %s", load_text(self._load))
        try:
            self._bus = bus if bus is not None else open_bus(s.interface, s.channel, s.bitrate)
            if log_file is not None:
                self._flog = _FrameLog(log_file, s.channel)
            self._start_node()
            self.profile.attach()
            self.plant_channels = self.profile.plant_channels
        except BaseException:
            self._release()
            raise

    # -- set-up -----------------------------------------------------------------------------
    def _start_node(self) -> None:
        s = self.settings
        if s.node == "thread":
            factory = make_plant_factory(s.plant, self.robot, self.initial, self.plant_config,
                                         self.rk4_step_s)
            sim = type(self.profile).make_sim(s, factory, dt_s=self.dt_s)
            if (s.inline_node and s.interface == "virtual" and s.mode == "lockstep"
                    and hasattr(sim, "pump")):
                # link.inline_node: the virtual bus lives in this process and lockstep waits
                # for the answer anyway: serve the node on the caller's thread (after each
                # send, before each receive); the frames still cross the bus
                self._node, self._pump = sim, sim.pump
            else:
                self._node = sim.start_thread()
        elif s.node == "process":
            if s.interface == "virtual":
                raise LinkConfigError(
                    "link.node: 'process' cannot serve the virtual interface (it exists inside one "
                    "process only); use node='thread', or a real bus such as socketcan vcan0")
            cmd = [sys.executable, "-m", "wmr_hil.bridges.can", *self.profile.sim_command()]
            self._proc = spawn(cmd, "link.node", stdout=subprocess.DEVNULL)  # dies with us

    # -- fault layer hooks (CAN-only bus faults, see wmr_hil.seam.faults) ---------------------------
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

    def _check_state(self) -> None:
        self._n_exchange += 1
        if self._n_exchange % self.settings.state_check_every:
            return
        if not self._sup_tick:
            self.profile.supervise(time.monotonic_ns())
        st = self._bus.state
        if st == can.BusState.ERROR:
            self.fail(f"can: interface {self.settings.interface} '{self.settings.channel}' reports "
                       f"bus state ERROR (bus-off); stopping the run")
        elif st == can.BusState.PASSIVE and not self.counts["passive"]:
            self.counts["passive"] += 1
            log.warning("can: interface %s '%s' is error-passive", self.settings.interface,
                        self.settings.channel)

    # -- the seam -------------------------------------------------------------------------------
    def start(self) -> Measurement:
        """Bring the drives up (the profile's sequence); the first measurement at t = 0."""
        if self._is_shutdown:
            raise LinkOperationError("can link: start() after shutdown()")
        self._started = True
        self._t = 0.0
        m = self.profile.start()
        if m is None:
            raise LinkInitializationError(f"can: profile {self.profile.name} gave no first measurement")
        m = m._replace(t_s=0.0)
        self._t0_ns = time.monotonic_ns()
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
        self.profile.send_cycle(tau_left_nm, tau_right_nm)
        if self._pump is not None:
            self._pump()
        timeout = self.settings.response_timeout_s
        deadline = time.monotonic() + timeout
        recv, on_frame, mono = self._bus.recv, self._on_frame, time.monotonic
        while True:
            rem = deadline - mono()
            f = recv(rem) if rem > 0 else None
            if f is None:
                self.counts["timeouts"] += 1
                raise LinkTimeoutError(self.profile.timeout_message(timeout, self._t))
            if on_frame(f):
                break
            if self._error is not None:
                self._raise_error()
        self._t += dt_s
        if self._sup_tick:  # after the receive: heartbeats queued before the answer are in
            self.profile.supervise(time.monotonic_ns())
            if self._error is not None:
                self._raise_error()
        return self._latest

    def _exchange_wall(self, tau_left_nm: float, tau_right_nm: float) -> Measurement:
        # drain what arrived since the last tick (never blocks), then send this cycle
        recv, on_frame = self._bus.recv, self._on_frame
        try:
            while (f := recv(0.0)) is not None:
                on_frame(f)
        except can.CanError as exc:
            self.fail(f"can: receive failed on {self.settings.interface} "
                       f"'{self.settings.channel}': {exc}; stopping the run")
        if self._sup_tick:
            self.profile.supervise(time.monotonic_ns())
        if self._error is not None:
            self._raise_error()
        self.profile.send_cycle(tau_left_nm, tau_right_nm)
        m = self._latest
        if self.rx_count == self._returned_rx:
            self.counts["stale_exchanges"] += 1
            age_s = (time.monotonic_ns() - self.rx_monotonic_ns) * 1e-9
            if age_s > self.settings.stale_after_s:
                self.counts["stale_age_exchanges"] += 1
                if age_s > self.settings.response_timeout_s:
                    raise LinkTimeoutError(
                        f"can: no feedback from the {self.profile.name} drives for "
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
        self.profile.set_plant_input(channel, value)

    def command_zero(self) -> None:
        """Zero torque on the bus now (the drives latch it at once)."""
        if self._bus is None:
            return
        try:
            self.profile.command_zero()
        except Exception as exc:  # a dead bus must not hide the run's own error
            log.error("can: could not command zero torque: %s", exc)

    def describe(self) -> dict[str, Any]:
        """The plant behind the bus: profile, pose source, mode, interface, drives."""
        s, prof = self.settings, self.profile
        cfg = s.profile_config
        pose = getattr(cfg, "pose", None)
        if self._served is None:  # read once: the FMU's model description, not per run
            self._served = served_plant(s.node, s.plant, self.plant_config)
        d: dict[str, Any] = {"link": self.name, "profile": prof.name, "mode": s.mode,
                             "interface": s.interface, "channel": s.channel, "node": s.node,
                             **self._served}
        if pose is None:  # wmr: the pose comes from the drive node's localisation frames
            d["pose_source"] = "can"
            d["pose_node_id"] = s.localisation_node_id
        else:
            d["pose_source"] = pose.source
            d["pose_node_id"] = pose.localisation_node_id if pose.source == "can" else None
            if pose.source == "odometry":  # the state estimator's wheel odometry, on what
                d["pose_estimator"] = "wmr_hil.sensing.estimator.PoseEstimator (wheel odometry, no pose fused)"
                d["odometry_input"] = prof.odometry_input
            d["drives"] = {w.name: {"node_id": w.node_id, "direction": w.direction,
                                    "gear_ratio": w.gear_ratio} for w in cfg.wheels.values()}
        if self.log_file is not None:
            d["can_log"] = str(self.log_file)
        return d

    def drives_report(self) -> list[dict[str, Any]]:
        """Each drive as the profile sees it (``wmr-hil drives check``)."""
        return self.profile.report()

    def bus_load(self) -> dict[str, Any]:
        """The schedule's bus load (worst-case stuffing); see :func:`busload.profile_load`."""
        return dict(self._load)

    def stats(self) -> dict[str, Any]:
        c = self.counts
        out = {k: c[k] for k in ("rx", "tx", "unknown_id", "bad_length", "bad_payload", "error_frames")}
        out["lost"] = self.frames_lost
        out.update({k: c[k] for k in ("stale", "duplicate", "conflicting", "unexpected", "incomplete", "timeouts",
                                       "stale_exchanges", "stale_age_exchanges")})
        out["measurements"] = self.rx_count
        out.update(self.profile.stats())
        if self._node is not None:
            out["node"] = self._node.stats()
        elif self._node_stats is not None:
            out["node"] = self._node_stats
        return out

    def _shutdown(self) -> None:
        self._release()

    def _release(self) -> None:
        """The profile's safe stop, then the node we started, the logger and the bus (each once)."""
        try:
            if self._bus is not None and self._started:
                try:
                    self.profile.stop()
                except Exception as exc:
                    log.error("can: %s safe stop incomplete: %s", self.profile.name, exc)
            self._started = False
        finally:
            try:
                if self._node is not None:
                    if self._pump is not None:
                        self._pump()  # an inline node takes the link's last frames first
                        self._pump = None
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
    stop_child(proc, grace_s=0.0, term_s=timeout_s)  # SIGTERM at once: the node's clean stop
