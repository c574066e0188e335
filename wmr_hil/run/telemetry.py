"""Live telemetry of a run, for any zenoh client to watch. Link-agnostic.

The loop calls :meth:`TelemetryPublisher.tick` every tick (it decimates to one message
every ``every_n_ticks`` ticks) and :meth:`TelemetryPublisher.close` with the result at the
end; other code can call :meth:`publish` with plain floats and dicts. Messages are JSON on
``wmr/<robot>/telemetry`` (docs/zenoh.md).

The transport is found by name in :data:`wmr_hil.seam.registry.TELEMETRY`: the built-in
``zenoh`` publisher is imported only when one is created, and a third party adds another
through the ``wmr_hil.telemetry`` entry-point group. A transport class takes
``(session_config, robot_id, every_n_ticks, listen=, connect=)`` and offers ``publish``,
``send``, ``close``, ``published``, ``endpoint`` and ``key``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wmr_hil.seam.registry import TELEMETRY


def telemetry_class(name: str) -> type:
    """A telemetry transport name to its publisher class (through the registry)."""
    return TELEMETRY.load(name)


def _reference(controller: Any) -> list[float] | None:
    """The reference pose [x_m, y_m, theta_rad] the controller tracks this tick (or None)."""
    ref = getattr(controller, "ref", None)
    return None if ref is None else [ref.x_m, ref.y_m, ref.theta_rad]


class TelemetryPublisher:
    """Publish pose, tracking errors, fault estimates and timing, decimated.

    ``session_config``: a zenoh session file (default configs/zenoh/session.json5, loopback
    only; the publisher listens on a free ``tcp/127.0.0.1`` port, ``self.endpoint``, for
    watchers to connect to). ``listen``/``connect`` override the file's endpoints.
    ``transport``: a name in :data:`~wmr_hil.seam.registry.TELEMETRY`.
    """

    def __init__(self, session_config: str | Path | None = None, robot_id: str = "wmr1",
                 every_n_ticks: int = 10, *, listen: list[str] | None = None,
                 connect: list[str] | None = None, transport: str = "zenoh"):
        cls = telemetry_class(transport)
        self._pub = cls(session_config, robot_id, every_n_ticks, listen=listen, connect=connect)
        self.every_n_ticks = every_n_ticks
        self.endpoint = self._pub.endpoint
        self.key = self._pub.key

    @property
    def published(self) -> int:
        return self._pub.published

    def publish(self, t: float, pose: Any, errors: dict | None = None,
                fault_estimates: dict | None = None, timing: dict | None = None) -> bool:
        """One call per tick; sends every ``every_n_ticks``-th. ``pose``: (x, y, theta) or dict."""
        return self._pub.publish(t, pose, errors, fault_estimates, timing)

    def tick(self, k: int, t: float, m: Any, controller: Any, ex: float, ey: float,
             eth: float) -> None:
        """The loop's hook: ``m`` a Measurement, ``controller`` a Controller."""
        if k % self.every_n_ticks:
            return
        self._pub.send(
            k, t, {"x_m": m.x_m, "y_m": m.y_m, "theta_rad": m.theta_rad},
            {"ex_m": ex, "ey_m": ey, "etheta_rad": eth, "ep_m": (ex * ex + ey * ey) ** 0.5},
            {"dv_hat_mps": controller.dv_hat, "domega_hat_radps": controller.dw_hat},
            None, v_mps=m.v_mps, omega_radps=m.omega_radps,
            tau_nm=[controller.tau_l, controller.tau_r], reference=_reference(controller))

    def close(self, result: Any = None) -> None:
        """Publish a final message (the run's result and timing) and close the session."""
        if result is not None and self._pub.session is not None:
            try:
                d = result.as_dict()
                self._pub.send(d.get("ticks", 0), d.get("t_end_s", 0.0), {},
                               timing=d.get("timing") or {}, final=True,
                               completed=d.get("completed"), stop_reason=d.get("stop_reason"),
                               metrics=d.get("metrics"))
            except Exception:  # telemetry must never break a run's shutdown
                pass
        self._pub.close()

    def __enter__(self) -> "TelemetryPublisher":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
