"""Inner loop: baseline PID and the i-PID of model-free control (eq. 16-18).

Both act on the two channels y = [v, omega] (wheel-side velocities) and produce a
desired acceleration per channel, which the nominal input matrix of eq. (17) turns into
wheel torques, ``tau = A^-1 a`` with A = [[1/(r m), 1/(r m)], [R/(r I), -R/(r I)]]:

    PID  : a = Kp e + Ki int(e) + Kd e'
    i-PID: a = y_d' - F_hat + Kp e + Ki int(e) + Kd e'                 (eq. 18)

so the only difference between them is the model-free part (y_d' - F_hat). Torques are
clipped per wheel to +-tau_max; the integrator of a channel is frozen while that channel
is saturated in the direction its error pushes (conditional-integration anti-windup).
"""

from __future__ import annotations


class InputMatrix:
    """The nominal A of eq. (17): mass, inertia, wheel radius, half track and the per-wheel
    torque limit (the inner loop applies A^-1 and the saturation, :meth:`InnerLoop.update`).
    The oracle sets ``m`` and ``I`` to the true values as they change."""

    __slots__ = ("r", "R", "_m", "_I", "tau_max", "k_v", "k_w", "rm", "rI")

    def __init__(self, mass_kg: float, inertia_kgm2: float, wheel_radius_m: float,
                 half_track_m: float, tau_max_nm: float):
        self.r, self.R = wheel_radius_m, half_track_m
        self._m, self._I = mass_kg, inertia_kgm2
        self.tau_max = tau_max_nm
        self._derive()

    def _derive(self) -> None:
        # the products A^-1 and A need, formed once (in the order the formulas multiply,
        # so every torque is the same float): 0.5 r m, 0.5 r I, r m, r I
        r = self.r
        self.k_v = 0.5 * r * self._m
        self.k_w = 0.5 * r * self._I
        self.rm = r * self._m
        self.rI = r * self._I

    @property
    def m(self) -> float:
        return self._m

    @m.setter
    def m(self, mass_kg: float) -> None:
        self._m = mass_kg
        self._derive()

    @property
    def I(self) -> float:  # noqa: E743 (the paper's name)
        return self._I

    @I.setter
    def I(self, inertia_kgm2: float) -> None:  # noqa: E743
        self._I = inertia_kgm2
        self._derive()


