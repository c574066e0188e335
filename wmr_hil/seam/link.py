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

import inspect
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

from wmr_hil.exceptions import LinkConfigError, UnsupportedChannelError
from wmr_hil.control.signals import Measurement
from wmr_hil.seam.registry import LINKS

#: the options the runner gives every link (``make_link(name, robot=, initial=, dt_s=,
#: rk4_step_s=)``, and ``mode="wall"`` on ``--realtime``); each link's ``__init__``
#: takes them by name, whether it uses them or not. Anything else a link takes is its own
#: and is declared in its signature: an option no link declares is refused by name.
COMMON_OPTIONS = ("robot", "initial", "dt_s", "rk4_step_s", "mode")
#: the CLI flags a link may take (``Link.cli_options`` keys): the flag's dest -> the flag
CLI_FLAGS = {"plant_config": "--plant-config", "link_config": "--link-config",
             "can_log": "--can-log"}


@dataclass(frozen=True)
class ConfigKind:
    """A kind of config file a link checks (``wmr-hil validate`` recognises it by this).

    A file is of this kind when its suffix is one of ``suffixes`` (such files are not read
    as TOML), or else when its TOML top-level keys include one of ``any_of`` and all of
    ``all_of``. ``not_in_scenario``: a file that also has a scenario's top-level keys is a
    scenario, not this. Kinds are tried in ``rank`` order (lower first, then by link
    name); a plug-in's default rank comes after every built-in kind.
    """

    label: str
    #: how the file is told, for the refusal of an unknown file ("[bus], [nodes], [link]")
    hint: str
    suffixes: tuple[str, ...] = ()
    any_of: frozenset[str] = frozenset()
    all_of: frozenset[str] = frozenset()
    not_in_scenario: bool = False
    rank: int = 100

    def matches(self, suffix: str, keys: set[str] | None) -> bool:
        if self.suffixes:
            return suffix.lower() in self.suffixes
        if keys is None:
            return False
        return (not self.any_of or bool(keys & self.any_of)) and self.all_of <= keys \
            and bool(self.any_of or self.all_of)


@dataclass(frozen=True)
class PlantParameters:
    """The robot-file fields a plant's own configuration sets (an FMU's ``[parameters]``
    mapped from ``robot.<field>``), and where that configuration is (for messages)."""

    robot_fields: frozenset[str]
    source: str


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

    # -- what the front ends need to know (declared here, read through the registry) -----
    #: the CLI flags this link takes: flag dest (a key of :data:`CLI_FLAGS`) -> the
    #: keyword of ``__init__`` the value goes to. A flag the link does not declare is
    #: refused (it would do nothing).
    cli_options: ClassVar[Mapping[str, str]] = {}
    #: ``"module:function"``: ``function(subparsers)`` adds this link's own node
    #: process(es) as ``wmr-hil bridge`` subcommands. None: no node of its own.
    node_cli: ClassVar[str | None] = None
    #: the config files ``wmr-hil validate`` hands to :meth:`check_config`
    config_kinds: ClassVar[tuple[ConfigKind, ...]] = ()
    #: one instance can serve run after run: ``__init__`` takes ``keep_instance=True``,
    #: and :meth:`rearm` / :meth:`close` are overridden (campaign workers keep it)
    reusable: ClassVar[bool] = False

    _is_shutdown: bool = False

    @classmethod
    def check_config(cls, path: str | Path) -> dict[str, Any]:
        """Check one of :attr:`config_kinds` without running anything: ``{"kind", "lines",
        "warnings"}``; bad input raises a :class:`~wmr_hil.exceptions.BadInputError`."""
        raise LinkConfigError(f"{path}: link '{cls.name}' checks no config file")

    def parameters(self) -> PlantParameters | None:
        """The robot fields the plant's own configuration sets; None: the plant takes the
        robot file whole (the reference plant, the bus nodes)."""
        return None

    def rearm(self, robot: Any = None, initial: Any = None, rk4_step_s: float | None = None,
              dt_s: float | None = None) -> bool:
        """A :attr:`reusable` link, shut down: ready it for another run; False when it
        cannot be reused (then :meth:`close` it and make another)."""
        return False

    def close(self) -> None:
        """Release the link for good (a kept, reusable instance too)."""
        self.shutdown()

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


def link_class(name: str) -> type[Link]:
    """A link name to its class, through :data:`~wmr_hil.seam.registry.LINKS`."""
    return LINKS.load(name)


def link_options(cls: type[Link]) -> tuple[str, ...] | None:
    """The options ``cls`` takes by name (None: it takes any, ``**kwargs``)."""
    params = inspect.signature(cls.__init__).parameters.values()
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    return tuple(p.name for p in params if p.name != "self"
                 and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


def make_link(name: str, **options: Any) -> Link:
    """Make link ``name`` with ``options``; an option the link does not take is refused
    by name (:class:`~wmr_hil.exceptions.LinkConfigError`), never dropped."""
    cls = link_class(name)
    known = link_options(cls)
    if known is not None:
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise LinkConfigError(
                f"plant '{name}': unknown option(s) {', '.join(unknown)}; link '{name}' "
                f"({cls.__module__}.{cls.__qualname__}) takes: {', '.join(sorted(known))}")
    return cls(**options)
