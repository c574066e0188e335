"""The ``demo`` link: the reference plant under another name, configured by a file of its
own kind (``[demo_plant]``), which ``wmr-hil validate`` recognises through the link."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import LinkConfigError
from wmr_hil.seam.link import ConfigKind
from wmr_hil.seam.reference import ReferencePlantLink

KEYS = {"label", "note"}


def load_demo(path: str | Path) -> dict[str, Any]:
    """A demo plant file: ``[demo_plant] label = "..."`` (and an optional ``note``)."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise LinkConfigError(f"{path}: cannot read the demo plant file: {exc}") from exc
    table = data.get("demo_plant")
    if not isinstance(table, dict):
        raise LinkConfigError(f"{path}: demo_plant: expected a table, got {table!r}")
    unknown = sorted(set(table) - KEYS)
    if unknown:
        raise LinkConfigError(f"{path}: demo_plant: unknown key(s) {', '.join(unknown)}; "
                              f"known: {', '.join(sorted(KEYS))}")
    if not isinstance(table.get("label"), str) or not table["label"]:
        raise LinkConfigError(f"{path}: demo_plant.label: expected a non-empty string, "
                              f"got {table.get('label')!r}")
    return table


class DemoLink(ReferencePlantLink):
    """The pure-Python rigid-body plant, named ``demo``, labelled by its plant file."""

    name = "demo"
    cli_options = {"plant_config": "plant_config"}
    config_kinds = (ConfigKind("demo plant file", "a demo plant file ([demo_plant])",
                               all_of=frozenset({"demo_plant"})),)
    node_cli = "wmr_hil_demo_plugin.node:register_cli"

    def __init__(self, robot, initial, rk4_step_s: float = 1e-3, dt_s: float | None = None,
                 mode: str = "lockstep", plant_config: str | Path | None = None):
        self.label = load_demo(plant_config)["label"] if plant_config is not None else "unlabelled"
        super().__init__(robot, initial, rk4_step_s, dt_s, mode)

    @classmethod
    def check_config(cls, path: str | Path) -> dict[str, Any]:
        table = load_demo(path)
        return {"kind": "demo plant file", "warnings": [],
                "lines": [f"demo plant '{table['label']}'"]}

    def describe(self) -> dict[str, Any]:
        return {"link": self.name, "served_plant": f"demo plant '{self.label}'"}
