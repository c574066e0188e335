"""The controller-side state estimator: an EKF fusing wheel odometry (and a gyro) at the
control rate with a delayed pose at its own rate. Pure like the controllers: readings in,
estimate out; no clock, no I/O.

State ``[x, y, theta, dv, dw, b, a]``: the pose, the velocity losses of eq. (11)
(``dv = v_wheels - v_real``, ``dw = omega_wheels - omega_real``: the *augmented* fault
states; ``fault_states = False`` pins them at 0), the gyro bias (a slow random walk; 0 and
unused without a gyro) and the rate ``a`` of dv. The fault model: dw a random walk (the
gyro sees it at its own rate), dv an integrated random walk (``a`` a random walk, dv its
integral plus a random walk of its own: ``q_dv_rate`` = 0 makes dv a plain random walk),
because only the pose, at a few tens of Hz, sees dv, and a model that can extrapolate a
changing loss between pose samples keeps the prediction right. Per control tick (encoder
speeds ``v_e``, ``w_e`` averaged over the tick), with the midpoint heading:

    theta+ = theta + (w_e - dw) dt
    x+     = x + (v_e - dv - a dt/2) cos(theta + (w_e - dw) dt / 2) dt,   y+ with sin
    dv+    = dv + a dt

Measurements: the gyro (mean yaw rate over its interval, ``z = mean(w_e) - dw + b``) and
the pose (``z = [x, y, theta]``, heading innovation wrapped). Process noise enters as
``Q dt`` (robot_localization's discretisation), Q = diag(q_xy, q_xy, q_theta, q_dv, q_dw,
q_bias, q_dv_rate). Measurement noise comes from the sensor model (pose sigmas; gyro sigma plus the
encoders' quantisation over the gyro interval).

Cost: per tick only the state and the transition's non-trivial entries are propagated
(hand-expanded); the covariance only when a measurement is fused.

Latency: buffering and replay, as robot_localization does it. Every tick's inputs and the
filter's state after the tick are kept for ``history_s``; a pose stamped ``s`` (the time
it was taken) that arrives later rewinds the filter to its state at ``s``, is fused there,
and the ticks since are re-run with their own inputs and gyro samples. The estimate is
therefore exactly the one an undelayed pose would have given, once the pose is in
(tests/test_estimator.py checks it to rounding).
"""

from __future__ import annotations

import collections
import math
from typing import Any

from wmr_hil.sensing.spec import EstimatorSpec  # noqa: F401 (the estimator's settings)

from wmr_hil.sensing.ekf import IA, IB, IT, IV, IW, IX, IY, N, _R, CovarianceAlgebra  # noqa: F401
from wmr_hil.sensing.adaptive import AdaptiveNoise
from wmr_hil.sensing.replay import PoseReplay

_TWO_PI = 2.0 * math.pi
_PI = math.pi
_INF = math.inf


