"""Registries: a name -> object map with lazy built-ins plus an entry-point group, as
python-can's interface registry does it. Every extension point of wmr-hil is one of
these (links, telemetry sinks, CAN drive profiles), and every list of names a user sees
(``--plant`` choices, ``bridge`` subcommands, ``validate``'s recognisers, the docs'
tables) is read from one; nothing else lists names.

A built-in is a ``"module:attr"`` string, imported only when asked for, so a missing
optional transport matters only to whoever asks for it. Third parties add entries
through the group (``[project.entry-points."wmr_hil.link"]`` in their pyproject).
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from wmr_hil.exceptions import LinkInitializationError


def load_target(target: str, what: str) -> Any:
    """A ``"module:attr"`` string's object, imported now; a failed import (an optional
    transport not installed) is a :class:`LinkInitializationError` naming ``what``."""
    module, _, attr = target.partition(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise LinkInitializationError(f"{what}: cannot import {module}: {exc}") from exc
    return getattr(mod, attr)


class Registry:
    """Names of one kind of extension, built-in first, then the entry-point group."""

    def __init__(self, kind: str, group: str, builtins: dict[str, str], field: str):
        #: what one entry is ("link", "telemetry transport", "drive profile")
        self.kind = kind
        #: the entry-point group third parties register under
        self.group = group
        #: the config field or flag the name comes from (named in errors)
        self.field = field
        self._builtins = dict(builtins)

    def _entry_points(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for ep in entry_points(group=self.group):
            out.setdefault(ep.name, ep)
        return out

    @property
    def builtins(self) -> dict[str, str]:
        """The built-in table itself, name -> "module:attr" (a test may patch an entry in,
        ``monkeypatch.setitem(LINKS.builtins, name, target)``)."""
        return self._builtins

    def builtin_names(self) -> list[str]:
        return sorted(self._builtins)

    def names(self) -> list[str]:
        """Every name this registry answers to, sorted (built-ins and plug-ins)."""
        return sorted(set(self._builtins) | set(self._entry_points()))

    def target(self, name: str) -> str:
        """Where ``name`` points ("module:attr"), without importing it."""
        if name in self._builtins:
            return self._builtins[name]
        ep = self._entry_points().get(name)
        if ep is None:
            raise self._unknown(name)
        return ep.value

    def is_plugin(self, name: str) -> bool:
        return name not in self._builtins and name in self._entry_points()

    def load(self, name: str) -> Any:
        """The object ``name`` points to (imported now). Unknown names and failed imports
        are a :class:`LinkInitializationError` naming the field, the name and the known
        ones."""
        target = self._builtins.get(name)
        if target is None:
            ep = self._entry_points().get(name)
            if ep is None:
                raise self._unknown(name)
            try:
                return ep.load()
            except ImportError as exc:
                raise LinkInitializationError(
                    f"{self.field} '{name}': cannot import {ep.value} (entry point of group "
                    f"{self.group}): {exc}") from exc
        return load_target(target, f"{self.field} '{name}'")

    def _unknown(self, name: str) -> LinkInitializationError:
        return LinkInitializationError(
            f"{self.field}: unknown {self.kind} '{name}'; known {self.kind}s are: "
            f"{', '.join(self.names())}")

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, group={self.group!r}, names={self.names()!r})"


#: Plants (links): ``--plant NAME``, ``plant = NAME`` in campaigns.
LINKS = Registry("link", "wmr_hil.link", {
    "reference": "wmr_hil.seam.reference:ReferencePlantLink",
    "fmu": "wmr_hil.bridges.fmu:FmuLink",
    "can": "wmr_hil.bridges.can:CanLink",
    "zenoh": "wmr_hil.bridges.zenoh:ZenohLink",
    "ros2": "wmr_hil.bridges.ros2:Ros2Link",
}, field="plant")

#: Live telemetry sinks: ``--telemetry [NAME]``.
TELEMETRY = Registry("transport", "wmr_hil.telemetry", {
    "zenoh": "wmr_hil.bridges.zenoh:ZenohTelemetryPublisher",
    "ros2": "wmr_hil.bridges.ros2:Ros2TelemetryPublisher",
}, field="telemetry")
