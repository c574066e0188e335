"""Dotted paths into raw scenario data: ``faults[0].value``, ``evaluation.start_s``, ``seed``.

A campaign overrides scenario fields by path on the raw data (the parsed TOML table), so
the scenario is then validated exactly as if the file had said so. A path is checked
against the scenario's model (:class:`~wmr_hil.config.scenario.ScenarioModel`, walked through its
pydantic fields) and against the base scenario's data (a list index must exist): a path
that names a field the scenario does not have is an error, not a silent no-op.
"""

from __future__ import annotations

import re
import types
import typing
from typing import Any, Union

from pydantic import BaseModel

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")

Path = tuple[Union[str, int], ...]


def parse_path(text: str) -> Path:
    """``"faults[0].value"`` -> ``("faults", 0, "value")``; ValueError if malformed."""
    parts: list[str | int] = []
    pos = 0
    text = text.strip()
    bad = ValueError(f"not a field path: {text!r} (expected e.g. faults[0].value or evaluation.start_s)")
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise bad
        if m.group(1) is not None:
            if m.group(0).startswith(".") != bool(parts):  # a dot between names, none first
                raise bad
            parts.append(m.group(1))
        else:
            if not parts:
                raise bad
            parts.append(int(m.group(2)))
        pos = m.end()
    if not parts:
        raise bad
    return tuple(parts)


def format_path(parts: Path) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + p
    return out


def _strip(ann: Any) -> Any:
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _is_model(a: Any) -> bool:
    return isinstance(a, type) and issubclass(a, BaseModel)


def _unwrap(ann: Any, data: Any = None) -> Any:
    """Annotated[X, ...] -> X; X | None -> X; a union of models (a tagged union such as the
    trajectory kinds) -> the member the data's ``kind`` selects, else the first."""
    while True:
        ann = _strip(ann)
        if typing.get_origin(ann) not in (Union, types.UnionType):
            return ann
        args = [_strip(a) for a in typing.get_args(ann) if a is not type(None)]
        models = [a for a in args if _is_model(a)]
        lists = [a for a in args if typing.get_origin(a) is list]
        if models:
            kind = data.get("kind") if isinstance(data, dict) else None
            chosen = [m for m in models if "kind" in m.model_fields and
                      kind in typing.get_args(_strip(m.model_fields["kind"].annotation))]
            return (chosen or models)[0]
        ann = lists[0] if lists else args[0] if len(args) == 1 else Any


def check_path(model: type[BaseModel], raw: Any, parts: Path) -> str | None:
    """None if ``parts`` names a field of ``model`` (with ``raw`` its data), else why not."""
    ann: Any = model
    data = raw
    for i, part in enumerate(parts):
        here = format_path(parts[:i]) or "the scenario"
        ann = _unwrap(ann, data)
        if isinstance(part, int):
            if typing.get_origin(ann) is not list:
                return f"{here} is not a list, so it has no [{part}]"
            n = len(data) if isinstance(data, list) else 0
            if part >= n:
                return (f"{here} has {n} entr{'y' if n == 1 else 'ies'} in the base scenario, "
                        f"so there is no {format_path(parts[:i + 1])}")
            ann = typing.get_args(ann)[0] if typing.get_args(ann) else Any
            data = data[part]
            continue
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            fields = ann.model_fields
            if part in fields:
                ann = fields[part].annotation
                data = data.get(part) if isinstance(data, dict) else None
                continue
            if ann.model_config.get("extra") == "allow" and isinstance(data, dict) and part in data:
                ann, data = Any, data[part]  # a free-form key the base scenario has
                continue
            known = sorted(fields) + (sorted(k for k in data if k not in fields)
                                      if isinstance(data, dict) and ann.model_config.get("extra") == "allow"
                                      else [])
            return f"{here} has no field '{part}'; its fields are: {', '.join(known)}"
        if ann is Any or typing.get_origin(ann) is dict:
            return None  # free-form below here: the scenario's own validation judges it
        return f"{here} is a value ({getattr(ann, '__name__', ann)}), it has no field '{part}'"
    return None


def set_path(raw: dict[str, Any], parts: Path, value: Any) -> None:
    """Set ``parts`` in ``raw`` (in place), making the tables on the way that are absent."""
    data: Any = raw
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(part, int):
            data = data[part]
            continue
        if not isinstance(data.get(part), (dict, list)):
            data[part] = [] if isinstance(nxt, int) else {}
        data = data[part]
    data[parts[-1]] = value
