"""Per-tick frame codecs: one ``struct`` call per frame instead of cantools' generic path.

:func:`codec_for` compiles a cantools message whose signals are byte-aligned little-endian
integers (8/16/32/64 bits) or IEEE floats (32/64 bits) with scale 1 and offset 0 (every
message of ``wmr.dbc``) into a :class:`StructCodec`; anything else gets a
:class:`CantoolsCodec` with the same interface. A compiled codec is checked against
cantools at build time (the bytes of sample frames, and the values and their types when
decoded), so the wire is exactly what cantools writes and reads. Values travel as tuples
in the message's signal order.
"""

from __future__ import annotations

import math
import struct
from typing import Any

_INT = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
        (32, False): "I", (32, True): "i", (64, False): "Q", (64, True): "q"}
_FLOAT = {32: "f", 64: "d"}


class CantoolsCodec:
    """cantools itself, behind the tuple interface (the fallback)."""

    def __init__(self, msg: Any):
        self.msg = msg
        self.names = tuple(s.name for s in msg.signals)
        self.length = msg.length

    def encode(self, *values: Any) -> bytes:
        return self.msg.encode(dict(zip(self.names, values)), strict=False)

    def decode(self, data: bytes | bytearray) -> tuple:
        d = self.msg.decode(bytes(data), decode_choices=False)
        return tuple(d[n] for n in self.names)


class StructCodec(CantoolsCodec):
    """A message as one ``struct.Struct`` (see the module doc)."""

    def __init__(self, msg: Any, fmt: str):
        super().__init__(msg)
        self._st = struct.Struct(fmt)
        self._pack = self._st.pack
        self.decode = self._st.unpack  # type: ignore[method-assign] # same values, same types

    def encode(self, *values: Any) -> bytes:
        try:
            return self._pack(*values)
        except (struct.error, OverflowError):  # out of the field's range: cantools decides
            return CantoolsCodec.encode(self, *values)


def _format(msg: Any) -> str | None:
    if msg.is_multiplexed() or msg.is_container:
        return None
    fmt, pos = ["<"], 0
    for s in sorted(msg.signals, key=lambda s: s.start):
        if (s.byte_order != "little_endian" or s.start % 8 or s.scale != 1 or s.offset != 0
                or s.start < pos * 8):
            return None
        code = _FLOAT.get(s.length) if s.is_float else _INT.get((s.length, s.is_signed))
        if code is None:
            return None
        fmt.append("x" * (s.start // 8 - pos) + code)
        pos = s.start // 8 + s.length // 8
    if pos > msg.length or [s.name for s in sorted(msg.signals, key=lambda s: s.start)] \
            != [s.name for s in msg.signals]:
        return None
    fmt.append("x" * (msg.length - pos))
    return "".join(fmt)


def _samples(msg: Any) -> list[tuple]:
    out = []
    for k in range(3):
        vals = []
        for s in msg.signals:
            if s.is_float:
                vals.append((1.5, -2.25, 0.1)[k])
            else:
                lo = s.minimum if s.minimum is not None else (-(1 << (s.length - 1)) if s.is_signed else 0)
                hi = s.maximum if s.maximum is not None else ((1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1)
                vals.append(int((lo, hi, (lo + hi) // 2)[k]))
        out.append(tuple(vals))
    return out


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(
        type(x) is type(y) and (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)))
        for x, y in zip(a, b))


def codec_for(msg: Any) -> CantoolsCodec:
    """The fastest codec that reads and writes exactly what cantools does for ``msg``."""
    ref = CantoolsCodec(msg)
    fmt = _format(msg)
    if fmt is None:
        return ref
    fast = StructCodec(msg, fmt)
    if fast._st.size != msg.length:
        return ref
    try:
        for vals in _samples(msg):
            data = ref.encode(*vals)
            if fast.encode(*vals) != data or not _same(fast.decode(data), ref.decode(data)):
                return ref
        zero = bytes(msg.length)
        if not _same(fast.decode(zero), ref.decode(zero)):
            return ref
    except Exception:  # noqa: BLE001 - a sample cantools refuses: keep cantools
        return ref
    return fast
