"""Model Exchange FMUs (FMI 2.0) behind the same ``fmu`` link: the link integrates the
FMU's derivatives between ticks.

``[fmu] interface = "model-exchange"`` (the user's choice, also for an FMU that offers
nothing else: it comes with a solver and a tolerance) makes
:class:`~.link.FmuLink` a :class:`~.link.FmuMeLink` (this mixin on the link); the loop
cannot tell. Between two ticks the
inputs are held (as a co-simulation doStep holds them) and the states are integrated by

- ``solver = "cvode"`` (default): fmpy's CVode (BDF, variable step), ``relative_tolerance``
  (default 1e-8; absolute tolerance = the states' nominals x the relative one), re-initialised
  at every tick, where the held inputs jump;
- ``solver = "euler"``: fmpy's fixed-step forward Euler, ``solver_step_s`` (default
  ``link.rk4_step_s``);
- ``solver = "rk4"``: classical fixed-step RK4 on the same callbacks, ``solver_step_s``.

As the standard asks: after initialization the event iteration (``fmi2NewDiscreteStates``
until no new discrete states are needed), then continuous-time mode; a step never passes
a time event (``nextEventTime``); after each accepted step ``fmi2CompletedIntegratorStep``,
and an event iteration where it, a state event (an event indicator's zero crossing) or a
time event asks for one, the solver re-initialised when the states changed; a request to
terminate is a :class:`~wmr_hil.exceptions.PlantError`.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from wmr_hil.control.signals import Measurement
from wmr_hil.exceptions import LinkOperationError, PlantError


class Rk4:
    """Classical fixed-step RK4 with fmpy's solver interface (``step``, ``reset``)."""

    def __init__(self, nx, nz, get_x, set_x, get_dx, get_z, set_time, h):
        self.get_x, self.set_x, self.get_dx, self.get_z, self.set_time = get_x, set_x, get_dx, get_z, set_time
        self.h = h
        self.x, self.k = np.zeros(nx), [np.zeros(nx) for _ in range(4)]
        self.tmp = np.zeros(nx)
        self.z, self.prez = np.zeros(nz), np.zeros(nz)
        p = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        self._px, self._pk, self._ptmp, self._pz = p(self.x), [p(k) for k in self.k], p(self.tmp), p(self.z)
        if nz:
            self.get_z(self._pz, nz)

    def _f(self, t, x, i):
        self.tmp[:] = x
        self.set_time(t)
        self.set_x(self._ptmp, self.tmp.size)
        self.get_dx(self._pk[i], self.tmp.size)
        return self.k[i]

    def step(self, t, t_next):
        n = max(1, math.ceil((t_next - t) / self.h - 1e-9))
        hs = (t_next - t) / n
        self.get_x(self._px, self.x.size)
        x = self.x.copy()
        for j in range(n):
            tj = t + j * hs
            k1 = self._f(tj, x, 0)
            k2 = self._f(tj + 0.5 * hs, x + 0.5 * hs * k1, 1)
            k3 = self._f(tj + 0.5 * hs, x + 0.5 * hs * k2, 2)
            k4 = self._f(tj + hs, x + hs * k3, 3)
            x = x + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.x[:] = x
        self.set_time(t_next)
        self.set_x(self._px, self.x.size)
        roots = np.zeros(self.z.size, dtype=np.int32)
        if self.z.size:
            self.prez[:] = self.z
            self.get_z(self._pz, self.z.size)
            roots[(self.prez < 0) & (self.z >= 0)] = -1
            roots[(self.prez > 0) & (self.z <= 0)] = 1
        return bool(roots.any()), roots, t_next

    def reset(self, time):
        pass


