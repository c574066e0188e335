"""The drive-profile registry: ``link.profile`` names -> :class:`~.profile.DriveProfile`
subclasses, the built-ins (``wmr``, ``cia402``, ``odrive``) plus the entry-point group
``wmr_hil.drive_profile``. Everything that lists drive profiles reads it: the link config's
``link.profile`` check (:mod:`.settings`), the simulated-drive factory (:func:`make_sim`),
``wmr-hil bridge <profile>`` and ``python -m wmr_hil.bridges.can <profile>`` (:mod:`.cli`),
``wmr-hil validate`` (:mod:`.check`) and ``wmr-hil drives check`` (through the link).

Adding a drive profile (a folder here, or a third-party distribution):

1. a :class:`~.profile.DriveProfile` subclass (its contract, class side and instance side,
   is the docstring of :mod:`.profile`), talking to the link only through
   :class:`~.port.LinkPort`;
2. one entry point::

       [project.entry-points."wmr_hil.drive_profile"]
       toy = "toy_plugin.profile:ToyProfile"

   (the entry's name is the ``link.profile`` value; a built-in is one line in
   :data:`DRIVE_PROFILES` below instead).

Nothing else lists profile names. Built-ins are ``"module:Class"`` strings imported only
when asked for (``cia402`` needs ``canopen``), so this module imports no profile.
"""

from __future__ import annotations

from typing import Any, Callable

from wmr_hil.seam.registry import Registry


class _ProfileRegistry(Registry):
    """Names in the order the built-ins are declared, then the plug-ins (sorted): the order
    error messages and ``bridge`` list them in."""

    def names(self) -> list[str]:
        plugins = sorted(set(self._entry_points()) - set(self._builtins))
        return [*self._builtins, *plugins]


#: ``link.profile`` in a CAN link config
DRIVE_PROFILES = _ProfileRegistry("drive profile", "wmr_hil.drive_profile", {
    "wmr": "wmr_hil.bridges.can.wmr.profile:WmrProfile",
    "cia402": "wmr_hil.bridges.can.cia402.profile:Cia402Profile",
    "odrive": "wmr_hil.bridges.can.odrive.profile:OdriveProfile",
}, field="link.profile")


def profile_class(name: str) -> Any:
    """The :class:`~.profile.DriveProfile` subclass of ``name`` (imported now); unknown
    names and failed imports are a :class:`LinkInitializationError` naming the known ones."""
    return DRIVE_PROFILES.load(name)


def make_sim(settings: Any, plant_factory: Callable[[], Any], bus: Any = None,
             dt_s: float = 1e-3) -> Any:
    """The simulated drive side of ``settings.profile`` serving the plant (see
    :meth:`~.profile.DriveProfile.make_sim`); ``dt_s``: the lockstep step where the
    protocol does not carry it."""
    return profile_class(settings.profile).make_sim(settings, plant_factory, bus=bus, dt_s=dt_s)


__all__ = ["DRIVE_PROFILES", "make_sim", "profile_class"]
