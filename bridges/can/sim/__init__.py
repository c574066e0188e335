"""Simulated drive sides for the real-drive profiles: one plant (the FMU or the reference
plant) behind several simulated nodes on one bus, stepping once per cycle.

- :mod:`.bench`: the shared plant, the bus loop, and the simulated localisation node;
- :mod:`.cia402`: CiA 402 drives built from the same EDS as the controller end (canopen's
  ``LocalNode`` for the object dictionary and the SDO server);
- :mod:`.odrive`: ODrive axes speaking CAN Simple (firmware 0.5 or 0.6).

The simulated drives serve only what a real drive has; the localisation node is the
simulation's own (pose frames, plant-fault frames).
"""

from __future__ import annotations



from typing import Any, Callable

import can


def make_sim(settings: Any, plant_factory: Callable[[], Any], bus: can.BusABC | None = None,
             dt_s: float = 1e-3) -> Any:
    """The simulated side of ``settings.profile`` (cia402 or odrive) serving the plant;
    ``dt_s``: the lockstep step of the ODrive axes (a CiA 402 drive takes it from 0x60C2)."""
    s = settings
    if s.profile == "cia402":
        from .cia402 import SimCia402Drives
        return SimCia402Drives(plant_factory, s.profile_config, interface=s.interface,
                               channel=s.channel, bitrate=s.bitrate, mode=s.mode, bus=bus)
    if s.profile == "odrive":
        from .odrive import SimOdriveAxes
        return SimOdriveAxes(plant_factory, s.profile_config, interface=s.interface,
                             channel=s.channel, bitrate=s.bitrate, mode=s.mode, bus=bus, dt_s=dt_s)
    raise ValueError(f"link.profile: no simulated side for {s.profile!r}")