class AlgebraicFEstimator:
    """Fliess-Join algebraic estimator of the ultra-local model's F (eq. 16-17).

    For y' = F + w on a window of length L = N h (tau from the window's start),

        F_hat = -(6 / L^3) int_0^L [(L - 2 tau) y(tau) + tau (L - tau) w(tau)] dtau,

    exact for constant F. Here w = A u is the nominal acceleration of the applied
    (clipped) torques, held over each sample interval (zero-order hold), and y is linear
    between samples; both integrals are evaluated exactly for that, so the estimate is
    exact to rounding for constant F. Sliding moments keep it O(1) per tick.

    Two channels are estimated at once (v and omega): ``push_y(v, omega)`` returns both
    estimates, ``push_w(a_v, a_omega)`` adds the applied accelerations.
    """

    __slots__ = ("N", "h", "ys", "ws", "n_y", "n_w", "head_y", "head_w",
                 "P0", "P1", "Q0", "Q1", "Q2", "ticks", "_cy", "_cw", "_scale",
                 "_resync")

    def __init__(self, window_samples: int, dt_s: float):
        if window_samples < 2:
            raise ValueError(f"estimator window: must be >= 2 samples, got {window_samples}")
        N = self.N = int(window_samples)
        self.h = dt_s
        self.ys = [[0.0] * (N + 1) for _ in range(2)]
        self.ws = [[0.0] * N for _ in range(2)]
        self.n_y = self.n_w = 0
        self.head_y = self.head_w = 0  # index of the oldest sample in each ring
        self.P0 = [0.0, 0.0]
        self.P1 = [0.0, 0.0]
        self.Q0 = [0.0, 0.0]
        self.Q1 = [0.0, 0.0]
        self.Q2 = [0.0, 0.0]
        self.ticks = 0
        self._cy = 0.5 * N + 1.0 / 3.0
        self._cw = 0.5 * N - 1.0 / 3.0
        self._scale = -6.0 / N ** 3
        self._resync = 64 * N  # recompute the moments from scratch this often (drift)

    def push_y(self, y0: float, y1: float) -> tuple[float, float]:
        """The outputs (v, omega) of this tick -> both channels' F_hat over the window
        ending with them (0, 0 until the window is full)."""
        N = self.N
        P0 = self.P0
        P1 = self.P1
        ya, yb = self.ys
        if self.n_y <= N:  # filling
            j = self.n_y
            ya[j] = y0
            P0[0] += y0
            P1[0] += j * y0
            yb[j] = y1
            P0[1] += y1
            P1[1] += j * y1
            self.n_y = j + 1
        else:
            head = self.head_y
            p0 = P0[0] - ya[head]
            P1[0] = P1[0] - p0 + N * y0
            P0[0] = p0 + y0
            ya[head] = y0
            p0 = P0[1] - yb[head]
            P1[1] = P1[1] - p0 + N * y1
            P0[1] = p0 + y1
            yb[head] = y1
            self.head_y = head + 1 if head < N else 0
        if not (self.n_y > N and self.n_w >= N):
            return 0.0, 0.0
        hy = self.head_y
        cy = self._cy
        cw = self._cw
        Q0 = self.Q0
        Q1 = self.Q1
        Q2 = self.Q2
        inv_h = 1.0 / self.h
        sc = self._scale
        n1 = N - 1
        return (sc * ((N * P0[0] - 2.0 * P1[0] + cy * (ya[hy - 1] - ya[hy])) * inv_h
                      - Q2[0] + n1 * Q1[0] + cw * Q0[0]),
                sc * ((N * P0[1] - 2.0 * P1[1] + cy * (yb[hy - 1] - yb[hy])) * inv_h
                      - Q2[1] + n1 * Q1[1] + cw * Q0[1]))

    def push_w(self, w0: float, w1: float) -> None:
        """The nominal accelerations (a_v, a_omega) the applied torques give, this tick."""
        N = self.N
        Q0 = self.Q0
        Q1 = self.Q1
        Q2 = self.Q2
        wa, wb = self.ws
        if self.n_w < N:  # filling
            i = self.n_w
            wa[i] = w0
            Q0[0] += w0
            Q1[0] += i * w0
            Q2[0] += i * i * w0
            wb[i] = w1
            Q0[1] += w1
            Q1[1] += i * w1
            Q2[1] += i * i * w1
            self.n_w = i + 1
            return
        head = self.head_w
        n1 = N - 1
        q0 = Q0[0] - wa[head]
        q1 = Q1[0]
        Q2[0] = Q2[0] - 2.0 * q1 + q0 + n1 * n1 * w0
        Q1[0] = q1 - q0 + n1 * w0
        Q0[0] = q0 + w0
        wa[head] = w0
        q0 = Q0[1] - wb[head]
        q1 = Q1[1]
        Q2[1] = Q2[1] - 2.0 * q1 + q0 + n1 * n1 * w1
        Q1[1] = q1 - q0 + n1 * w1
        Q0[1] = q0 + w1
        wb[head] = w1
        self.head_w = head + 1 if head < n1 else 0
        self.ticks += 1
        if self.ticks % self._resync == 0:
            self._recompute()

    def _recompute(self) -> None:
        N = self.N
        for c in range(2):
            ys, ws = self.ys[c], self.ws[c]
            p0 = p1 = 0.0
            for j in range(N + 1):
                y = ys[(self.head_y + j) % (N + 1)]
                p0 += y
                p1 += j * y
            q0 = q1 = q2 = 0.0
            for i in range(N):
                w = ws[(self.head_w + i) % N]
                q0 += w
                q1 += i * w
                q2 += i * i * w
            self.P0[c], self.P1[c] = p0, p1
            self.Q0[c], self.Q1[c], self.Q2[c] = q0, q1, q2

    @property
    def ready(self) -> bool:
        return self.n_y > self.N and self.n_w >= self.N