class MeExchange:
    """Mixin of :class:`~.link.FmuMeLink`: a Model Exchange FMU integrated between ticks."""

    def _bind_functions(self) -> None:
        u32p, dblp = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_double)
        vp, sz = ctypes.c_void_p, ctypes.c_size_t
        fns = []
        for n in ("fmi2SetReal", "fmi2GetReal"):
            f = self._slave.dll[n]
            f.argtypes, f.restype = [vp, u32p, sz, dblp], ctypes.c_int
            fns.append(f)
        self._set_fn, self._get_fn = fns
        self._step_fn = None
        self._fn_names = ("fmi2SetReal", "fmi2GetReal", "fmi2CompletedIntegratorStep")
        self._fast = None
        self._fmi2 = True
        self._c_comp = None
        md = self.model_description
        self._n_states, self._n_ind = len(md.derivatives), md.numberOfEventIndicators or 0
        self._solver = None

    def _initialize(self) -> None:
        lag = getattr(self.robot, "motor_time_constant_s", 0.0)
        if self.mapping.builtin is not None and lag:  # the own plant's motor torques are no ME states
            from wmr_hil.exceptions import LinkConfigError

            raise LinkConfigError(
                f"{self.mapping.source}: fmu.interface = \"model-exchange\": robot.motor_time_constant_s = "
                f"{lag!r}, but the project's plant FMU has motor lag in co-simulation only; use "
                f"interface = \"co-simulation\" for this robot")
        super()._initialize()  # parameters, initialization mode, inputs, exit
        s = self._slave
        try:
            self._next_event = self._event_iteration(0.0)
            s.enterContinuousTimeMode()
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"FMU '{self.fmu_file.name}': the initial event iteration failed: {exc}"
                             + self._fmu_says(), t_s=0.0) from exc
        self._solver = self._make_solver()

    def _make_solver(self):
        s, mp = self._slave, self.mapping
        args = dict(nx=self._n_states, nz=self._n_ind, get_x=s.getContinuousStates, set_x=s.setContinuousStates,
                    get_dx=s.getDerivatives, get_z=s.getEventIndicators)
        h = mp.solver_step_s or self.settings.rk4_step_s
        if mp.solver == "cvode":
            from fmpy.sundials import CVodeSolver

            return CVodeSolver(get_nominals=s.getNominalsOfContinuousStates, set_time=s.setTime, input=None,
                               startTime=0.0, maxStep=h, relativeTolerance=mp.relative_tolerance,
                               maxNumSteps=100000, **args)
        if mp.solver == "euler":
            from fmpy.simulation import ForwardEuler

            self._euler_h = h
            return ForwardEuler(input=None, **args)
        return Rk4(set_time=s.setTime, h=h, **args)

    def _event_iteration(self, t: float) -> float | None:
        """fmi2NewDiscreteStates until settled; the next time event (None: none)."""
        s = self._slave
        for _ in range(1000):
            need, term, _, changed, defined, t_next = s.newDiscreteStates()
            if term:
                raise PlantError(f"FMU '{self.fmu_file.name}' asked to terminate the simulation"
                                 + self._fmu_says(), t_s=t)
            self._states_changed = changed
            if not need:
                return t_next if defined else None
        raise PlantError(f"FMU '{self.fmu_file.name}': the event iteration did not settle in 1000 "
                         "rounds" + self._fmu_says(), t_s=t)

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        if not self._running:
            raise LinkOperationError("fmu link: exchange() before start() or after a failure", t_s=self._t)
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise LinkOperationError(f"fmu link: dt_s must be finite and > 0, got {dt_s!r}", t_s=self._t)
        a, b, c, d = self._ucoef
        if self._dirty:
            self._dirty = False
            xb = self._x_buf
            xb[0], xb[1] = a * tau_left_nm + b, c * tau_right_nm + d
            self._set_reals(self._x_vr, xb, self._nx, PlantError, " (inputs)")
        else:
            ub = self._u_buf
            ub[0], ub[1] = a * tau_left_nm + b, c * tau_right_nm + d
            self._set_reals(self._u_vr, ub, 2, PlantError, f" (tau_left_nm = {tau_left_nm!r}, "
                                                           f"tau_right_nm = {tau_right_nm!r})")
        t, t_end = self._t, self._t + dt_s
        try:
            self._integrate(t, t_end)
        except PlantError:
            self._running = False
            raise
        except Exception as exc:
            self._running = False
            raise PlantError(f"FMU '{self.fmu_file.name}' ({self.mapping.solver}): {exc}" + self._fmu_says(),
                             t_s=t) from exc
        self._t = t_end
        return self._read(t_end)

    def _integrate(self, t: float, t_end: float) -> None:
        s, solver = self._slave, self._solver
        solver.reset(t)  # the held inputs jumped at t
        while t < t_end - 1e-12 * max(1.0, abs(t_end)):
            t_stop = t_end if self._next_event is None else min(t_end, self._next_event)
            if self.mapping.solver == "euler":  # fixed steps of solver_step_s
                t_stop = min(t_stop, t + self._euler_h)
                if t_end - t_stop < 1e-12 * max(1.0, abs(t_end)):
                    t_stop = t_end
            state_event, _, t = solver.step(t, t_stop)
            s.setTime(t)
            step_event, term = s.completedIntegratorStep()
            if term:
                raise PlantError(f"FMU '{self.fmu_file.name}' asked to terminate the simulation"
                                 + self._fmu_says(), t_s=t)
            time_event = self._next_event is not None and t >= self._next_event
            if state_event or step_event or time_event:
                s.enterEventMode()
                self._next_event = self._event_iteration(t)
                s.enterContinuousTimeMode()
                if self._states_changed:
                    solver.reset(t)

    def describe(self):
        d = super().describe()
        mp = self.mapping
        d["fmu"] = dict(d["fmu"], interface="model-exchange", solver=mp.solver,
                        **({"relative_tolerance": mp.relative_tolerance} if mp.solver == "cvode" else
                           {"solver_step_s": mp.solver_step_s or self.settings.rk4_step_s}))
        return d
