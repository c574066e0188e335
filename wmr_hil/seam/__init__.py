"""The seam between controller and plant: the ``Link`` protocol and its optional
capabilities, the registries (links, drive profiles, telemetry sinks), the fault layer
that wraps any link, the realisation of a scenario's plant channels on the plant at hand,
the schedules, and the pure-Python reference plant.

May import ``wmr_hil.control``, ``wmr_hil.sensing`` and the floor (``wmr_hil.exceptions``,
``wmr_hil.resources``). Bridges are reached only through the registries, by name.
"""
