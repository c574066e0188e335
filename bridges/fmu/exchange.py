"""The FMU link's exchange path (the hot path): torques and plant channels in, one
doStep (or a whole number of them), the measurement out in our units."""

from __future__ import annotations

import math
from typing import Any

from wmr_hil.exceptions import LinkOperationError, PlantError
from wmr_hil.control.kinematics import body_from_wheels, wheels_from_body
from wmr_hil.control.signals import Measurement

_new = tuple.__new__  # a Measurement from a tuple, without its Python-level __new__
_isfinite = math.isfinite
_sum = sum


class FmuExchange:
    """Mixin of :class:`~.link.FmuLink`: everything a running link does per tick."""

    #: ``[frame] origin = "scenario"``: (x0, y0, cos th0, sin th0, th0) carrying the plant's
    #: pose (it starts at its own origin) into the scenario's frame; None: the identity
    _frame: tuple[float, float, float, float, float] | None = None

    def _set_frame(self) -> None:
        """The frame transform for this run's initial pose (start())."""
        if self.mapping.frame_origin != "scenario":
            self._frame = None
            return
        ini = self.initial
        self._frame = (ini.x_m, ini.y_m, math.cos(ini.theta_rad), math.sin(ini.theta_rad), ini.theta_rad)

    def _in_scenario_frame(self, m: Measurement) -> Measurement:
        """The plant's pose rotated by th0 and moved to (x0, y0); velocities are body-frame."""
        x0, y0, c, s, th0 = self._frame  # type: ignore[misc]
        return m._replace(x_m=x0 + c * m.x_m - s * m.y_m, y_m=y0 + s * m.x_m + c * m.y_m,
                          theta_rad=th0 + m.theta_rad)

    def _set_reals(self, vr_arr, buf, n: int, exc_type, detail: str) -> None:
        """Set ``n`` Real (FMI 2) / Float64 (FMI 3) variables from ctypes arrays; a status above
        fmiWarning raises ``exc_type`` with the FMU's message and ``detail``."""
        st = self._set_fn(self._component, vr_arr, n, buf) if self.fmi_version == "2.0" \
            else self._set_fn(self._component, vr_arr, n, buf, n)
        if st > 1:
            err, cause = self._call_error(self._fn_names[0], st, self._t, exc_type, detail)
            raise err from cause

    def _set_inputs(self, what: str) -> None:
        self._set_reals(self._u_vr, self._u_buf, 2, PlantError, f" ({what})")

    def _set_channel(self, channel: str, value: float) -> None:
        vr_arr, buf, scale, offset = self._chan[channel]
        buf[0] = scale * value + offset
        self._set_reals(vr_arr, buf, 1, PlantError, f" (plant_channels.{channel} = {value!r})")

    def set_plant_input(self, channel: str, value: float) -> None:
        if channel not in self._chan:
            super().set_plant_input(channel, value)  # raises UnsupportedChannelError
        value = float(value)
        self._pending[channel] = value
        if self._running:
            if not math.isfinite(value):
                self._set_channel(channel, value)  # the FMU refuses it, with its own message
            _, _, scale, offset = self._chan[channel]
            self._x_buf[self._x_idx[channel]] = scale * value + offset
            self._dirty = True

    def plant_input_setter(self, channel: str):
        if channel not in self._chan:
            super().set_plant_input(channel, 0.0)  # raises UnsupportedChannelError
        _, _, scale, offset = self._chan[channel]
        buf, i, pending, isfinite = self._x_buf, self._x_idx[channel], self._pending, math.isfinite

        def setter(value: float) -> None:
            if not self._running or not isfinite(value):
                self.set_plant_input(channel, value)
                return
            pending[channel] = value
            buf[i] = scale * value + offset
            self._dirty = True
        return setter

    def _plan(self, dt_s: float) -> tuple[Any, int, float]:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise LinkOperationError(f"fmu link: dt_s must be finite and > 0, got {dt_s!r}", t_s=self._t)
        step = self.mapping.communication_step_s
        if step is None:
            plan = (dt_s, 1, dt_s)
        else:
            k = round(dt_s / step)
            if k < 1 or abs(k * step - dt_s) > 1e-9 * dt_s:
                raise LinkOperationError(
                    f"fmu link: dt_s = {dt_s!r} is not a whole multiple of fmu.communication_step_s = "
                    f"{step!r} ({self.mapping.source})", t_s=self._t)
            plan = (dt_s, k, step)
        self._dt_plan = plan
        self._c_h.value = plan[2]
        return plan

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        if not self._running:
            raise LinkOperationError("fmu link: exchange() before start() or after a failure", t_s=self._t)
        a, b, c, d = self._ucoef
        comp = self._c_comp
        fset, fget, step = self._fast
        fmi2 = self._fmi2
        if self._dirty:  # channels changed since the last exchange: send all inputs at once
            self._dirty = False
            xb = self._x_buf
            xb[0] = a * tau_left_nm + b
            xb[1] = c * tau_right_nm + d
            st = fset(comp, self._x_vr, self._c_nx, xb) if fmi2 else \
                fset(comp, self._x_vr, self._c_nx, xb, self._c_nx)
        else:
            ub = self._u_buf
            ub[0] = a * tau_left_nm + b
            ub[1] = c * tau_right_nm + d
            st = fset(comp, self._u_vr, self._c_two, ub) if fmi2 else \
                fset(comp, self._u_vr, self._c_two, ub, self._c_two)
        t = self._t
        if st > 1:
            self._set_failed(st, t, tau_left_nm, tau_right_nm)
        plan = self._dt_plan
        if plan[0] != dt_s:
            plan = self._plan(dt_s)
        n = plan[1]
        ct, ch, flag = self._c_t, self._c_h, self._c_flag
        if fmi2 and n == 1:
            ct.value = t
            st = step(comp, ct, ch, flag)
        else:
            h = plan[2]
            extra = () if fmi2 else self._step_extra
            for i in range(n):
                ct.value = t + i * h
                st = step(comp, ct, ch, flag, *extra)
                if st > 1 or (not fmi2 and self._term.value):
                    t = t + i * h
                    break
        if st > 1 or (not fmi2 and self._term.value):
            self._step_failed(st, t)
        self._t = t = self._t + dt_s
        if not self._identity:
            return self._read(t)
        st = fget(comp, self._y_vr, self._c_ny, self._y_buf) if fmi2 else \
            fget(comp, self._y_vr, self._c_ny, self._y_buf, self._c_ny)
        if st > 1:
            self._running = False
            err, cause = self._call_error(self._fn_names[1], st, t, PlantError)
            raise err from cause
        ytb = self._yt_buf
        ytb[0] = t
        m = _new(Measurement, self._yt_unpack(ytb))
        if not _isfinite(_sum(m)):
            self._non_finite(t, m._asdict())
        return m if self._frame is None else self._in_scenario_frame(m)

    def _step_failed(self, st: int, t: float) -> None:
        """A doStep failed (status ``st``) or, FMI 3, asked to terminate: raise it."""
        self._running = False
        if st > 1:
            err, cause = self._call_error(self._fn_names[2], st, t, PlantError)
            raise err from cause
        raise PlantError(f"FMU '{self.fmu_file.name}': fmi3DoStep asked to terminate the simulation"
                         + self._fmu_says(), t_s=t)

    def _set_failed(self, st: int, t: float, tau_left_nm: float, tau_right_nm: float) -> None:
        """The torques' set call failed (status ``st``): raise the plant's error."""
        self._running = not (st >= 3)
        err, cause = self._call_error(self._fn_names[0], st, t, PlantError,
                                      f" (tau_left_nm = {tau_left_nm!r}, tau_right_nm = {tau_right_nm!r})")
        raise err from cause

    def exchange_prototyped(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        """:meth:`exchange` through the prototyped functions, the measurement built by
        :meth:`_read`: the plain path, kept as the fast one's specification
        (tests/test_tick_fastpath.py runs both on whole runs)."""
        if not self._running:
            raise LinkOperationError("fmu link: exchange() before start() or after a failure", t_s=self._t)
        a, b, c, d = self._ucoef
        ub = self._u_buf
        ub[0] = a * tau_left_nm + b
        ub[1] = c * tau_right_nm + d
        comp = self._component
        t = self._t
        if self._dirty:  # channels changed since the last exchange: send all inputs at once
            self._dirty = False
            xb, nx = self._x_buf, self._nx
            xb[0], xb[1] = ub[0], ub[1]
            if self.fmi_version == "2.0":
                st = self._set_fn(comp, self._x_vr, nx, xb)
            else:
                st = self._set_fn(comp, self._x_vr, nx, xb, nx)
        elif self.fmi_version == "2.0":
            st = self._set_fn(comp, self._u_vr, 2, ub)
        else:
            st = self._set_fn(comp, self._u_vr, 2, ub, 2)
        if st > 1:
            self._set_failed(st, t, tau_left_nm, tau_right_nm)
        plan = self._dt_plan
        if plan[0] != dt_s:
            plan = self._plan(dt_s)
        n, h = plan[1], plan[2]
        step = self._step_fn
        if self.fmi_version == "2.0":
            if n == 1:
                st = step(comp, t, h, 1)
            else:
                for i in range(n):
                    st = step(comp, t + i * h, h, 1)
                    if st > 1:
                        t = t + i * h
                        break
        else:
            e1, e2, e3, e4 = self._step_extra
            for i in range(n):
                st = step(comp, t + i * h, h, True, e1, e2, e3, e4)
                if st > 1 or self._term.value:
                    t = t + i * h
                    break
        if st > 1 or (self.fmi_version != "2.0" and self._term.value):
            self._step_failed(st, t)
        self._t = t = self._t + dt_s
        return self._read(t)

    def _read(self, t: float) -> Measurement:
        if self.fmi_version == "2.0":
            st = self._get_fn(self._component, self._y_vr, self._ny, self._y_buf)
        else:
            st = self._get_fn(self._component, self._y_vr, self._ny, self._y_buf, self._ny)
        if st > 1:
            self._running = False
            err, cause = self._call_error(self._fn_names[1], st, t, PlantError)
            raise err from cause
        if self._identity:
            m = Measurement(t, *self._y_buf)
            if not math.isfinite(m[1] + m[2] + m[3] + m[4] + m[5] + m[6] + m[7]):
                self._non_finite(t, m._asdict())
            return m if self._frame is None else self._in_scenario_frame(m)
        y = self._y_buf[:]
        (ix, sx, ox, iy, sy, oy, it, st_, ot, iv, sv, ov, iw, sw, ow,
         il, sl, ol, ir, sr, or_) = self._ycoef
        x = sx * y[ix] + ox
        yy = sy * y[iy] + oy
        th = st_ * y[it] + ot
        if self._derive_vw:
            wl = sl * y[il] + ol
            wr = sr * y[ir] + or_
            v, w = body_from_wheels(wl, wr, self.robot.wheel_radius_m, self.robot.half_track_m)
        else:
            v = sv * y[iv] + ov
            w = sw * y[iw] + ow
            if self._derive_wheels:
                wl, wr = wheels_from_body(v, w, self.robot.wheel_radius_m, self.robot.half_track_m)
            else:
                wl = sl * y[il] + ol
                wr = sr * y[ir] + or_
        if not math.isfinite(x + yy + th + v + w + wl + wr):
            self._non_finite(t, dict(x_m=x, y_m=yy, theta_rad=th, v_mps=v, omega_radps=w,
                                     wheel_left_radps=wl, wheel_right_radps=wr))
        m = Measurement(t, x, yy, th, v, w, wl, wr)
        return m if self._frame is None else self._in_scenario_frame(m)

    def _non_finite(self, t: float, values: dict[str, float]) -> None:
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if not bad:  # the finite values only overflowed when summed
            return
        self._running = False
        desc = ", ".join(f"{k} = {values[k]!r}" + (f" (from FMU output '{self._out_names[k]}')"
                                                    if k in self._out_names else " (derived)") for k in bad)
        raise PlantError(f"FMU '{self.fmu_file.name}' returned a non-finite measurement: {desc}"
                         + self._fmu_says(), t_s=t)
