"""The nonlinear fault observer (eq. 19-24, with the corrected p = k_FO [x_e, theta_e]).

Tracking error in the robot frame (eq. 19) and its dynamics (eq. 20-23, with eq. 11's
v_real = v - Delta_v, omega_real = omega - Delta_omega):

    q_e' = f(q_e) + g(q_e) (u + F_a),  g = [[1, -y_e], [0, x_e], [0, 1]],
    f = [y_e w_r, v_r sin th_e - x_e w_r, 0],  u = [v_r cos th_e - v, w_r - w],
    F_a = [Delta_v, Delta_omega].

Observer (eq. 24): z' = -L (g z + g p + f + g u), F_hat = z + p, with
L = k_FO [[1, 0, 0], [0, 0, 1]] and p = k_FO [x_e, th_e] so that dp/dq_e = L. Then
F_hat' = -L g (F_hat - F_a), L g = k_FO [[1, -y_e], [0, 1]]: both eigenvalues k_FO.

Discretised in the equivalent form F_hat(k) = F_hat(k-1) + L (q_e(k) - q_e(k-1))
- h L (g F_hat + f + g u), with k_FO h replaced by 1 - exp(-k_FO h) (the same to first
order, exact for a constant fault, stable for any step h), the fault-free rate f + g u
taken by the trapezoid rule over the step; the heading increment is wrapped, so a
wrapped heading is harmless.
"""

from __future__ import annotations

import math

from wmr_hil.control.trajectories import RefSample

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_cos, _sin, _exp = math.cos, math.sin, math.exp


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + _PI) % _TWO_PI - _PI


class FaultObserver:
    __slots__ = ("k", "dv", "dw", "xe", "ye", "te", "rate_x", "rate_t", "started",
                 "_gain_dt", "_gain")

    def __init__(self, k_fo: float):
        self.k = k_fo
        self.dv = self.dw = 0.0
        self.xe = self.ye = self.te = 0.0
        self.rate_x = self.rate_t = 0.0
        self.started = False
        self._gain_dt = -1.0
        self._gain = 0.0

    def update(self, x: float, y: float, th: float, ref: RefSample,
               v: float, w: float, dt: float, c: float | None = None,
               s: float | None = None) -> tuple[float, float]:
        """Measured pose and wheel-side [v, omega] ``dt`` after the previous update ->
        (Delta_v_hat, Delta_omega_hat). ``c, s``: cos and sin of ``th`` if known."""
        if c is None:
            c, s = _cos(th), _sin(th)
        rx, ry, rth, _, _, _, _, vr, wr, _ = ref
        dx = rx - x
        dy = ry - y
        xe = c * dx + s * dy                     # eq. (19)
        ye = -s * dx + c * dy
        te = (rth - th + _PI) % _TWO_PI - _PI    # wrap_pi, inlined
        # fault-free rates of x_e and th_e (first and third rows of f + g u)
        rate_x = vr * _cos(te) - v + ye * w
        rate_t = wr - w
        if self.started:
            if dt != self._gain_dt:
                # exact for a constant fault over the step (k dt to first order), and
                # stable for any step, e.g. after samples were lost
                self._gain_dt = dt
                self._gain = 1.0 - _exp(-self.k * dt)
            g = self._gain
            dv = self.dv
            dw = self.dw
            # the fault each row saw over the step, minus the current estimate
            res_x = (xe - self.xe) / dt - 0.5 * (rate_x + self.rate_x) - (dv - self.ye * dw)
            res_t = (te - self.te + _PI) % _TWO_PI - _PI
            res_t = res_t / dt - 0.5 * (rate_t + self.rate_t) - dw
            self.dv = dv = dv + g * res_x
            self.dw = dw = dw + g * res_t
        else:
            self.started = True
            dv = self.dv
            dw = self.dw
        self.xe, self.ye = xe, ye
        self.te = te
        self.rate_x, self.rate_t = rate_x, rate_t
        return dv, dw
