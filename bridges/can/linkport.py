"""The link's side of :class:`~.port.LinkPort`: what :class:`~.link.CanLink` offers its drive
profile (send, receive during bring-up, failures, counters, the complete measurement).

Per tick, on the caller's thread: the link calls ``profile.send_cycle`` (the frames go out
through :meth:`LinkPortMixin.send`), then in lockstep blocks in ``bus.recv`` and hands each
frame to :meth:`LinkPortMixin._on_frame`, which counts it, logs it, stops on an error frame
and passes it to ``profile.on_frame``; the profile calls :meth:`LinkPortMixin.complete`
with the completing frame.
"""

from __future__ import annotations

import logging
import time

import can

from wmr_hil.exceptions import LinkInitializationError, LinkOperationError
from wmr_hil.control.signals import Measurement

from .faultbus import describe_error_frame

log = logging.getLogger(__name__)


class LinkPortMixin:
    """:class:`~.port.LinkPort` over the link's bus, frame log and counters (the link sets
    ``settings``, ``counts``, ``frames_lost``, ``rx_count``, ``rx_monotonic_ns``,
    ``latency_ns``, ``_bus``, ``_flog``, ``_pon``, ``_proc``, ``_error``, ``_t``, ``_t0_ns``,
    ``_kin_body``, ``_latest``, ``time_mode``, ``dt_s``)."""

    # -- send ---------------------------------------------------------------------------------
    def send(self, msg: can.Message) -> None:
        """Send one frame (logged, through the fault wrapper); a failure stops the run."""
        if self._flog is not None:
            self._flog.tx(msg)
        try:
            self._bus.send(msg)
        except can.CanError as exc:
            self.fail(f"can: send of frame 0x{msg.arbitration_id:X} failed on "
                      f"{self.settings.interface} '{self.settings.channel}': {exc}; stopping the run")
            self._raise_error()
        self.counts["tx"] += 1

    def send_quiet(self, msg: can.Message) -> bool:
        """Send during a stop: never raises (a dead bus must not hide the run's own error)."""
        if self._bus is None:
            return False
        try:
            if self._flog is not None:
                self._flog.tx(msg)
            self._bus.send(msg)
            self.counts["tx"] += 1
            return True
        except Exception as exc:
            log.error("can: could not send frame 0x%X while stopping: %s", msg.arbitration_id, exc)
            return False

    # -- receive ------------------------------------------------------------------------------
    def receive(self, timeout_s: float) -> bool:
        if self._pump is not None:
            self._pump()
        try:
            f = self._bus.recv(timeout_s)
        except can.CanError as exc:
            self.fail(f"can: receive failed on {self.settings.interface} '{self.settings.channel}': {exc}")
            return False
        return f is not None and self._on_frame(f)

    def _on_frame(self, f: can.Message) -> bool:
        """Count, log, stop on an error frame, else the profile's; True when it completed the
        awaited measurement."""
        self.counts["rx"] += 1
        if self._flog is not None:
            self._flog.rx(f)
        if f.is_error_frame:
            self.counts["error_frames"] += 1
            self.fail(f"can: {describe_error_frame(f)} on {self.settings.interface} "
                      f"'{self.settings.channel}'; stopping the run")
            return False
        return self._pon(f)

    # -- failures -----------------------------------------------------------------------------
    def fail(self, reason: str) -> None:
        if self._error is None:
            self._error = reason
            log.error("%s", reason)

    @property
    def failure(self) -> str | None:
        return self._error

    def clear_failure(self) -> None:
        self._error = None

    def _raise_error(self) -> None:
        raise LinkOperationError(self._error, t_s=self._t if self.time_mode == "lockstep" else None)

    def raise_failure(self) -> None:
        if self._error is not None:
            self._raise_error()

    def check_process(self) -> None:
        """During set-up: a node process that died is an error naming its exit status."""
        if self._proc is not None and self._proc.poll() is not None:
            raise LinkInitializationError(
                f"link.node: the node process exited with status {self._proc.returncode} before "
                f"its first heartbeat")

    @property
    def stopping(self) -> bool:
        return self._is_shutdown

    # -- counters and the measurement ---------------------------------------------------------
    def count(self, key: str, n: int = 1) -> None:
        self.counts[key] += n

    def lost(self, n: int) -> None:
        self.frames_lost += n

    def complete(self, x_m: float, y_m: float, theta_rad: float, wl: float, wr: float,
                 frame_ts: float, tx_wall: float, lockstep: bool) -> Measurement:
        """A profile's complete measurement (wheel speeds in the paper's convention, rad/s)."""
        now = time.monotonic_ns()
        t = self._t + self.dt_s if lockstep else (now - self._t0_ns) * 1e-9
        v, w = self._kin_body(wl, wr)
        self._latest = m = Measurement(t, x_m, y_m, theta_rad, v, w, wl, wr)
        self.rx_count += 1
        self.rx_monotonic_ns = now
        if tx_wall:  # command-to-feedback on the bus: the completing frame's timestamp
            lat = frame_ts - tx_wall
            if 0.0 <= lat < 10.0:  # an interface with its own (hardware) time base: skip
                self.latency_ns.append(int(lat * 1e9))
        return m

    @property
    def latest(self) -> Measurement | None:
        return self._latest

    def plant_time_s(self) -> float | None:
        """Wall clock: the plant's time of the latest measurement on the run's timeline (s
        since the start), from the profile's ``plant_time_ns`` (the cycle the drives'
        feedback answers); the loop's plant-lag supervision compares it with the wall time.
        None where the profile cannot tell (lockstep: the plant is stepped by the loop)."""
        f = getattr(self.profile, "plant_time_ns", None)
        ns = f() if f is not None else None
        return None if ns is None else (ns - self._t0_ns) * 1e-9
