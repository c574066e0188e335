"""``wmr-hil validate`` on a CAN link config (``can.toml``, ``cia402.toml``...) or a DBC file:
loaded and checked as the link would, without opening a bus. What a profile's config says
is the profile's own (:meth:`~.profile.DriveProfile.describe_config`); a DBC is offered to
every profile (:meth:`~.profile.DriveProfile.check_dbc`), the ``wmr`` protocol's last."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .registry import DRIVE_PROFILES, profile_class
from .settings import load_settings

#: the profile that judges a DBC no other profile claims (it names what is missing)
FALLBACK_DBC_PROFILE = "wmr"


def settings_head(s: Any) -> str:
    """The link config's one-line summary (every profile's first line)."""
    return (f"profile {s.profile}, interface {s.interface} channel '{s.channel}' at "
            f"{s.bitrate} bit/s, mode {s.mode}, node {s.node}, plant {s.plant}")


def check_link_config(path: str | Path) -> dict[str, Any]:
    """Check a CAN link config, or a DBC of one of the profiles; raises on a problem."""
    p = Path(path)
    if p.suffix.lower() == ".dbc":
        names = [n for n in DRIVE_PROFILES.names() if n != FALLBACK_DBC_PROFILE]
        for name in [*names, FALLBACK_DBC_PROFILE]:
            found = profile_class(name).check_dbc(p)
            if found is not None:
                return found
    s = load_settings(p)
    return {"kind": "CAN link config", "lines": profile_class(s.profile).describe_config(s),
            "warnings": []}
