"""The pure-Python reference plant (eq. 2, 9, 10, 11) and its link, named ``reference``.

State ``[x, y, theta, v, omega]``; ``v, omega`` are the wheel-side velocities of eq. (9);
the pose moves with ``v_real = (1 - k_v) v`` and ``omega_real = (1 - k_w) omega``
(eq. 11 with Delta_v = k_v v). Inputs (torques, Delta_m, Delta_I, k_v, k_w) are held over
each communication step, which a fixed-step classical RK4 sub-steps so that no sub-step
exceeds ``rk4_step_s``. The C plant in ``fmus/wmr_plant`` is the same arithmetic in the
same order, so both agree to rounding.

Friction and motor lag (not in the paper; zero in ``configs/robot.toml``, set in
``configs/robot_realistic.toml``): each wheel i (speed w_i = (v +- R omega)/r) loses
``b w_i + tau_c w_i / sqrt(w_i^2 + w_s^2)`` (viscous plus a smooth Coulomb sign, equal to
+-1 within 1e-3 once |w_i| > 22 w_s, and 0 at rest), and each motor's torque follows its
command with a first-order lag ``tau_m' = (tau_cmd - tau_m) / T_m`` (T_m = 0: none). The
state then grows to ``[x, y, theta, v, omega, tau_m_left, tau_m_right]`` and RK4 sees
state-dependent accelerations. With all three zero the original arithmetic runs, bit for
bit.
"""

from __future__ import annotations

import math

from wmr_hil.seam.link import Link
from wmr_hil.control.kinematics import Kinematics
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import PLANT_CHANNELS, Measurement


def substeps(h_s: float, max_step_s: float) -> int:
    """Number of equal RK4 sub-steps so that none exceeds ``max_step_s``."""
    return max(1, math.ceil(h_s / max_step_s - 1e-9))


