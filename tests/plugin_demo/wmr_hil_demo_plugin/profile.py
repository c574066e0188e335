"""The ``demo402`` drive profile: CiA 402 (the built-in protocol, reused as it is) under a
name of its own, configured by a ``[demo402]`` table (the ``[cia402]`` keys), with a
simulated drive pair of its own that says who served it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wmr_hil.bridges.can.cia402.config import load_cia402_config
from wmr_hil.bridges.can.cia402.profile import Cia402Profile
from wmr_hil.bridges.can.cia402.sim import SimCia402Drives


class DemoDrives(SimCia402Drives):
    """The CiA 402 simulated drives, tagged as the demo's own."""

    def stats(self) -> dict:
        return {**super().stats(), "served_by": "wmr_hil_demo_plugin"}


class Demo402Profile(Cia402Profile):
    name = "demo402"
    BRIDGE_HELP = "serve the demo plugin's two simulated CiA 402 drives on a CAN bus"
    SIM = "wmr_hil_demo_plugin.profile:DemoDrives"

    @classmethod
    def load_config(cls, sections: dict[str, Any], base_dir: Path) -> tuple[Any, list[str]]:
        """The ``[demo402]`` table read as CiA 402's own."""
        return load_cia402_config({**sections, "cia402": sections.get(cls.name)}, base_dir)
