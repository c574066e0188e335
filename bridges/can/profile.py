"""The drive-profile contract: :class:`DriveProfile`, what the CAN link and the tools ask of
the protocol spoken to one kind of drive. A built-in profile (``wmr/``, ``cia402/``,
``odrive/``) and a third-party one (entry point ``wmr_hil.drive_profile``, see
:mod:`.registry`) implement the same class; nothing else is needed.

**Class side** (no link, no bus; the tools call these):

- ``name``: the ``link.profile`` value; ``SECTIONS``: the link-config tables it owns;
- :meth:`DriveProfile.load_config`: validate those tables -> ``(config, problems)``
  (``settings.profile_config`` is then that config);
- :meth:`DriveProfile.make_sim`: the simulated drive side serving a plant (``node =
  "thread"``, the tests, ``bridge``); an object with ``start_thread() -> self``,
  ``serve(duration_s)``, ``request_stop()``, ``stop()``, ``stats()`` and optionally
  ``pump()`` (inline service on the caller's thread, virtual bus, lockstep);
- ``BRIDGE_COMMAND`` / ``BRIDGE_HELP`` / ``DEFAULT_LINK_CONFIG``,
  :meth:`DriveProfile.add_bridge_arguments` and :meth:`DriveProfile.bridge_main`: the
  simulated side as its own process (``wmr-hil bridge BRIDGE_COMMAND``, ``python -m
  wmr_hil.bridges.can BRIDGE_COMMAND``); the defaults serve :meth:`make_sim` from a link
  config and suit most profiles;
- :meth:`DriveProfile.describe_config`: ``wmr-hil validate``'s lines for a link config;
  :meth:`DriveProfile.check_dbc`: claim a ``.dbc`` file for ``validate`` (optional).

**Instance side** (one per link; ``__init__(link, config)`` with ``link`` a
:class:`~.port.LinkPort`, never the link's own members): bring-up (:meth:`attach`,
:meth:`start`), the cycle (:meth:`send_cycle` once per tick and :meth:`on_frame` once per
received frame, both on the caller's thread; the completing frame calls
``link.complete(...)``), supervision, the safe stop and the reports.

Imports: shared CAN modules (``port``, ``cli``) and ``wmr_hil``; never a profile.
"""

from __future__ import annotations

import argparse
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Callable

import can

from wmr_hil.control.signals import Measurement

from .port import LinkPort


class DriveProfile(ABC):
    """One kind of motor controller on the bus (``wmr``, ``cia402``, ``odrive``, a plug-in)."""

    #: registry name (``link.profile`` in the link config)
    name = "?"
    #: the link-config sections this profile reads (validated by :meth:`load_config`)
    SECTIONS: tuple[str, ...] = ()
    #: ``wmr-hil bridge <BRIDGE_COMMAND>``; None: the profile's ``name``
    BRIDGE_COMMAND: str | None = None
    #: ``python -m wmr_hil.bridges.can <PROCESS_COMMAND>`` (what ``sim_command`` starts);
    #: None: the bridge command
    PROCESS_COMMAND: str | None = None
    #: its one-line help
    BRIDGE_HELP = "serve the profile's simulated drives on a CAN bus"
    #: the link config ``bridge`` reads without ``--link-config``: a name in configs/can, or
    #: an absolute path (a plug-in's own file)
    DEFAULT_LINK_CONFIG = "can.toml"
    #: the link calls :meth:`supervise` after every exchange (else every state_check_every)
    supervise_every_tick = False

    # -- class side ---------------------------------------------------------------------------
    @classmethod
    def bridge_command(cls) -> str:
        return cls.BRIDGE_COMMAND or cls.name

    @classmethod
    def process_command(cls) -> str:
        return cls.PROCESS_COMMAND or cls.bridge_command()

    @classmethod
    def load_config(cls, sections: dict[str, Any], base_dir: Path) -> tuple[Any, list[str]]:
        """Validate this profile's own sections (``SECTIONS``): ``(config, problems)``,
        every problem ``"section.key: what, got value"``; paths relative to ``base_dir``."""
        return None, []

    @classmethod
    @abstractmethod
    def make_sim(cls, settings: Any, plant_factory: Callable[[], Any], *,
                 bus: can.BusABC | None = None, dt_s: float = 1e-3) -> Any:
        """The simulated drive side of ``settings`` serving ``plant_factory()`` (see the
        module doc for the object's members); ``dt_s``: the lockstep plant step where the
        protocol does not carry it; ``bus``: an open bus to use (tests)."""

    @classmethod
    def add_bridge_arguments(cls, p: argparse.ArgumentParser) -> None:
        """The arguments of ``bridge <BRIDGE_COMMAND>`` (default: a link config, the bus,
        the mode and the plant served)."""
        from .cli import add_sim_arguments
        add_sim_arguments(p, cls.DEFAULT_LINK_CONFIG)

    @classmethod
    def bridge_main(cls, args: argparse.Namespace) -> int:
        """Serve the plant behind the simulated drives (SIGTERM / Ctrl-C stop it cleanly)."""
        from .cli import sim_main
        return sim_main(cls, args)

    @classmethod
    def describe_config(cls, settings: Any) -> list[str]:
        """``wmr-hil validate``'s lines for a link config of this profile."""
        from .check import settings_head
        return [settings_head(settings)]

    @classmethod
    def check_dbc(cls, path: Path) -> dict[str, Any] | None:
        """``wmr-hil validate`` on a ``.dbc``: a report dict when the file is this
        profile's database (raise on a problem), else None."""
        return None

    # -- instance side ------------------------------------------------------------------------
    def __init__(self, link: LinkPort, config: Any):
        self.link = link
        self.config = config
        #: plant channels the (simulated) plant side honours; empty for real drives
        self.plant_channels: frozenset[str] = frozenset()
        #: plant-side channel values queued by :meth:`set_plant_input`, and those changed
        #: since the profile last sent them
        self._pf_values: dict[str, float] = {}
        self._pf_dirty: set[str] = set()

    def sim_command(self) -> list[str]:
        """``python -m wmr_hil.bridges.can <...>`` arguments (after the module) that serve
        the simulated side as its own process (``node = "process"``)."""
        from .cli import sim_cli_args
        return [self.process_command(), *sim_cli_args(self.link)]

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
        completed the awaited measurement (then ``link.complete`` was called)."""

    def timeout_message(self, timeout_s: float, t_s: float) -> str:
        """Lockstep: what the link says when no complete measurement came in time."""
        return (f"can: no complete feedback from the {self.name} drives within "
                f"link.response_timeout_s = {timeout_s} s (at t = {t_s:.6f} s)")

    def supervise(self, now_ns: int) -> None:
        """Periodic checks that no frame triggers (a heartbeat that stopped): called by the
        link every ``link.state_check_every`` exchanges and while it waits."""

    # -- plant-side channels (simulated plants only) ---------------------------------------
    def set_plant_input(self, channel: str, value: float) -> None:
        """Queue a plant-side channel for the next cycle (only offered channels arrive):
        ``_pf_dirty`` names it when its value changed, for ``send_cycle`` to send."""
        v = float(value)
        if self._pf_values.get(channel) != v:
            self._pf_values[channel] = v
            self._pf_dirty.add(channel)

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
