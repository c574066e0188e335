"""PyDrive: a differential-drive plant exported by pythonfmu (FMI 2.0 co-simulation), with
conventions other than ours: the usual wheel convention (right wheel faster turns left),
mm / deg / rpm / mN.m, the initial pose as parameters. The rigid body of eq. 9-10 (no fault
inputs), classical RK4 sub-steps of at most ``max_step_s``. Built by the tests (slow tier)."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PyDrive(Fmi2Slave):
    author = "wmr-hil tests"
    description = "PyDrive: a differential-drive plant in Python (pythonfmu)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass_kg, self.inertia_kgm2, self.wheel_mm, self.track_mm = 15.0, 2.5, 100.0, 1000.0
        self.x0_mm = self.y0_mm = self.yaw0_deg = 0.0
        self.max_step_s = 1e-3
        self.torque_L_mNm = self.torque_R_mNm = 0.0
        self.x_mm = self.y_mm = self.yaw_deg = self.rpm_L = self.rpm_R = 0.0
        self._s = None
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        for n in ("mass_kg", "inertia_kgm2", "wheel_mm", "track_mm", "x0_mm", "y0_mm", "yaw0_deg", "max_step_s"):
            self.register_variable(Real(n, **par))
        for n in ("torque_L_mNm", "torque_R_mNm"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        for n in ("x_mm", "y_mm", "yaw_deg", "rpm_L", "rpm_R"):
            self.register_variable(Real(n, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._s = [self.x0_mm / 1000.0, self.y0_mm / 1000.0, math.radians(self.yaw0_deg), 0.0, 0.0]
        self._out()

    def _out(self):
        x, y, th, v, w = self._s
        r, R = self.wheel_mm / 1000.0, self.track_mm / 2000.0
        self.x_mm, self.y_mm, self.yaw_deg = 1000.0 * x, 1000.0 * y, math.degrees(th)
        self.rpm_L = (v - R * w) / r * 60.0 / (2.0 * math.pi)   # usual convention: left is inner
        self.rpm_R = (v + R * w) / r * 60.0 / (2.0 * math.pi)

    def do_step(self, current_time, step_size):
        r, R = self.wheel_mm / 1000.0, self.track_mm / 2000.0
        tl, tr = self.torque_L_mNm / 1000.0, self.torque_R_mNm / 1000.0
        vdot = (tl + tr) / (r * self.mass_kg)
        wdot = R * (tr - tl) / (r * self.inertia_kgm2)       # right minus left yaws positive
        n = max(1, math.ceil(step_size / self.max_step_s - 1e-9))
        hs = step_size / n
        x, y, th, v, w = self._s
        for _ in range(n):
            k1x, k1y, k1t = v * math.cos(th), v * math.sin(th), w
            v2, w2 = v + 0.5 * hs * vdot, w + 0.5 * hs * wdot
            th2 = th + 0.5 * hs * k1t
            k2x, k2y, k2t = v2 * math.cos(th2), v2 * math.sin(th2), w2
            th3 = th + 0.5 * hs * k2t
            k3x, k3y, k3t = v2 * math.cos(th3), v2 * math.sin(th3), w2
            v4, w4 = v + hs * vdot, w + hs * wdot
            th4 = th + hs * k3t
            k4x, k4y, k4t = v4 * math.cos(th4), v4 * math.sin(th4), w4
            x += hs / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y += hs / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            th += hs / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
            v, w = v4, w4
        self._s = [x, y, th, v, w]
        self._out()
        return True
