"""The FMI call layer: logging callbacks, status names, private ctypes prototypes."""

from __future__ import annotations

import ctypes
from typing import Protocol


class LogSink(Protocol):
    """What the FMI 2 log dispatcher hands a message to (an FmuLink)."""

    def _on_log(self, status: int, category: bytes | None, message: bytes | None) -> None: ...

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


def _status_name(status: int) -> str:
    return _STATUS[status] if 0 <= status < len(_STATUS) else f"illegal status {status}"


# FMI 2 logging: fmpy's variadic-logger proxy keeps ONE Python logger per process, so all
# our FMI 2 instances share one dispatcher that routes by componentEnvironment.

_LOG_SINKS: dict[int, LogSink] = {}
_fmi2_dispatch_cb = None


def _fmi2_dispatch(env, instance_name, status, category, message):  # pragma: no cover - C callback
    link = _LOG_SINKS.get(env or 0)
    if link is not None:
        link._on_log(status, category, message)
    else:  # someone else's FMU (fmpy's default callbacks): behave like fmpy does
        from fmpy.fmi2 import printLogMessage

        printLogMessage(env, instance_name, status, category, message)


def _fmi2_callbacks(token: int):
    global _fmi2_dispatch_cb
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    if _fmi2_dispatch_cb is None:
        _fmi2_dispatch_cb = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
    cb = fmi2CallbackFunctions()
    cb.logger = _fmi2_dispatch_cb
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = token
    addLoggerProxy(ctypes.byref(cb))  # (re)points the proxy at our dispatcher
    return cb


def bind_functions(dll, fmi_version: str):
    """Private ctypes prototypes for the hot path (fmpy's wrappers allocate per call):
    ``((set, get, doStep), names)`` for Float64/Real of the given FMI version."""
    u32p, dblp, boolp = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_bool)
    vp, sz, dbl = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double
    if fmi_version == "2.0":
        names = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
        sig = ([vp, u32p, sz, dblp], [vp, u32p, sz, dblp], [vp, dbl, dbl, ctypes.c_int])
    else:
        names = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")
        sig = ([vp, u32p, sz, dblp, sz], [vp, u32p, sz, dblp, sz],
               [vp, dbl, dbl, ctypes.c_bool, boolp, boolp, boolp, dblp])
    fns = []
    for n, argtypes in zip(names, sig):
        f = dll[n]  # a new function object: fmpy's own keeps its prototype
        f.argtypes = argtypes
        f.restype = ctypes.c_int
        fns.append(f)
    return tuple(fns), names


def bind_fast(dll, fmi_version: str):
    """The same three functions without argument prototypes, for the exchange: the caller
    passes ctypes objects of the exact C types (``c_void_p`` instance, ``c_size_t``,
    ``c_double``, arrays, pointers), built once, so a call converts nothing. Measured:
    about half the cost of a prototyped call (ctypes runs ``from_param`` for each
    argument of a prototype on every call)."""
    names = (("fmi2SetReal", "fmi2GetReal", "fmi2DoStep") if fmi_version == "2.0"
             else ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep"))
    fns = []
    for n in names:
        f = dll[n]  # a new function object each time
        f.argtypes = None
        f.restype = ctypes.c_int
        fns.append(f)
    return tuple(fns)