class InnerLoop:
    """PID (``model_free=False``) or i-PID (``model_free=True``) on [v, omega]."""

    __slots__ = ("A", "kp_v", "ki_v", "kd_v", "kp_w", "ki_w", "kd_w", "model_free",
                 "est", "int_v", "int_w", "e_v_prev", "e_w_prev", "first",
                 "F_v", "F_w", "a_v", "a_w")

    def __init__(self, A: InputMatrix, gains: dict[str, float], model_free: bool,
                 estimator: AlgebraicFEstimator | None = None):
        self.A = A
        self.kp_v, self.ki_v, self.kd_v = gains["kp_v"], gains["ki_v"], gains["kd_v"]
        self.kp_w, self.ki_w, self.kd_w = gains["kp_omega"], gains["ki_omega"], gains["kd_omega"]
        self.model_free = model_free
        if model_free and estimator is None:
            raise ValueError("i-PID needs an F estimator")
        self.est = estimator
        self.int_v = self.int_w = 0.0
        self.e_v_prev = self.e_w_prev = 0.0
        self.first = True
        self.F_v = self.F_w = 0.0
        self.a_v = self.a_w = 0.0

    def update(self, v_ref: float, w_ref: float, v_ref_d: float, w_ref_d: float,
               v: float, w: float, dt: float) -> tuple[float, float]:
        """One tick: references (and their derivatives), measured [v, omega], dt -> torques."""
        e_v = v_ref - v
        e_w = w_ref - w
        if self.first:
            de_v = de_w = 0.0
            self.first = False
        else:
            de_v = (e_v - self.e_v_prev) / dt
            de_w = (e_w - self.e_w_prev) / dt
        self.e_v_prev = e_v
        self.e_w_prev = e_w
        a_v = self.kp_v * e_v + self.ki_v * self.int_v + self.kd_v * de_v
        a_w = self.kp_w * e_w + self.ki_w * self.int_w + self.kd_w * de_w
        est = self.est
        mf = self.model_free
        if mf:
            F_v, F_w = est.push_y(v, w)
            self.F_v = F_v
            self.F_w = F_w
            a_v += v_ref_d - F_v
            a_w += w_ref_d - F_w
        # tau = A^-1 a, clipped per wheel to +-tau_max; the accelerations the clipped
        # torques give (A tau) drive the anti-windup and the F estimator
        A = self.A
        R = A.R
        tm = A.tau_max
        sv = A.k_v * a_v            # 0.5 r m a_v
        sw = A.k_w * a_w / R        # 0.5 r I a_w / R
        tl = sv + sw
        tr = sv - sw
        if tl > tm:
            tl = tm
        elif tl < -tm:
            tl = -tm
        if tr > tm:
            tr = tm
        elif tr < -tm:
            tr = -tm
        av_ach = (tl + tr) / A.rm
        aw_ach = R * (tl - tr) / A.rI
        self.a_v = a_v
        self.a_w = a_w
        # anti-windup: integrate unless saturated in the direction the error pushes
        ex_v = a_v - av_ach
        if not (ex_v * e_v > 0.0 and abs(ex_v) > 1e-12):
            self.int_v += e_v * dt
        ex_w = a_w - aw_ach
        if not (ex_w * e_w > 0.0 and abs(ex_w) > 1e-12):
            self.int_w += e_w * dt
        if mf:
            est.push_w(av_ach, aw_ach)
        return tl, tr

    def lyapunov(self) -> float:
        """L_V of eq. (25) with the i-PID's own error and integral: 1/2 (e'(1+kd)e + kI rho^2)."""
        ev, ew = self.e_v_prev, self.e_w_prev
        return 0.5 * ((1.0 + self.kd_v) * ev * ev + (1.0 + self.kd_w) * ew * ew
                      + self.ki_v * self.int_v ** 2 + self.ki_w * self.int_w ** 2)
