"""PyDrive3: a differential-drive plant exported by pythonfmu3 (FMI 3.0 co-simulation), with
conventions other than ours and than PyDrive's: the usual wheel convention with the right
motor mounted mirrored (a positive torque drives its wheel backwards, its encoder counts
backwards), positions in cm, the heading in degrees counted clockwise (a compass), wheel
speeds in rad/s, torques in N.m. The rigid body of eq. 9-10, RK4 sub-steps of at most
``max_step_s``. Built by the tests (slow tier)."""

import math

from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64


class PyDrive3(Fmi3Slave):
    author = "wmr-hil tests"
    description = "PyDrive3: a differential-drive plant in Python (pythonfmu3)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.mass, self.inertia, self.wheel_radius, self.wheel_base = 15.0, 2.5, 0.1, 1.0
        self.x0_cm = self.y0_cm = self.heading0_cw_deg = 0.0
        self.max_step_s = 1e-3
        self.torque_left, self.torque_right_mirrored = 0.0, 0.0
        self.x_cm = self.y_cm = self.heading_cw_deg = self.omega_left = self.omega_right_mirrored = 0.0
        self._s = None
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        par = dict(causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed)
        for n in ("mass", "inertia", "wheel_radius", "wheel_base", "x0_cm", "y0_cm", "heading0_cw_deg",
                  "max_step_s"):
            self.register_variable(Float64(n, **par))
        for n in ("torque_left", "torque_right_mirrored"):
            self.register_variable(Float64(n, causality=Fmi3Causality.input))
        for n in ("x_cm", "y_cm", "heading_cw_deg", "omega_left", "omega_right_mirrored"):
            self.register_variable(Float64(n, causality=Fmi3Causality.output))

    def exit_initialization_mode(self):
        self._s = [self.x0_cm / 100.0, self.y0_cm / 100.0, -math.radians(self.heading0_cw_deg), 0.0, 0.0]
        self._out()

    def _out(self):
        x, y, th, v, w = self._s
        r, R = self.wheel_radius, self.wheel_base / 2.0
        self.x_cm, self.y_cm, self.heading_cw_deg = 100.0 * x, 100.0 * y, -math.degrees(th)
        self.omega_left = (v - R * w) / r              # usual convention: left is the inner wheel
        self.omega_right_mirrored = -(v + R * w) / r

    def do_step(self, current_time, step_size):
        r, R = self.wheel_radius, self.wheel_base / 2.0
        tl, tr = self.torque_left, -self.torque_right_mirrored
        vdot = (tl + tr) / (r * self.mass)
        wdot = R * (tr - tl) / (r * self.inertia)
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
        self.time = current_time + step_size
        self._out()
        return True
