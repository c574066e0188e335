"""The drive-profile seam: what the CAN link asks of the protocol spoken to one kind of drive.

The link (:class:`wmr_hil.bridges.can.link.CanLink`) owns the bus, the frame log, the fault-injecting
bus wrapper and the loop's timing (lockstep: wait in the caller's thread for the measurement
the profile says is complete; wall: drain, send, return the freshest). A profile owns the
protocol: bring-up, the cyclic exchange, supervision (heartbeat, EMCY, axis errors) and the
safe stop. The per-tick work of a profile is exactly two calls, made by the link on the
caller's thread with no allocation of the link's own: :meth:`DriveProfile.send_cycle` once
per tick and :meth:`DriveProfile.on_frame` once per received frame (the completing frame
calls :meth:`CanLink._complete`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, Callable

import can

from wmr_hil.control.signals import Measurement

if TYPE_CHECKING:  # pragma: no cover
    from ..link import CanLink


class DriveProfile(ABC):
    """One kind of motor controller on the bus (``wmr``, ``cia402``, ``odrive``)."""

    #: registry name (``link.profile`` in the link config)
    name = "?"
    #: the link-config sections this profile reads (validated by :meth:`load_config`)
    SECTIONS: tuple[str, ...] = ()

    @classmethod
    def load_config(cls, sections: dict[str, Any], base_dir: Any) -> tuple[Any, list[str]]:
        """Validate this profile's own sections (``SECTIONS``): ``(config, problems)``,
        every problem ``"section.key: what, got value"``; paths relative to ``base_dir``."""
        return None, []

    def __init__(self, link: "CanLink", config: Any):
        self.link = link
        self.config = config
        #: plant channels the (simulated) plant side honours; empty for real drives
        self.plant_channels: frozenset[str] = frozenset()

    # -- set-up ----------------------------------------------------------------------------
    @abstractmethod
    def make_sim(self, plant_factory: Callable[[], Any], bus: can.BusABC | None = None) -> Any:
        """The simulated drive side serving ``plant_factory`` in this process: an object with
        ``start_thread()``, ``stop()`` and ``stats()`` (``node = "thread"``)."""

    @abstractmethod
    def sim_command(self) -> list[str]:
        """``python -m wmr_hil.bridges.can <...>`` arguments (after the module) that serve
        the simulated side as its own process (``node = "process"``)."""

    @abstractmethod
    def attach(self) -> None:
        """Called once the bus is open (and a simulated side started): find the drives on
        the bus; raise :class:`LinkInitializationError` naming what is missing."""

    @abstractmethod
    def start(self) -> Measurement:
        """Bring the drives to where they take torque commands; the first measurement."""

    # -- the cycle (hot path) --------------------------------------------------------------
    @abstractmethod
    def send_cycle(self, tau_left_nm: float, tau_right_nm: float) -> None:
        """Send one tick's commands (and the cycle trigger, where the protocol has one)."""

    @abstractmethod
    def on_frame(self, f: can.Message) -> bool:
        """One received data frame (not an error frame): decode, supervise; True when it
        completed the awaited measurement (then :meth:`CanLink._complete` was called)."""

    def timeout_message(self, timeout_s: float, t_s: float) -> str:
        """Lockstep: what the link says when no complete measurement came in time."""
        return (f"can: no complete feedback from the {self.name} drives within "
                f"link.response_timeout_s = {timeout_s} s (at t = {t_s:.6f} s)")

    def supervise(self, now_ns: int) -> None:
        """Periodic checks that no frame triggers (a heartbeat that stopped): called by the
        link every ``link.state_check_every`` exchanges and while it waits."""

    # -- plant-side channels (simulated plants only) ---------------------------------------
    def set_plant_input(self, channel: str, value: float) -> None:
        """Queue a plant-side channel for the next cycle (only offered channels arrive)."""

    # -- stop ------------------------------------------------------------------------------
    @abstractmethod
    def command_zero(self) -> None:
        """Zero torque on the bus now (never raises: a dead bus must not hide the cause)."""

    @abstractmethod
    def stop(self) -> None:
        """The safe stop after zero torque: disable the drives, leave them where a next run
        (or a person) finds them safe. Never raises."""

    # -- reporting -------------------------------------------------------------------------
    @abstractmethod
    def schedule(self) -> dict[str, Any]:
        """What the profile puts on the bus: ``{"per_tick": [(name, dlc), ...],
        "periodic": [(name, dlc, hz), ...], "on_change": [(name, dlc), ...]}``."""

    def stats(self) -> dict[str, Any]:
        return {}

    def report(self) -> list[dict[str, Any]]:
        """One entry per drive: what ``wmr-hil drives check`` reports."""
        return []
