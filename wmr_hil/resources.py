"""Files shipped inside the package: configs, bus definitions, the FMU's C sources.

Found through :mod:`importlib.resources`, never through the repository root, so an
installed wheel runs from any folder. In the repository these are the top-level
``configs/`` and ``fmus/`` folders, mapped by ``pyproject.toml`` to the packages
``wmr_hil.configs`` and ``wmr_hil.fmus`` (as ``bridges/`` is mapped to ``wmr_hil.bridges``).
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

from wmr_hil.exceptions import ConfigError


def _dir(package: str) -> Path:
    p = Path(os.fspath(files(package)))
    if not p.is_dir():  # pragma: no cover - a zipped install
        raise RuntimeError(f"{package}: package data must be installed as files, not zipped ({p})")
    return p


def configs_dir() -> Path:
    """The packaged ``configs`` folder (robot, controllers, scenarios, plants, can, zenoh)."""
    return _dir("wmr_hil.configs")


def config_path(*parts: str) -> Path:
    """A packaged config file or folder, e.g. ``config_path("can", "wmr.dbc")``."""
    return configs_dir().joinpath(*parts)


def fmu_sources_dir(model: str = "wmr_plant") -> Path:
    """The C sources of a packaged plant FMU (``fmus/<model>``)."""
    return _dir("wmr_hil.fmus") / model


def scenarios_dir() -> Path:
    return config_path("scenarios")


def packaged_scenarios() -> dict[str, Path]:
    """Packaged scenario name -> file, sorted by name."""
    return {p.stem: p for p in sorted(scenarios_dir().glob("*.toml"))}


def resolve_scenario(arg: str | os.PathLike[str]) -> Path:
    """A scenario argument: a path to a file, or the name of a packaged scenario
    (``case2``, ``case2.toml``). A path that exists wins over a packaged name."""
    p = Path(arg).expanduser()
    try:
        if p.exists():
            return p
    except OSError:  # a folder on the way that may not be entered: the loader says so
        return p
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    known = packaged_scenarios()
    if str(arg) in (name, name + ".toml") and name in known:
        return known[name]
    raise ConfigError(
        f"scenario: file not found: {str(arg)!r}, and no packaged scenario of that name; "
        f"packaged scenarios are: {', '.join(known) or 'none'} (see 'wmr-hil scenarios')")