class ReferencePlant:
    """Fixed-step RK4 integrator of the WMR model. Pure: no clock, no I/O."""

    __slots__ = ("m0", "i0", "r", "R", "kin", "max_step", "x", "y", "th", "v", "w", "t",
                 "dm", "di", "kv", "kw", "b", "tc", "ws2", "tm", "frictionless",
                 "tau_ml", "tau_mr")

    def __init__(self, robot: RobotParams, initial: InitialState, rk4_step_s: float = 1e-3):
        if not (rk4_step_s > 0 and math.isfinite(rk4_step_s)):
            raise ValueError(f"rk4_step_s: must be > 0, got {rk4_step_s!r}")
        self.m0 = robot.mass_kg
        self.i0 = robot.inertia_kgm2
        self.r = robot.wheel_radius_m
        self.R = robot.half_track_m
        self.kin = Kinematics.of(robot)
        self.max_step = rk4_step_s
        self.t = 0.0
        self.x, self.y, self.th = initial.x_m, initial.y_m, initial.theta_rad
        self.v, self.w = initial.v_mps, initial.omega_radps
        self.dm = self.di = self.kv = self.kw = 0.0
        self.b = robot.wheel_viscous_friction_nms
        self.tc = robot.wheel_coulomb_friction_nm
        ws = robot.coulomb_smoothing_radps
        self.ws2 = ws * ws
        self.tm = robot.motor_time_constant_s
        if not ws > 0.0:
            raise ValueError(f"coulomb_smoothing_radps: must be > 0, got {ws!r}")
        self.frictionless = self.b == 0.0 and self.tc == 0.0 and self.tm == 0.0
        self.tau_ml = self.tau_mr = 0.0  # motor torques (states when motor_time_constant_s > 0)

    def step(self, tau_l: float, tau_r: float, h: float) -> None:
        """Advance by ``h`` seconds with the inputs held."""
        if not self.frictionless:
            self._step_friction(tau_l, tau_r, h)
            return
        n = substeps(h, self.max_step)
        hs = h / n
        # eq. (10): accelerations are constant over the step (inputs held)
        vdot = (tau_l + tau_r) / (self.r * (self.m0 + self.dm))
        wdot = self.R * (tau_l - tau_r) / (self.r * (self.i0 + self.di))
        cv = 1.0 - self.kv
        cw = 1.0 - self.kw
        x, y, th, v, w = self.x, self.y, self.th, self.v, self.w
        cos, sin = math.cos, math.sin
        for _ in range(n):
            # k1
            vr1 = cv * v
            th1 = th
            k1x = vr1 * cos(th1); k1y = vr1 * sin(th1); k1t = cw * w
            # k2 (midpoint)
            v2 = v + 0.5 * hs * vdot; w2 = w + 0.5 * hs * wdot
            th2 = th + 0.5 * hs * k1t
            vr2 = cv * v2
            k2x = vr2 * cos(th2); k2y = vr2 * sin(th2); k2t = cw * w2
            # k3
            th3 = th + 0.5 * hs * k2t
            k3x = vr2 * cos(th3); k3y = vr2 * sin(th3); k3t = cw * w2
            # k4
            v4 = v + hs * vdot; w4 = w + hs * wdot
            th4 = th + hs * k3t
            vr4 = cv * v4
            k4x = vr4 * cos(th4); k4y = vr4 * sin(th4); k4t = cw * w4
            x += hs / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y += hs / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            th += hs / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
            v = v4
            w = w4
        self.x, self.y, self.th, self.v, self.w = x, y, th, v, w
        self.t += h

    def _accel(self, v: float, w: float, tl: float, tr: float, m: float, I: float
               ) -> tuple[float, float]:
        """(v', omega') with the motor torques ``tl``, ``tr`` less each wheel's friction."""
        r, R, b, tc, ws2 = self.r, self.R, self.b, self.tc, self.ws2
        # Kinematics.wheels inlined: this runs four times per RK4 step
        wl = (v + R * w) / r
        wr = (v - R * w) / r
        fl = b * wl + tc * (wl / math.sqrt(wl * wl + ws2))
        fr = b * wr + tc * (wr / math.sqrt(wr * wr + ws2))
        nl = tl - fl
        nr = tr - fr
        return (nl + nr) / (r * m), R * (nl - nr) / (r * I)

    def _step_friction(self, ul: float, ur: float, h: float) -> None:
        """RK4 on [x, y, theta, v, omega, tau_m_left, tau_m_right] (friction, motor lag).
        ``fmus/wmr_plant/wmr_plant.c`` (wmr_step_friction) repeats it operation by operation."""
        n = substeps(h, self.max_step)
        hs = h / n
        m = self.m0 + self.dm
        I = self.i0 + self.di
        cv = 1.0 - self.kv
        cw = 1.0 - self.kw
        tm = self.tm
        lag = tm > 0.0
        acc = self._accel
        x, y, th, v, w = self.x, self.y, self.th, self.v, self.w
        ql, qr = (self.tau_ml, self.tau_mr) if lag else (ul, ur)
        cos, sin = math.cos, math.sin
        # stages k2, k3, k4: (how far along the step, the weight in the sum); 1.0 * k == k
        stages = ((0.5 * hs, 2.0), (0.5 * hs, 2.0), (hs, 1.0))
        dl = dr = 0.0
        for _ in range(n):
            # k1
            av, aw = acc(v, w, ql, qr, m, I)
            if lag:
                dl = (ul - ql) / tm; dr = (ur - qr) / tm
            kt = cw * w
            sx = cv * v * cos(th); sy = cv * v * sin(th); st = kt
            sv, sw, sl, sr = av, aw, dl, dr
            for c, g in stages:
                vs = v + c * av; ws = w + c * aw; ths = th + c * kt
                if lag:
                    qls = ql + c * dl; qrs = qr + c * dr
                else:
                    qls, qrs = ql, qr
                av, aw = acc(vs, ws, qls, qrs, m, I)
                if lag:
                    dl = (ul - qls) / tm; dr = (ur - qrs) / tm
                kt = cw * ws
                sx += g * (cv * vs * cos(ths)); sy += g * (cv * vs * sin(ths)); st += g * kt
                sv += g * av; sw += g * aw; sl += g * dl; sr += g * dr
            x += hs / 6.0 * sx
            y += hs / 6.0 * sy
            th += hs / 6.0 * st
            v += hs / 6.0 * sv
            w += hs / 6.0 * sw
            if lag:
                ql += hs / 6.0 * sl
                qr += hs / 6.0 * sr
        self.x, self.y, self.th, self.v, self.w = x, y, th, v, w
        self.tau_ml, self.tau_mr = ql, qr
        self.t += h

    def measurement(self) -> Measurement:
        v, w = self.v, self.w
        return Measurement(self.t, self.x, self.y, self.th, v, w, *self.kin.wheels(v, w))


class ReferencePlantLink(Link):
    """The reference plant as a lockstep link."""

    name = "reference"
    time_mode = "lockstep"
    plant_channels = frozenset(PLANT_CHANNELS)
    rigid_body = True  # eq. 9-10 with the robot file's parameters

    def robot_fields(self) -> frozenset[str]:
        return frozenset(RobotParams.__slots__)

    def describe(self) -> dict:
        return {"link": self.name, "model": "pure-Python rigid-body plant (eq. 2, 9-11), RK4"}

    def __init__(self, robot: RobotParams, initial: InitialState, rk4_step_s: float = 1e-3,
                 dt_s: float | None = None, mode: str = "lockstep"):
        # dt_s, mode: the runner's common options (wmr_hil.seam.link.COMMON_OPTIONS); a
        # lockstep plant steps by exchange's dt and is paced by whatever clock runs it
        self.plant = ReferencePlant(robot, initial, rk4_step_s)
        self._attr = {"delta_mass_kg": "dm", "delta_inertia_kgm2": "di",
                      "v_loss_frac": "kv", "omega_loss_frac": "kw"}

    def start(self) -> Measurement:
        return self.plant.measurement()

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        p = self.plant
        p.step(tau_left_nm, tau_right_nm, dt_s)
        v, w = p.v, p.w
        return Measurement(p.t, p.x, p.y, p.th, v, w, *p.kin.wheels(v, w))

    def set_plant_input(self, channel: str, value: float) -> None:
        attr = self._attr.get(channel)
        if attr is None:
            super().set_plant_input(channel, value)
        setattr(self.plant, attr, float(value))
