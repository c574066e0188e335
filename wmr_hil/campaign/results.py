"""A run's result as a campaign row's metric columns: plain values, and the names a run
of a scenario reports (probed once when the campaign is loaded)."""

from __future__ import annotations

import json
import math
from typing import Any

from wmr_hil.exceptions import WmrHilError


def plain_value(v: Any) -> Any:
    """A metric or parameter as a column value: a number, text, a bool or None (non-finite
    floats become None, anything else its JSON)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    return json.dumps(v, sort_keys=True, default=str)


def result_metrics(res: Any) -> dict[str, Any]:
    """A run's metrics as one flat dict of plain values (the run reports them; nothing
    here knows their names)."""
    out: dict[str, Any] = {}
    for part in (res.observer or {}, res.metrics or {}):
        out.update(part)
    for k, v in (res.extra or {}).items():
        out.setdefault(k, v)
    return {k: plain_value(v) for k, v in out.items()}


def probe_metrics(sc: Any, controller: str) -> dict[str, Any]:
    """The metrics a run of ``sc`` with ``controller`` reports, by name, with the values of
    a two-tick run on the reference plant (or, where that plant refuses the scenario, the
    accumulators' initial values): their names, and the types of those not None."""
    from wmr_hil.run.runner import build_metrics, run_scenario

    try:
        return result_metrics(run_scenario(sc, controller, "reference", duration_s=2 * sc.dt_s))
    except WmrHilError:
        m = build_metrics(sc)
        return {k: plain_value(v) for k, v in {**m.observer_metrics(), **m.controller_metrics()}.items()}


def probe_metric_names(sc: Any, controller: str) -> list[str]:
    return list(probe_metrics(sc, controller))