class PoseEstimator(PoseReplay, AdaptiveNoise, CovarianceAlgebra):
    """EKF with buffered replay. ``step(reading, t, dt)`` once per control tick."""

    def __init__(self, spec: EstimatorSpec, sensors: Any, robot: Any, dt_s: float,
                 initial: Any, known_bias: float | None = None):
        self.spec = spec
        self.r, self.R = robot.wheel_radius_m, robot.half_track_m
        self.dt = dt_s
        self.fault_states = spec.fault_states
        ideal = sensors is None or sensors.ideal
        pose = None if ideal else sensors.pose
        gyro = None if ideal else sensors.gyro
        enc = None if ideal else sensors.encoders
        #: encoder speeds are count differences over the tick (else instantaneous)
        self.enc_avg = bool(enc is not None and enc.counts_per_rev)
        if ideal:
            sxy, sth = spec.ideal_sigma_xy_m, spec.ideal_sigma_theta_rad
        elif pose is not None:
            sxy = max(pose.sigma_xy_m, spec.ideal_sigma_xy_m)
            sth = max(pose.sigma_theta_rad, spec.ideal_sigma_theta_rad)
        else:
            sxy, sth = spec.ideal_sigma_xy_m, spec.ideal_sigma_theta_rad
        self.r_xy, self.r_th = sxy * sxy, sth * sth
        self.has_pose = ideal or pose is not None
        self.has_gyro = gyro is not None
        self.gyro_var = gyro.sigma_radps ** 2 if gyro is not None else 0.0
        # encoder quantisation in the gyro comparison: a wheel-speed mean over T from
        # counts is off by the difference of two uniform errors, var q^2/6 (q = 2 pi/N)
        # per wheel; omega = r (wl - wr) / (2 R)
        self._enc_q2 = 0.0
        if enc is not None and enc.counts_per_rev:
            q = _TWO_PI / enc.counts_per_rev
            per_wheel = q * q / 6.0 + 2.0 * (enc.noise_counts * q) ** 2
            self._enc_q2 = 2.0 * per_wheel * (self.r / (2.0 * self.R)) ** 2
        fs = 1.0 if self.fault_states else 0.0
        gs = 1.0 if self.has_gyro and known_bias is None else 0.0
        walk = gyro.bias_walk_radps_per_sqrt_s if gyro is not None else 0.0
        # a drifting gyro (the datasheet's bias instability) adds its walk to the bias's
        q_bias = spec.q_bias_rad2ps3 + walk * walk if walk > 0.0 else spec.q_bias_rad2ps3
        self.adaptive, self.lam_pose, self.lam_gyro = spec.adaptive_noise, 1.0, 1.0  # adaptive.py
        w = spec.adapt_window_s
        self._g_pose = 1.0 / max(1.0, (pose.rate_hz if pose is not None else 1.0 / dt_s) * w)
        self._g_gyro = 1.0 / max(1.0, (gyro.rate_hz if gyro is not None else 1.0) * w)
        self._q_nominal = (spec.q_xy_m2ps, spec.q_xy_m2ps, spec.q_theta_rad2ps,
                           fs * spec.q_dv_m2ps3, fs * spec.q_dw_rad2ps3,
                           gs * q_bias, fs * spec.q_dv_rate_m2ps5)
        qxy, qth = ((spec.q_xy_m2ps, spec.q_theta_rad2ps) if self.fault_states
                    else (spec.q_xy_fault_m2ps, spec.q_theta_fault_rad2ps))
        self._q_fault = (qxy, qxy, qth,
                         fs * spec.q_dv_fault_m2ps3, fs * spec.q_dw_fault_rad2ps3,
                         gs * q_bias, fs * spec.q_dv_rate_fault_m2ps5)
        self.q = self._q_nominal
        #: a fault has been declared (agile fault states)
        self.fault_mode = False
        # state and covariance (row-major N x N)
        self.x, self.y, self.th = initial.x_m, initial.y_m, initial.theta_rad
        self.dv = self.dw = self.a = 0.0
        self.b = known_bias if known_bias is not None and self.has_gyro else 0.0
        P = [0.0] * (N * N)
        P[IX * N + IX] = P[IY * N + IY] = self.r_xy
        P[IT * N + IT] = self.r_th
        P[IV * N + IV] = fs * spec.dv_sigma0_mps ** 2
        P[IW * N + IW] = fs * spec.dw_sigma0_radps ** 2
        P[IB * N + IB] = gs * spec.bias_sigma0_radps ** 2
        self.P = P
        self._Pt = tuple(P)
        # accumulated transition since the last covariance propagation: its non-trivial
        # entries (x and y rows: theta, dv, dw, a; theta row: dw; dv row: a = T)
        self._phi = [0.0] * 8
        self._atw = 0.0
        self._T = 0.0
        # gyro interval: encoder yaw rate integral since the last gyro sample
        self._wint = 0.0
        self._g_t0 = 0.0
        self._last_gyro_t = -_INF
        self._last_pose_t = -_INF
        self._last_t = -_INF
        self._tprop = -_INF
        self._prev_v = self._prev_w = 0.0
        self._v_last = self._w_last = 0.0
        self._rejects = 0
        n_hist = max(4, int(math.ceil(spec.history_s / dt_s)) + 2)
        self._hist: collections.deque = collections.deque(maxlen=n_hist)
        # diagnostics, read by the detector and the tests
        self.replaying = False
        self.gyro_nis: float | None = None     # last live gyro update
        self.gyro_S: float | None = None       # its innovation variance (nominal mode)
        self.pose_nis: float | None = None     # last pose fused (or rejected) this tick
        self.pose_rejected = False
        self.n_pose = self.n_gyro = self.n_rejected = self.n_too_old = 0

    # -- the tick -----------------------------------------------------------------------

    def step(self, m: Any, t: float, dt: float, pin: tuple[float, float] | None = None
             ) -> tuple[float, float, float]:
        """Fuse this tick's reading (a :class:`~wmr_hil.sensing.sensors.Sensed`, or a plain
        measurement taken as the ideal true state) -> estimated pose at ``t``.
        ``pin``: the true (dv, dw) over the tick just ended (the oracle's estimator)."""
        self.pose_nis = None
        self.pose_rejected = False
        self.gyro_nis = None
        t_m = m.t_s
        if self._last_t == -_INF:  # first reading: nothing to propagate over
            v_e = w_e = h = 0.0
            self._g_t0 = t_m
            self._last_t = t_m
            self._prev_v, self._prev_w = m.v_mps, m.omega_radps
        elif t_m > self._last_t:
            h = t_m - self._tprop
            if self.enc_avg:
                v_e, w_e = m.v_mps, m.omega_radps
            else:  # instantaneous speeds: trapezoid over the tick
                v_e = 0.5 * (self._prev_v + m.v_mps)
                w_e = 0.5 * (self._prev_w + m.omega_radps)
            self._prev_v, self._prev_w = m.v_mps, m.omega_radps
            self._last_t = t_m
        else:  # no new reading (a lost or held sample): dead-reckon on the last speeds
            t_m = t
            h = t - self._tprop
            v_e, w_e = self._v_last, self._w_last
        if h < 0.0:
            h = 0.0
        else:
            self._tprop = t_m
        self._v_last, self._w_last = v_e, w_e
        gz = None
        if len(m) > 8:
            gt = m.gyro_t_s
            if gt > self._last_gyro_t:
                self._last_gyro_t = gt
                gz = m.gyro_radps
            pt = m.pose_t_s
        else:
            pt = t_m
        self._tick(t_m, v_e, w_e, h, gz, live=True, pin=pin)
        if self.has_pose and pt > self._last_pose_t:
            self._last_pose_t = pt
            self.n_pose += 1
            self._pose_arrived(pt, m.x_m, m.y_m, m.theta_rad)
        return self.x, self.y, self.th

    def _tick(self, t: float, v_e: float, w_e: float, h: float, gz: float | None,
              live: bool, poses: tuple = (), pin: tuple[float, float] | None = None) -> None:
        """Propagate over ``h`` with the tick's encoder speeds, fuse its gyro sample and
        record the tick (the state before any pose of this tick is fused)."""
        if pin is not None:
            self.dv, self.dw = pin
        if h > 0.0:
            a = self.a
            vr = v_e - self.dv - 0.5 * a * h
            wr = w_e - self.dw
            dth = wr * h
            thm = self.th + 0.5 * dth
            c = math.cos(thm)
            s = math.sin(thm)
            ch = c * h
            sh = s * h
            dx = vr * ch
            dy = vr * sh
            # Phi <- F_k Phi (first order in h); phi = [xt, xv, xw, xa, yt, yv, yw, ya]
            ph = self._phi
            atw, T0 = self._atw, self._T
            hdy, hdx = 0.5 * h * dy, 0.5 * h * dx
            ph[0] -= dy
            ph[1] -= ch
            ph[2] += hdy - dy * atw
            ph[3] -= ch * (T0 + 0.5 * h)
            ph[4] += dx
            ph[5] -= sh
            ph[6] += dx * atw - hdx
            ph[7] -= sh * (T0 + 0.5 * h)
            self._atw = atw - h
            self._T = T0 + h
            self.x += dx
            self.y += dy
            self.th += dth
            self.dv += a * h
            self._wint += w_e * h
        if gz is not None:
            self._gyro_update(t, gz, live)
        self._hist.append((t, v_e, w_e, h, gz, poses, pin, self.x, self.y, self.th, self.dv,
                           self.dw, self.b, self.a, tuple(self._phi), self._atw, self._T,
                           self._Pt, self._wint, self._g_t0))

    # -- measurements ---------------------------------------------------------------------

    def _gyro_update(self, t: float, z: float, live: bool) -> None:
        span = t - self._g_t0
        w_mean = self._wint / span if span > 0 else 0.0
        self._wint = 0.0
        self._g_t0 = t
        if span <= 0.0:
            return
        self._flush()
        P = self.P
        ph = [P[N * i + IB] - P[N * i + IW] for i in _R]
        # lam_gyro is 1.0 unless adaptive_noise (x * 1.0 == x: the matched case unchanged)
        S = ph[5] - ph[4] + self.lam_gyro * self.gyro_var + self._enc_q2 / (span * span)
        nu = z - (w_mean - self.dw + self.b)
        if self.adaptive and live and not self.fault_mode:
            self._adapt_gyro(nu * nu, S)
        self._correct(ph, S, nu)
        self._Pt = tuple(self.P)
        if live:
            self.n_gyro += 1
            self.gyro_nis = nu * nu / S
            if not self.fault_mode:
                self.gyro_S = S

    def _fuse_pose(self, zx: float, zy: float, zt: float) -> float | None:
        """Pose update at the current (rewound) time; returns the NIS, or None if the
        sample was set aside as an outlier."""
        self._flush()
        P = self.P
        # S = P[0:3, 0:3] + R, inverted by hand (symmetric 3x3)
        r_xy, r_th = self.r_xy * self.lam_pose, self.r_th * self.lam_pose  # lam: 1.0 unless adaptive
        a = P[0] + r_xy
        b = P[1]
        c = P[2]
        d = P[N + 1] + r_xy
        e = P[N + 2]
        f = P[2 * N + 2] + r_th
        A = d * f - e * e
        B = c * e - b * f
        C = b * e - c * d
        det = a * A + b * B + c * C
        D = (a * f - c * c)
        E = (b * c - a * e)
        F = (a * d - b * b)
        inv = 1.0 / det
        s00, s01, s02, s11, s12, s22 = A * inv, B * inv, C * inv, D * inv, E * inv, F * inv
        nx = zx - self.x
        ny = zy - self.y
        nt = (zt - self.th + _PI) % _TWO_PI - _PI
        # S^-1 nu
        wx = s00 * nx + s01 * ny + s02 * nt
        wy = s01 * nx + s11 * ny + s12 * nt
        wt = s02 * nx + s12 * ny + s22 * nt
        nis = nx * wx + ny * wy + nt * wt
        if self.adaptive and not (self.replaying or self.fault_mode or nis > self.spec.gate_chi2):
            self._adapt_pose((nx, ny, nt), (P[0], P[N + 1], P[2 * N + 2]))
        if nis > self.spec.gate_chi2 and self._rejects < self.spec.gate_max_rejects:
            self._rejects += 1
            self.n_rejected += 1
            self.pose_rejected = True
            return None
        self._rejects = 0
        # K = P[:, 0:3] S^-1; state += K nu; P -= K P[0:3, :]
        K = []
        for i in _R:
            p0, p1, p2 = P[N * i], P[N * i + 1], P[N * i + 2]
            K.append((p0 * s00 + p1 * s01 + p2 * s02, p0 * s01 + p1 * s11 + p2 * s12,
                      p0 * s02 + p1 * s12 + p2 * s22))
        self.x += K[0][0] * nx + K[0][1] * ny + K[0][2] * nt
        self.y += K[1][0] * nx + K[1][1] * ny + K[1][2] * nt
        self.th += K[2][0] * nx + K[2][1] * ny + K[2][2] * nt
        self.dv += K[3][0] * nx + K[3][1] * ny + K[3][2] * nt
        self.dw += K[4][0] * nx + K[4][1] * ny + K[4][2] * nt
        self.b += K[5][0] * nx + K[5][1] * ny + K[5][2] * nt
        self.a += K[6][0] * nx + K[6][1] * ny + K[6][2] * nt
        r0, r1, r2 = P[0:N], P[N:2 * N], P[2 * N:3 * N]
        out: list[float] = []
        for i in _R:
            k0, k1, k2 = K[i]
            out += [p - (k0 * a + k1 * b + k2 * c)
                    for p, a, b, c in zip(P[N * i:N * i + N], r0, r1, r2)]
        self.P = out
        self._Pt = tuple(out)
        return nis

    def _restore(self, e: tuple) -> None:
        (self.x, self.y, self.th, self.dv, self.dw, self.b, self.a, phi, self._atw, self._T,
         Pt, self._wint, self._g_t0) = e[7:]
        self._phi = list(phi)
        self._Pt = Pt
        self.P = list(Pt)

    # -- modes --------------------------------------------------------------------------

    def declare_fault(self) -> None:
        """A fault is declared: agile fault model, fault-state sigmas raised (without
        fault states: the pose's process noise raised, for good: nothing tells when the
        fault is over)."""
        if self.fault_mode:
            return
        self.fault_mode = True
        self.q = self._q_fault
        if not self.fault_states:
            return
        sp = self.spec
        self._flush()
        P = self.P
        for i, sig in ((IV, sp.dv_sigma_fault_mps), (IW, sp.dw_sigma_fault_radps),
                       (IA, sp.dv_rate_sigma_fault_mps2)):
            k = i * N + i
            if P[k] < sig * sig:
                P[k] = sig * sig
        self._Pt = tuple(P)

    def clear_fault(self) -> None:
        """Back to nominal: the fault states to 0 with their prior sigmas."""
        if not self.fault_mode or not self.fault_states:
            return
        self.fault_mode = False
        self.q = self._q_nominal
        self._flush()
        sp = self.spec
        self.dv = self.dw = self.a = 0.0
        P = self.P
        for i in (IV, IW, IA):
            for j in _R:
                P[i * N + j] = P[j * N + i] = 0.0
        P[IV * N + IV] = sp.dv_sigma0_mps ** 2
        P[IW * N + IW] = sp.dw_sigma0_radps ** 2
        self._Pt = tuple(P)

    # -- read-outs ------------------------------------------------------------------------

    def state(self) -> tuple[float, ...]:
        return (self.x, self.y, self.th, self.dv, self.dw, self.b, self.a)
