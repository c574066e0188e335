"""The one seam between controller and plant, modelled on python-can's ``BusABC``.

Every link (the pure-Python ``reference`` plant, an FMU, a CAN or zenoh motor-driver
node) implements :class:`Link`. What crosses it is the same for every link: wheel torque
commands out; a :class:`~wmr_hil.control.signals.Measurement` in. Plant-side channels (the
paper's velocity loss, mass and inertia) are set with :meth:`Link.set_plant_input` on
the plants that offer them (``plant_channels``).

Time semantics are explicit: a ``lockstep`` link advances the plant by exactly ``dt_s``
in :meth:`Link.exchange` (virtual time, deterministic); a ``wall`` link runs on its own
clock and :meth:`Link.exchange` sends the command and returns the freshest measurement.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from importlib.metadata import entry_points
from typing import Any, ClassVar

from wmr_hil.exceptions import LinkInitializationError, UnsupportedChannelError
from wmr_hil.control.signals import Measurement

#: Built-in links: name -> "module:Class". Imported lazily, so a missing optional
#: transport (zenoh, CAN) only matters to whoever asks for it.
BUILTIN_LINKS: dict[str, str] = {
    "reference": "wmr_hil.seam.reference:ReferencePlantLink",
    "fmu": "wmr_hil.bridges.fmu:FmuLink",
    "can": "wmr_hil.bridges.can:CanLink",
    "zenoh": "wmr_hil.bridges.zenoh:ZenohLink",
}

#: Third parties add links through this entry-point group.
ENTRY_POINT_GROUP = "wmr_hil.link"


class Link(ABC):
    """A plant as seen from the controller."""

    #: registry name of the link
    name: ClassVar[str] = "?"
    #: "lockstep" (virtual time, stepped by exchange) or "wall" (plant on its own clock)
    time_mode: ClassVar[str] = "lockstep"
    #: plant-side channels this plant honours (subset of signals.PLANT_CHANNELS)
    plant_channels: frozenset[str] = frozenset()
    #: True when the plant is the paper's rigid-body model (eq. 9-10); None: not known
    #: (a third-party FMU, real drives). Decides whether an emulation is exact.
    rigid_body: bool | None = None

    _is_shutdown: bool = False

    @abstractmethod
    def start(self) -> Measurement:
        """Bring the plant up at its initial state and return the first measurement."""

    @abstractmethod
    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        """Apply the torques (held) for ``dt_s`` and return the measurement after it."""

    def set_plant_input(self, channel: str, value: float) -> None:
        """Set a plant-side channel (held until set again)."""
        raise UnsupportedChannelError(
            f"plant '{self.name}' has no plant-side channel '{channel}'; "
            f"it offers: {', '.join(sorted(self.plant_channels)) or 'none'}"
        )

    def plant_input_setter(self, channel: str):
        """A callable ``set(value)`` for one plant channel, resolved once (hot path).
        Links with a cheaper path than :meth:`set_plant_input` override this."""
        if channel not in self.plant_channels:
            self.set_plant_input(channel, 0.0)  # raises UnsupportedChannelError

        def setter(value: float, _set=self.set_plant_input, _c=channel) -> None:
            _set(_c, value)
        return setter

    def require_channels(self, channels: set[str] | frozenset[str], what: str = "scenario") -> None:
        """Refuse at start a schedule that needs channels this plant lacks."""
        missing = sorted(set(channels) - set(self.plant_channels))
        if missing:
            raise UnsupportedChannelError(
                f"{what} needs plant channel(s) {', '.join(missing)} that plant '{self.name}' "
                f"does not offer; it offers: {', '.join(sorted(self.plant_channels)) or 'none'}"
            )

    def describe(self) -> dict[str, Any]:
        """What this plant is (the table header, the JSON, the recording meta)."""
        return {"link": self.name}

    def robot_fields(self) -> frozenset[str]:
        """The robot file's fields the plant is known to be built with (``mass_kg``...)."""
        return frozenset()

    def channel_detail(self, channel: str) -> str:
        """How a plant channel this plant offers reaches it (the realisation report)."""
        return f"native: plant input of link '{self.name}'"

    def channel_fix(self, channel: str) -> str:
        """What would make this plant offer ``channel`` natively (for a refusal)."""
        return (f"run it on a plant that offers {channel} (the reference plant and the "
                f"project's own FMU offer every plant channel)")

    def command_zero(self) -> None:
        """Command zero torque now (safe state). Links with a bus override this."""

    def _shutdown(self) -> None:
        """Release resources; called once by :meth:`shutdown`."""

    def shutdown(self) -> None:
        """Command zero torque and release the link. Safe to call twice."""
        if self._is_shutdown:
            return
        self._is_shutdown = True
        try:
            self.command_zero()
        finally:
            self._shutdown()

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def available_links() -> list[str]:
    names = set(BUILTIN_LINKS)
    names.update(ep.name for ep in entry_points(group=ENTRY_POINT_GROUP))
    return sorted(names)


def resolve_named(name: str, builtin: dict[str, str], group: str, what: str, kind: str) -> Any:
    """Resolve ``name`` to an object: ``builtin`` ("module:attr", imported lazily) first,
    then the ``group`` entry points. Errors name ``what`` (the config field) and ``kind``."""
    target = builtin.get(name)
    if target is None:
        for ep in entry_points(group=group):
            if ep.name == name:
                return ep.load()
        known = sorted(set(builtin) | {ep.name for ep in entry_points(group=group)})
        raise LinkInitializationError(
            f"{what}: unknown {kind} '{name}'; known {kind}s are: {', '.join(known)}"
        )
    module, _, attr = target.partition(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:  # an optional transport not installed
        raise LinkInitializationError(f"{what} '{name}': cannot import {module}: {exc}") from exc
    return getattr(mod, attr)


def link_class(name: str) -> type[Link]:
    """Resolve a link name to its class (built-in first, then entry points)."""
    return resolve_named(name, BUILTIN_LINKS, ENTRY_POINT_GROUP, "plant", "link")


def make_link(name: str, **kwargs: Any) -> Link:
    return link_class(name)(**kwargs)
