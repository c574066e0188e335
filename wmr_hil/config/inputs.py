"""What the user hands in, checked in one place: files, output paths, names, CLI numbers.

Every check raises :class:`~wmr_hil.exceptions.BadInputError` (or its
:class:`~wmr_hil.exceptions.ConfigError`), whose message names the flag, field or file,
the value and what was expected; the CLI turns it into exit 2 before anything runs.

- input files: :func:`read_text`, :func:`read_toml` (configs), :func:`check_input_file`
  (binary files such as an FMU or a DBC): exists, is a file, readable, not empty, UTF-8;
- output paths: :func:`check_output_file` (``--json``), :func:`check_output_dir`
  (``--record``, ``--plot``, ``--out``): the parent exists, a folder where a folder is
  wanted, writable; checked before a run starts, so a finished run never loses its results;
- names from configs used in file names: :func:`safe_name`, :func:`path_inside`;
- numbers on the command line: :func:`number` builds the argparse ``type=`` of each flag.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
import tomllib
from pathlib import Path
from typing import Any, Callable

from wmr_hil.exceptions import BadInputError, ConfigError

#: a config file larger than this is refused (the shipped ones are a few kB)
MAX_CONFIG_BYTES = 16 * 1024 * 1024
#: longest name taken from a config into a file name
MAX_NAME_CHARS = 64

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")
_DOTS = re.compile(r"\.{2,}")
_RUNS = re.compile(r"_{2,}")


# -- input files -------------------------------------------------------------------------------

def check_input_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` names an existing, readable, non-empty regular file; returns it."""
    p = Path(path).expanduser()
    try:
        if not p.exists():
            raise ConfigError(f"{what}: file not found: '{p}'")
        if p.is_dir():
            raise ConfigError(f"{what}: '{p}' is a folder, expected a file")
        if not p.is_file():
            raise ConfigError(f"{what}: '{p}' is not a regular file")
        with open(p, "rb") as f:
            if not f.read(1):
                raise ConfigError(f"{what}: '{p}' is empty")
    except PermissionError:
        raise ConfigError(f"{what}: cannot read '{p}': permission denied") from None
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read '{p}': {exc.strerror or exc}") from None
    return p


def read_text(path: str | os.PathLike[str], what: str,
              max_bytes: int | None = MAX_CONFIG_BYTES) -> str:
    """The whole of a text file, checked: a file, readable, not empty, not binary, UTF-8,
    at most ``max_bytes`` (default :data:`MAX_CONFIG_BYTES`, for a config file)."""
    p = check_input_file(path, what)
    try:
        size = p.stat().st_size
        if max_bytes is not None and size > max_bytes:
            raise ConfigError(f"{what}: '{p}' is {size} bytes; a config file is at most "
                              f"{max_bytes} bytes")
        data = p.read_bytes()
    except PermissionError:
        raise ConfigError(f"{what}: cannot read '{p}': permission denied") from None
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read '{p}': {exc.strerror or exc}") from None
    if not data.strip():
        raise ConfigError(f"{what}: '{p}' is empty (only whitespace)")
    if b"\0" in data:
        raise ConfigError(f"{what}: '{p}' is a binary file (a NUL byte at offset "
                          f"{data.index(0)}), expected UTF-8 text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what}: '{p}' is not UTF-8 text (byte 0x{data[exc.start]:02X} at "
                          f"offset {exc.start})") from None


def read_toml(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """A TOML config file as a dict; every failure is a :class:`ConfigError` naming it."""
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what}: not valid TOML: {exc}", source=str(path)) from None


# -- output paths ------------------------------------------------------------------------------

def _writable_dir(d: Path, what: str, role: str) -> None:
    if not d.exists():
        raise BadInputError(f"{what}: {role} '{d}' does not exist")
    if not d.is_dir():
        raise BadInputError(f"{what}: '{d}' is a file, expected a {role}")
    if not os.access(d, os.W_OK | os.X_OK):
        raise BadInputError(f"{what}: {role} '{d}' is not writable")
    try:  # what the kernel says, not the mode bits (root, read-only mounts, /proc)
        fd, probe = tempfile.mkstemp(prefix=".wmr-hil-probe-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise BadInputError(f"{what}: {role} '{d}' is not writable ({exc.strerror or exc})") from None


def check_output_file(path: str | os.PathLike[str], what: str) -> Path:
    """A file to be written: not a folder, its folder exists and is writable, and an
    existing file there is writable. Nothing is created."""
    p = Path(path).expanduser()
    if str(path) == "" or p.name in ("", ".", ".."):
        raise BadInputError(f"{what}: {str(path)!r} is not a file name")
    if p.is_dir():
        raise BadInputError(f"{what}: '{p}' is a folder, expected a file name")
    _writable_dir(p.parent if str(p.parent) else Path("."), what, "folder")
    if p.exists() and not os.access(p, os.W_OK):
        raise BadInputError(f"{what}: '{p}' exists and is not writable")
    return p


def check_output_dir(path: str | os.PathLike[str], what: str) -> Path:
    """A folder to write into: an existing writable folder, or a new one whose parent
    exists and is writable (created later, by the writer). Nothing is created here."""
    p = Path(path).expanduser()
    if str(path) == "":
        raise BadInputError(f"{what}: an empty path is not a folder")
    if p.exists():
        _writable_dir(p, what, "folder")
    else:
        _writable_dir(p.parent if str(p.parent) else Path("."), what, "parent folder")
    return p


def safe_name(name: str, what: str = "name") -> str:
    """A name from a config made safe for a file name: runs of anything but letters,
    digits, ``. _ + -`` become ``_``, and so do ``..`` (no path separator, no parent
    folder, no leading dot, no runs of ``_``), at most
    :data:`MAX_NAME_CHARS` characters."""
    s = _UNSAFE.sub("_", str(name))
    s = _RUNS.sub("_", _DOTS.sub("_", s)).lstrip(".")
    s = s[:MAX_NAME_CHARS].rstrip(".")
    if not s.strip("_"):
        raise BadInputError(f"{what}: {name!r} leaves nothing usable in a file name")
    return s


def path_inside(folder: str | os.PathLike[str], file_name: str, what: str = "output") -> Path:
    """``folder/file_name``, refused unless it resolves inside ``folder``."""
    base = Path(folder).resolve()
    p = (base / file_name).resolve()
    if p.parent != base:
        raise BadInputError(f"{what}: '{file_name}' would be written outside '{folder}'")
    return base / file_name


# -- numbers on the command line -----------------------------------------------------------

def number(kind: type = float, *, gt: float | None = None, ge: float | None = None,
           le: float | None = None, lt: float | None = None) -> Callable[[str], Any]:
    """An argparse ``type=``: a finite ``kind`` (``int`` or ``float``) within the bounds.
    NaN, inf, a float where an integer is wanted, and out-of-range values are refused
    with the value and the range (argparse names the flag and exits 2)."""
    bounds = []
    if gt is not None:
        bounds.append(f"> {gt:g}")
    if ge is not None:
        bounds.append(f">= {ge:g}")
    if lt is not None:
        bounds.append(f"< {lt:g}")
    if le is not None:
        bounds.append(f"<= {le:g}")
    want = ("an integer" if kind is int else "a finite number") + (
        " " + " and ".join(bounds) if bounds else "")

    def parse(text: str) -> Any:
        try:
            v = int(text, 10) if kind is int else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if kind is float and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        if ((gt is not None and not v > gt) or (ge is not None and not v >= ge)
                or (lt is not None and not v < lt) or (le is not None and not v <= le)):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse's "invalid <name> value" fallback
    return parse
