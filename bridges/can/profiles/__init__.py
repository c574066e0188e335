"""Drive profiles: the protocol the CAN link speaks to one kind of motor controller.

``link.profile`` in the link config picks one; each lives in its own module, imported
lazily (``cia402`` needs the ``canopen`` package). See :mod:`.base` for the seam.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import LinkConfigError, LinkInitializationError

from .base import DriveProfile

#: profile name -> "module:Class" (relative to this package)
PROFILES: dict[str, str] = {
    "wmr": "wmr:WmrProfile",
    "cia402": "cia402:Cia402Profile",
    "odrive": "odrive:OdriveProfile",
}


def profile_class(name: str) -> type[DriveProfile]:
    target = PROFILES.get(name)
    if target is None:
        raise LinkConfigError(
            f"link.profile: unknown profile {name!r}; known profiles are: {', '.join(PROFILES)}")
    module, _, cls = target.partition(":")
    try:
        mod = importlib.import_module(f"{__name__}.{module}")
    except ImportError as exc:  # an optional dependency (canopen) not installed
        raise LinkInitializationError(f"link.profile {name!r}: cannot import it: {exc}") from exc
    return getattr(mod, cls)


def load_profile_config(name: str, sections: dict[str, Any], base_dir: Path) -> tuple[Any, list[str]]:
    """Validate a profile's own sections of the link config: (config, problems)."""
    return profile_class(name).load_config(sections, base_dir)


def make_profile(name: str, link: Any, config: Any) -> DriveProfile:
    return profile_class(name)(link, config)


__all__ = ["PROFILES", "DriveProfile", "load_profile_config", "make_profile", "profile_class"]
