"""One exception family. Messages name the field, the value and what was expected.

Exit codes follow the family (``wmr_hil.cli.main.main``): a :class:`BadInputError` (a config
value, a file, a flag, an FMU or a bus setting the run cannot accept) exits 2; any other
:class:`WmrHilError` (the run stopped: a link failure, the watchdog, a signal) exits 1.
A new kind of refusal joins the first group by subclassing :class:`BadInputError`.
"""

from __future__ import annotations


class WmrHilError(Exception):
    """Base of every error this package raises on purpose."""


class BadInputError(WmrHilError):
    """Bad input: something given to the run (a value, a file, a flag, an FMU, a bus
    setting) that it cannot accept. The command line exits 2 on any of these."""


class ConfigError(BadInputError, ValueError):
    """A configuration (file or object) is malformed or inconsistent.

    ``problems`` lists every problem found, each ``"field: message"``.
    """

    def __init__(self, problems: list[str] | str, source: str | None = None):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        self.source = source
        head = f"{source}: " if source else ""
        if len(self.problems) == 1:
            msg = head + self.problems[0]
        else:
            msg = head + f"{len(self.problems)} problems:\n  " + "\n  ".join(self.problems)
        super().__init__(msg)


class LinkError(WmrHilError):
    """The link to the plant failed (set-up or mid-run)."""


class LinkInitializationError(LinkError):
    """The link could not be set up (missing FMU, bad mapping, no bus...)."""


class LinkOperationError(LinkError):
    """The link failed during a run. ``t_s`` is the simulation time of the failure."""

    def __init__(self, message: str, t_s: float | None = None):
        self.t_s = t_s
        super().__init__(message if t_s is None else f"{message} (at t = {t_s:.6f} s)")


class LinkConfigError(BadInputError, LinkInitializationError):
    """A link refused what it was given, before anything ran: a broken or unsupported FMU,
    a bus schedule the bitrate cannot carry, a DBC that is not the protocol's. Bad input
    (exit 2), and still a :class:`LinkInitializationError` for code that catches those."""


class LinkTimeoutError(LinkError, TimeoutError):
    """No fresh measurement arrived in time."""


class PlantError(LinkOperationError):
    """The plant itself reported a failure (an FMI status, a non-finite output)."""


class UnsupportedChannelError(LinkConfigError):
    """A scenario cannot be realised on the plant at hand (a plant channel it needs that the
    plant neither offers nor the interface can emulate, a CAN-only fault elsewhere): bad
    input, exit 2."""


class RunStopped(WmrHilError):
    """A run was stopped before its end (signal, watchdog, link failure); ``reason`` says why."""

    def __init__(self, reason: str, t_s: float | None = None):
        self.reason = reason
        self.t_s = t_s
        super().__init__(reason if t_s is None else f"{reason} (at t = {t_s:.6f} s)")
