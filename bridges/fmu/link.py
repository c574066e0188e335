"""The ``fmu`` link itself: instantiate, initialize, exchange in lockstep, shut down.

Value references are resolved when the link is made; :meth:`FmuLink.exchange` calls the
FMU's C functions directly on preallocated ctypes arrays.
"""

from __future__ import annotations

import ctypes
import logging
import shutil
import struct
import tempfile
from collections import deque
from pathlib import Path
from typing import Any, Mapping

from wmr_hil.exceptions import (LinkInitializationError, LinkOperationError,
                                PlantError)
from wmr_hil.seam.link import ConfigKind, Link, PlantParameters
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import Measurement

from .archive import check_binary, fmu_description, inspect_fmu, load_slave
from .check import check_mapping_file
from .calls import _LOG_SINKS, _fmi2_callbacks, _status_name, bind_fast, bind_functions
from .exchange import FmuExchange
from .me import MeExchange
from .mapping import MEASUREMENT_SIGNALS, LinkSettings, resolve_plant_config
from .probe import check_initial, probe_at_start
from .variables import lookup_variables, unit_warnings

log = logging.getLogger(__package__)


class FmuLink(FmuExchange, Link):
    """A co-simulation FMU stepped in lockstep; see :mod:`wmr_hil.bridges.fmu` for the mapping."""

    name = "fmu"
    time_mode = "lockstep"
    #: one instance can serve run after run (``keep_instance``, :meth:`rearm`)
    reusable = True
    cli_options = {"plant_config": "plant_config"}
    config_kinds = (ConfigKind("plant mapping", "a plant mapping ([fmu], [commands], [measurements])",
                               any_of=frozenset(("fmu", "commands", "measurements",
                                                  "plant_channels")), rank=30),)
    @classmethod
    def check_config(cls, path) -> dict[str, Any]:
        """``wmr-hil validate`` on a plant mapping file (through the link registry)."""
        return check_mapping_file(path, cls)

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 plant_config: str | Path | Mapping[str, Any] | None = None,
                 rk4_step_s: float = 1e-3, keep_instance: bool = False,
                 dt_s: float | None = None, mode: str = "lockstep"):
        # dt_s, mode: the runner's common options (wmr_hil.seam.link.COMMON_OPTIONS); the
        # FMU steps by exchange's dt and is paced by whatever clock runs it
        #: shutdown() terminates the instance but keeps it (and the extracted binary) for
        #: :meth:`rearm`; :meth:`close` frees it
        self.keep_instance = keep_instance
        self.robot = robot if robot is not None else RobotParams()
        self.initial = initial if initial is not None else InitialState()
        self.settings = LinkSettings(rk4_step_s=rk4_step_s)
        self._slave = None
        self._unzipdir: str | None = None
        self._component = None
        self._running = False
        self._failed = False
        self._messages: deque[str] = deque(maxlen=32)
        self._t = 0.0
        self._pending: dict[str, float] = {}
        self._probed_for: tuple[str, str] | None = None
        self.mapping = resolve_plant_config(plant_config)
        try:
            self._open()
            if self.mapping.motion_probe:
                probe_at_start(self)
        except BaseException:
            self._release()
            raise

    # -- set-up ---------------------------------------------------------------------------

    def _open(self) -> None:
        mp = self.mapping
        info = inspect_fmu(mp)
        if info.interface == "model-exchange":  # the same link, integrating between ticks
            self.__class__ = FmuMeLink
        self.fmu_file = info.file
        self.model_description = info.model_description
        self.fmi_version = info.fmi_version
        check_binary(mp, info)
        self._resolve(info.model_description)
        # extract and load the shared library
        self._unzipdir = tempfile.mkdtemp(prefix="wmr-hil-fmu-")
        self._slave = load_slave(mp, info, self._unzipdir)
        self._bind_functions()

    def _resolve(self, md) -> None:
        """Check every mapped name against the model description; build vr arrays."""
        mp = self.mapping
        found = lookup_variables(mp, md)
        for w in unit_warnings(mp, found, md):  # as `wmr-hil validate` says them
            log.warning("%s: %s", mp.source, w)
        cmd, meas, chan, par = found.commands, found.measurements, found.plant_channels, found.parameters
        vr_t = ctypes.c_uint
        # commands: u = scale*ours + offset
        cl, cr = mp.commands["tau_left_nm"], mp.commands["tau_right_nm"]
        self._u_vr = (vr_t * 2)(cmd["tau_left_nm"].valueReference, cmd["tau_right_nm"].valueReference)
        self._u_buf = (ctypes.c_double * 2)()
        # torques and plant channels in one array: a changed channel rides with the next
        # exchange's single set call instead of costing a call of its own
        chan_names = list(mp.plant_channels)
        self._nx = 2 + len(chan_names)
        self._x_vr = (vr_t * self._nx)(cmd["tau_left_nm"].valueReference, cmd["tau_right_nm"].valueReference,
                                       *(chan[k].valueReference for k in chan_names))
        self._x_buf = (ctypes.c_double * self._nx)()
        self._x_idx = {k: 2 + i for i, k in enumerate(chan_names)}
        self._dirty = False
        self._ucoef = (cl.scale, cl.offset, cr.scale, cr.offset)
        # measurements: unique output vrs, then per-signal (index, scale, offset)
        vrs: list[int] = []
        idx: dict[str, int] = {}
        for k in MEASUREMENT_SIGNALS:
            if k in meas:
                vr = meas[k].valueReference
                if vr not in vrs:
                    vrs.append(vr)
                idx[k] = vrs.index(vr)
        self._y_vr = (vr_t * len(vrs))(*vrs)
        # the outputs land after a slot for the time, so one unpack of the whole buffer is
        # the identity mapping's Measurement
        self._yt_buf = (ctypes.c_double * (1 + len(vrs)))()
        self._y_buf = (ctypes.c_double * len(vrs)).from_buffer(self._yt_buf, ctypes.sizeof(ctypes.c_double))
        self._yt_unpack = struct.Struct(f"{1 + len(vrs)}d").unpack_from
        self._ny = len(vrs)

        def coef(k):
            s = mp.measurements.get(k)
            return (idx[k], s.scale, s.offset) if s is not None else (0, 0.0, 0.0)

        self._derive_vw = not ("v_mps" in idx and "omega_radps" in idx)
        self._derive_wheels = not ("wheel_left_radps" in idx and "wheel_right_radps" in idx)
        self._ycoef = tuple(c for k in MEASUREMENT_SIGNALS for c in coef(k))
        # the FMU's outputs are our measurement, in our order and units (our own FMU):
        # no per-step arithmetic at all
        self._identity = (not self._derive_vw and not self._derive_wheels
                          and self._ycoef == tuple(c for i in range(7) for c in (i, 1.0, 0.0)))
        self._out_names = {k: mp.measurements[k].variable for k in idx}
        # plant channels
        self._chan = {}
        for k, s in mp.plant_channels.items():
            self._chan[k] = ((vr_t * 1)(chan[k].valueReference), (ctypes.c_double * 1)(), s.scale, s.offset)
        self.plant_channels = frozenset(self._chan)
        self._params = [(k, par[k].valueReference) for k in mp.parameters]
        self._names = {v.valueReference: v.name for v in md.modelVariables}

    def _bind_functions(self) -> None:
        """Private ctypes prototypes for the hot path (fmpy's wrappers allocate per call)."""
        (self._set_fn, self._get_fn, self._step_fn), self._fn_names = bind_functions(
            self._slave.dll, self.fmi_version)
        self._ev = ctypes.c_bool()
        self._term = ctypes.c_bool()
        self._early = ctypes.c_bool()
        self._last_t = ctypes.c_double()
        self._step_extra = (ctypes.pointer(self._ev), ctypes.pointer(self._term),
                            ctypes.pointer(self._early), ctypes.pointer(self._last_t))
        # the exchange's calls: unprototyped functions on arguments converted once
        self._fast = bind_fast(self._slave.dll, self.fmi_version)
        self._fmi2 = self.fmi_version == "2.0"
        sz = ctypes.c_size_t
        self._c_nx, self._c_ny, self._c_two = sz(self._nx), sz(self._ny), sz(2)
        self._c_t, self._c_h = ctypes.c_double(), ctypes.c_double()
        self._c_flag = ctypes.c_int(1) if self._fmi2 else ctypes.c_bool(True)
        self._c_comp = None

    # -- logging --------------------------------------------------------------------------

    def _on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        self._messages.append(text)
        log.log(logging.ERROR if status >= 3 else logging.WARNING if status >= 1 else logging.DEBUG,
                "FMU %s [%s] %s", self.fmu_file.name, _status_name(status), text)

    def _on_log3(self, env, status, category, message) -> None:  # pragma: no cover - C callback
        self._on_log(status, category, message)

    def _fmu_says(self) -> str:
        if not self._messages:
            return ""
        return ": FMU says: " + " | ".join(self._messages)

    def _call_error(self, fn: str, status: int, t_s: float | None, exc_type=PlantError, what: str = ""):
        from fmpy.fmi1 import FMICallException

        self._failed = status >= 3
        cause = FMICallException(function=fn, status=status)
        msg = f"FMU '{self.fmu_file.name}': {fn}{what} failed with status {status} ({_status_name(status)})" \
              + self._fmu_says()
        self._messages.clear()
        if issubclass(exc_type, LinkOperationError):
            return exc_type(msg, t_s=t_s), cause
        return exc_type(msg), cause

    # -- Link API -------------------------------------------------------------------------

    def start(self) -> Measurement:
        """Instantiate (or reset), write parameters, initialize; return the first measurement."""
        if self._is_shutdown:
            raise LinkOperationError("fmu link: start() after shutdown()")
        if self.mapping.motion_probe and self._probed_for != (repr(self.robot), repr(self.initial)):
            probe_at_start(self)  # a robot or initial state the probe has not seen (rearm)
        self._set_frame()
        self._instantiate()
        self._initialize()
        m = self._read(0.0)
        check_initial(self, m)
        return m

    def _instantiate(self) -> None:
        """A new instance, or the kept one reset (fmi2Reset / fmi3Reset)."""
        s = self._slave
        self._messages.clear()
        try:
            if self._component is None:
                if self.fmi_version == "2.0":
                    self._token = id(self)
                    _LOG_SINKS[self._token] = self
                    self._callbacks = _fmi2_callbacks(self._token)
                    s.instantiate(callbacks=self._callbacks)
                else:
                    s.instantiate(logMessage=self._on_log3)
                self._component = s.component
                self._c_comp = ctypes.c_void_p(self._component)
            else:
                s.reset()
        except Exception as exc:
            raise LinkInitializationError(
                f"{self.mapping.source}: cannot instantiate FMU '{self.fmu_file.name}': {exc}{self._fmu_says()}"
            ) from exc

    def _initialize(self) -> None:
        """Parameters, initialization mode, zero torque and the held plant channels."""
        s = self._slave
        self._running = False
        self._failed = False
        self._t = 0.0
        self._dt_plan = (None, 1, 0.0)
        try:
            values = [(vr, self.mapping.parameters[k].resolve(self.robot, self.initial, self.settings), k)
                      for k, vr in self._params]
            for vr, value, k in values:
                self._set_scalar(vr, value, f"parameters.{k}", LinkInitializationError)
            if self.fmi_version == "2.0":
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
            else:
                s.enterInitializationMode(startTime=0.0)
            # zero torque and the held plant channels, before the first step
            ub = self._u_buf
            a, b, c, d = self._ucoef
            ub[0], ub[1] = b, d
            self._set_inputs("commands")
            for ch, v in self._pending.items():
                self._set_channel(ch, v)
                _, _, scale, offset = self._chan[ch]
                self._x_buf[self._x_idx[ch]] = scale * v + offset
            self._dirty = False
            s.exitInitializationMode()
        except (LinkInitializationError, PlantError):
            raise
        except Exception as exc:
            raise LinkInitializationError(
                f"{self.mapping.source}: initializing FMU '{self.fmu_file.name}' failed: {exc}{self._fmu_says()}"
            ) from exc
        self._running = True

    def _set_scalar(self, vr: int, value: float, where: str, exc_type) -> None:
        arr_vr = (ctypes.c_uint * 1)(vr)
        arr = (ctypes.c_double * 1)(value)
        self._set_reals(arr_vr, arr, 1, exc_type, f" ({where}: {self._names.get(vr, vr)} = {value!r})")

    def command_zero(self) -> None:
        """Zero torque (the FMU inputs' zero-torque values); a no-op when not running."""
        if self._component is None or self._failed or not self._running:
            return
        a, b, c, d = self._ucoef
        self._u_buf[0], self._u_buf[1] = b, d
        try:
            self._set_inputs("command_zero")
        except PlantError as exc:  # the safe state is best effort at shutdown
            log.warning("%s", exc)

    def _shutdown(self) -> None:
        if not (self.keep_instance and self._component is not None and not self._failed):
            self._release()
        elif self._running:
            self._running = False
            try:
                self._slave.terminate()
            except Exception as exc:  # a later start() resets it, or rearm() refuses it
                self._failed = True
                log.warning("FMU %s: terminate failed: %s", self.fmu_file.name, exc)

    def rearm(self, robot: RobotParams | None = None, initial: InitialState | None = None,
              rk4_step_s: float | None = None, dt_s: float | None = None) -> bool:
        """Ready a kept instance (``keep_instance``, shut down) for another run, for this
        robot and initial state: its next :meth:`start` resets it (fmi2Reset / fmi3Reset)
        instead of extracting and instantiating again. False if it cannot be reused (not
        kept, freed, or failed with an FMI error): :meth:`close` it and make a new link."""
        if not self.keep_instance or self._slave is None or self._failed:
            return False
        self.shutdown()  # terminates it if a run is still on
        self.robot = robot if robot is not None else self.robot
        self.initial = initial if initial is not None else self.initial
        if rk4_step_s is not None:
            self.settings = LinkSettings(rk4_step_s=rk4_step_s)
        self._pending.clear()  # no plant channel of the last run leaks into this one
        ctypes.memset(self._x_buf, 0, ctypes.sizeof(self._x_buf))
        self._dirty = False
        self._is_shutdown = False
        return True

    def close(self) -> None:
        """Stop and free the instance for good (also a kept one)."""
        self.shutdown()
        self._release()

    def _release(self) -> None:
        s, self._slave = self._slave, None
        self._set_fn = self._get_fn = self._step_fn = None
        self._fast = None
        self._c_comp = None
        if s is not None:
            try:
                if self._component is not None:
                    if self._running and not self._failed:
                        try:
                            s.terminate()
                        except Exception as exc:  # still free the instance
                            log.warning("FMU %s: terminate failed: %s", self.fmu_file.name, exc)
                    s.freeInstance()  # frees the instance and unloads the library
                else:
                    s.freeLibrary()
            finally:
                self._component = None
                self._running = False
                _LOG_SINKS.pop(getattr(self, "_token", -1), None)
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    # -- what this plant is (realisation report, table header, JSON, recording) ----------

    @property
    def rigid_body(self) -> bool | None:
        """Our own plant FMU is the paper's rigid-body model; a third-party one: not known."""
        return True if self.mapping.builtin is not None else None

    def describe(self) -> dict[str, Any]:
        return {"link": self.name, "mapping": self.mapping.source,
                "fmu": fmu_description(self.fmu_file, self.model_description, self.fmi_version)}

    def robot_fields(self) -> frozenset[str]:
        return frozenset(p.ref.partition(".")[2] for p in self.mapping.parameters.values()
                         if p.ref is not None and p.ref.startswith("robot."))

    def parameters(self) -> PlantParameters:
        return PlantParameters(self.robot_fields(), self.mapping.source)

    def channel_detail(self, channel: str) -> str:
        s = self.mapping.plant_channels[channel]
        conv = "" if (s.scale, s.offset) == (1.0, 0.0) else \
            f" (fmu = {s.scale:g} * ours{f' + {s.offset:g}' if s.offset else ''})"
        return f"native: FMU input '{s.variable}'{conv}"

    def channel_fix(self, channel: str) -> str:
        used = {s.variable for sec in (self.mapping.commands, self.mapping.plant_channels)
                for s in sec.values()}
        free = [v.name for v in self.model_description.modelVariables
                if v.causality == "input" and v.name not in used]
        return (f"map an FMU input that sets it under [plant_channels] in {self.mapping.source} "
                f"({channel} = {{ variable = \"<FMU input>\", scale = ... }}); this FMU's unmapped "
                f"inputs are: {', '.join(free) or 'none'}. Or run it on a plant that offers it "
                f"(--plant reference, or the project's own FMU)")

    @property
    def t_s(self) -> float:
        """Simulation time of the last measurement."""
        return self._t

    def __repr__(self) -> str:
        return f"FmuLink({getattr(self, 'fmu_file', '?')!s}, fmi {getattr(self, 'fmi_version', '?')})"


class FmuMeLink(MeExchange, FmuLink):
    """A Model Exchange FMU integrated between ticks by the link (me.py); FmuLink makes it."""
