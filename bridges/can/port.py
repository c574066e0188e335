""":class:`LinkPort`: what a drive profile may use of the CAN link, and nothing more.

The link (:class:`~.link.CanLink`) owns the bus, the frame log, the fault-injecting bus
wrapper, the simulated drive side and the loop's timing; a profile owns the protocol and
reaches the bus and the link's state only through these members (as a canopen node reaches
its network through ``send_message`` and ``notify``). A test may hand a profile any object
that has them.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import can

from wmr_hil.control.signals import Measurement


@runtime_checkable
class LinkPort(Protocol):
    """The link as a drive profile sees it."""

    #: the validated link config (:class:`~.settings.CanSettings`; ``profile_config`` is
    #: what the profile's ``load_config`` returned)
    settings: Any
    #: the robot and initial state the simulated side serves (``RobotParams``, ``InitialState``)
    robot: Any
    initial: Any
    #: the control period [s] and in ns
    dt_s: float
    dt_ns: int
    #: what a simulated side started by the link serves (for ``sim_command``)
    plant_config: Any
    rk4_step_s: float
    link_config: Any

    # -- the bus -----------------------------------------------------------------------------
    def send(self, msg: can.Message) -> None:
        """Send one frame (logged, through the fault wrapper); a failure stops the run
        (raises :class:`LinkOperationError`)."""

    def send_quiet(self, msg: can.Message) -> bool:
        """Send during a stop: never raises; False when the frame did not go out."""

    def receive(self, timeout_s: float) -> bool:
        """Receive (at most ``timeout_s``) and hand one frame to the profile's ``on_frame``;
        True when that completed a measurement. For bring-up steps, never the cyclic path."""

    # -- failures ----------------------------------------------------------------------------
    def fail(self, reason: str) -> None:
        """Stop the run with ``reason`` (the first one is kept; raised at the next tick)."""

    @property
    def failure(self) -> str | None:
        """The stored failure, if any."""

    def clear_failure(self) -> None:
        """Forget a failure (a fault of an earlier run of an external node does not count)."""

    def raise_failure(self) -> None:
        """Raise the stored failure as :class:`LinkOperationError` (no-op without one)."""

    def check_process(self) -> None:
        """During set-up: a node process the link started that died is an error."""

    @property
    def stopping(self) -> bool:
        """True once the link is shutting down (a stopped drive is then expected)."""

    # -- counters and the measurement --------------------------------------------------------
    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to one of the link's counters (``stats()``: ``unknown_id``, ``bad_length``,
        ``bad_payload``, ``stale``, ``duplicate``, ``conflicting``, ``unexpected``,
        ``incomplete``, ``nonfinite_commands``...)."""

    def lost(self, n: int) -> None:
        """``n`` feedback frames (or cycles) are known lost."""

    def complete(self, x_m: float, y_m: float, theta_rad: float, wl: float, wr: float,
                 frame_ts: float, tx_wall: float, lockstep: bool) -> Measurement:
        """A complete measurement (wheel speeds in the paper's convention, rad/s; the
        completing frame's timestamp and the cycle's send time for the latency)."""

    @property
    def latest(self) -> Measurement | None:
        """The last complete measurement."""


__all__ = ["LinkPort"]
