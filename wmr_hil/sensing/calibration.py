"""Online odometry calibration (issue 24, ``[estimator] calibrate = true``): the state
estimator of :mod:`wmr_hil.sensing.estimator` with the standard odometry-calibration
states added, so a wheel radius or track a few per cent off converges instead of looking
like a fault.

State ``[x, y, theta, dv, dw, b, a, dl, dr, g]``: the estimator's seven, then the wheel
radii as fractions of the robot file's (``r_left = r (1 + dl)``, ``r_right = r (1 + dr)``)
and the inverse track (``R_true = R / (1 + g)``). With the model rim speeds from the
encoders ``u_l = v_e + R w_e``, ``u_r = v_e - R w_e`` (paper's sign: left turns positive):

    v_c     = v_e + (dl u_l + dr u_r) / 2
    omega_c = (1 + g) (w_e + (dl u_l - dr u_r) / (2 R))

replace the encoders' ``v_e``, ``w_e`` in the estimator's process model and in the gyro
comparison (the gyro sees ``mean(omega_c) - dw + b``). The priors are the robot file's
tolerance (``calib_radius_sigma_frac``, ``calib_track_sigma_frac``, 3 % by default);
the states are constants unless ``q_calib_frac2ps``.

How calibration is told from a fault: by structure, through the covariance. A radius
error moves v and omega in proportion to the wheel speeds, which the calibration states
explain within their prior; the fault states' Wald statistic is then small (the marginal
covariance of dv, dw stays wide along the directions the calibration shares with them).
By time scale: the calibration states are constants, so once they have converged a fault
(an onset) shows in the innovations at once; and in fault mode they are frozen (Schmidt
"consider" states: their covariance is kept, their gain is 0), so a fault is not learnt
as calibration.

Observability: on a path of constant curvature (a circle) only two combinations are
observable, the scale of v and of omega; radii and track separate only where the
curvature varies (a sigma that stays at its prior marks the unobservable direction).
Numpy, 10 x 10, covariance propagated only when a measurement is fused; replay as there.
"""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np

from wmr_hil.sensing.adaptive import AdaptiveNoise
from wmr_hil.sensing.replay import PoseReplay

NC = 10
IX, IY, IT, IV, IW, IB, IA, IL, IR, IG = range(NC)
_TWO_PI = 2.0 * math.pi
_INF = math.inf
#: the calibration trace's sampling period [s]
TRACE_PERIOD_S = 1.0


class CalibratingEstimator(PoseReplay, AdaptiveNoise):
    """EKF with calibration states and buffered replay; the interface of
    :class:`~wmr_hil.sensing.estimator.PoseEstimator` (``step``, the diagnostics the
    detector reads, the fault modes)."""

    def __init__(self, spec: Any, sensors: Any, robot: Any, dt_s: float, initial: Any,
                 known_bias: float | None = None):
        if sensors is None or sensors.ideal:
            raise ValueError("estimator.calibrate: needs real sensors (a [sensors] preset "
                             "other than ideal), got ideal sensing")
        self.spec = spec
        self.r, self.R = robot.wheel_radius_m, robot.half_track_m
        self.dt = dt_s
        self.fault_states = spec.fault_states
        pose, gyro, enc = sensors.pose, sensors.gyro, sensors.encoders
        self.enc_avg = bool(enc is not None and enc.counts_per_rev)
        sxy = max(pose.sigma_xy_m, spec.ideal_sigma_xy_m) if pose else spec.ideal_sigma_xy_m
        sth = max(pose.sigma_theta_rad, spec.ideal_sigma_theta_rad) if pose else spec.ideal_sigma_theta_rad
        self.r_xy, self.r_th = sxy * sxy, sth * sth
        self.has_pose, self.has_gyro = pose is not None, gyro is not None
        self.gyro_var = gyro.sigma_radps ** 2 if gyro is not None else 0.0
        self._enc_q2 = 0.0
        if enc is not None and enc.counts_per_rev:
            q = _TWO_PI / enc.counts_per_rev
            per_wheel = q * q / 6.0 + 2.0 * (enc.noise_counts * q) ** 2
            self._enc_q2 = 2.0 * per_wheel * (self.r / (2.0 * self.R)) ** 2
        fs = 1.0 if self.fault_states else 0.0
        gs = 1.0 if self.has_gyro and known_bias is None else 0.0
        walk = gyro.bias_walk_radps_per_sqrt_s if gyro is not None else 0.0
        q_bias = spec.q_bias_rad2ps3 + walk * walk
        qc = spec.q_calib_frac2ps
        self._q_nominal = np.array([spec.q_xy_m2ps, spec.q_xy_m2ps, spec.q_theta_rad2ps,
                                    fs * spec.q_dv_m2ps3, fs * spec.q_dw_rad2ps3, gs * q_bias,
                                    fs * spec.q_dv_rate_m2ps5, qc, qc, qc])
        qxy, qth = ((spec.q_xy_m2ps, spec.q_theta_rad2ps) if self.fault_states
                    else (spec.q_xy_fault_m2ps, spec.q_theta_fault_rad2ps))
        self._q_fault = np.array([qxy, qxy, qth, fs * spec.q_dv_fault_m2ps3,
                                  fs * spec.q_dw_fault_rad2ps3, gs * q_bias,
                                  fs * spec.q_dv_rate_fault_m2ps5, 0.0, 0.0, 0.0])
        self.q = self._q_nominal
        self.fault_mode = False
        self.adaptive, self.lam_pose, self.lam_gyro = spec.adaptive_noise, 1.0, 1.0
        w = spec.adapt_window_s
        self._g_pose = 1.0 / max(1.0, (pose.rate_hz if pose is not None else 1.0 / dt_s) * w)
        self._g_gyro = 1.0 / max(1.0, (gyro.rate_hz if gyro is not None else 1.0) * w)
        s = np.zeros(NC)
        s[IX], s[IY], s[IT] = initial.x_m, initial.y_m, initial.theta_rad
        if known_bias is not None and self.has_gyro:
            s[IB] = known_bias
        self.s = s
        self.P = np.diag([self.r_xy, self.r_xy, self.r_th, fs * spec.dv_sigma0_mps ** 2,
                          fs * spec.dw_sigma0_radps ** 2, gs * spec.bias_sigma0_radps ** 2, 0.0,
                          spec.calib_radius_sigma_frac ** 2, spec.calib_radius_sigma_frac ** 2,
                          spec.calib_track_sigma_frac ** 2])
        self.P0_calib = (spec.calib_radius_sigma_frac, spec.calib_radius_sigma_frac,
                         spec.calib_track_sigma_frac)
        self._Phi = np.eye(NC)
        self._T = 0.0
        self._gint = [0.0, 0.0, 0.0]  # integrals of w_e, u_l, u_r since the last gyro sample
        self._g_t0 = 0.0
        self._last_gyro_t = self._last_pose_t = self._last_t = self._tprop = -_INF
        self._prev_v = self._prev_w = self._v_last = self._w_last = 0.0
        self._rejects = 0
        n_hist = max(4, int(math.ceil(spec.history_s / dt_s)) + 2)
        self._hist: collections.deque = collections.deque(maxlen=n_hist)
        self.replaying = False
        self.gyro_nis = self.gyro_S = self.pose_nis = None
        self.pose_rejected = False
        self.n_pose = self.n_gyro = self.n_rejected = self.n_too_old = 0
        self.trace: list[tuple[float, ...]] = []
        #: integrals of the model rim speeds u_l, u_r and the time (the mean operating point)
        self.u_sum = [0.0, 0.0, 0.0]
        self._next_trace = 0.0
        self._sync()

    def _sync(self) -> None:
        self.x, self.y, self.th, self.dv, self.dw, self.b, self.a = self.s[:7].tolist()

    # -- the tick (as PoseEstimator.step) -----------------------------------------------

    def step(self, m: Any, t: float, dt: float, pin: tuple[float, float] | None = None
             ) -> tuple[float, float, float]:
        self.pose_nis, self.pose_rejected, self.gyro_nis = None, False, None
        t_m = m.t_s
        if self._last_t == -_INF:
            v_e = w_e = h = 0.0
            self._g_t0 = self._last_t = t_m
            self._prev_v, self._prev_w = m.v_mps, m.omega_radps
        elif t_m > self._last_t:
            h = t_m - self._tprop
            if self.enc_avg:
                v_e, w_e = m.v_mps, m.omega_radps
            else:
                v_e = 0.5 * (self._prev_v + m.v_mps)
                w_e = 0.5 * (self._prev_w + m.omega_radps)
            self._prev_v, self._prev_w = m.v_mps, m.omega_radps
            self._last_t = t_m
        else:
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
            if m.gyro_t_s > self._last_gyro_t:
                self._last_gyro_t = m.gyro_t_s
                gz = m.gyro_radps
            pt = m.pose_t_s
        else:
            pt = t_m
        self._tick(t_m, v_e, w_e, h, gz, live=True, pin=pin)
        if self.has_pose and pt > self._last_pose_t:
            self._last_pose_t = pt
            self.n_pose += 1
            self._pose_arrived(pt, m.x_m, m.y_m, m.theta_rad)
        self._sync()
        if t >= self._next_trace:
            self._next_trace += TRACE_PERIOD_S
            self.trace.append(self._trace_row(t))
        return self.x, self.y, self.th

    def _tick(self, t: float, v_e: float, w_e: float, h: float, gz: float | None,
              live: bool, poses: tuple = (), pin: tuple[float, float] | None = None) -> None:
        s = self.s
        if pin is not None:
            s[IV], s[IW] = pin
        if h > 0.0:
            R = self.R
            x, y, th, dv, dw, _b, a, dl, dr, g = s.tolist()
            ul, ur = v_e + R * w_e, v_e - R * w_e
            k = 1.0 + g
            wc0 = w_e + (dl * ul - dr * ur) / (2.0 * R)
            vc = v_e + 0.5 * (dl * ul + dr * ur)
            vr = vc - dv - 0.5 * a * h
            wr = k * wc0 - dw
            thm = th + 0.5 * wr * h
            c, sn = math.cos(thm), math.sin(thm)
            hh = 0.5 * h * h
            # F = I + E, E non-zero in the rows x, y, theta, dv only: Phi <- Phi + E Phi
            a_l, a_r = k * ul / (2.0 * R), -k * ur / (2.0 * R)
            vsh, vch = vr * sn * hh, vr * c * hh
            ex = [0.0, 0.0, -vr * sn * h, -c * h, vsh, 0.0, -c * hh,
                  c * h * 0.5 * ul - vsh * a_l, c * h * 0.5 * ur - vsh * a_r, -vsh * wc0]
            ey = [0.0, 0.0, vr * c * h, -sn * h, -vch, 0.0, -sn * hh,
                  sn * h * 0.5 * ul + vch * a_l, sn * h * 0.5 * ur + vch * a_r, vch * wc0]
            et = [0.0, 0.0, 0.0, 0.0, -h, 0.0, 0.0, h * a_l, h * a_r, h * wc0]
            ev = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, h, 0.0, 0.0, 0.0]
            Phi = self._Phi
            Phi[:4] += np.array((ex, ey, et, ev)) @ Phi
            self._T += h
            s[IX], s[IY], s[IT], s[IV] = x + vr * c * h, y + vr * sn * h, th + wr * h, dv + a * h
            gi = self._gint
            gi[0], gi[1], gi[2] = gi[0] + w_e * h, gi[1] + ul * h, gi[2] + ur * h
            if live:
                us = self.u_sum
                us[0], us[1], us[2] = us[0] + ul * h, us[1] + ur * h, us[2] + h
        if gz is not None:
            self._gyro_update(t, gz, live)
        self._hist.append((t, v_e, w_e, h, gz, poses, pin, s.copy(), self._Phi.copy(),
                           self._T, self.P.copy(), tuple(self._gint), self._g_t0))

    # -- covariance ---------------------------------------------------------------------

    def _flush(self) -> None:
        Phi = self._Phi
        P = Phi @ self.P @ Phi.T
        if self._T > 0.0:
            P[np.diag_indices(NC)] += self.q * self._T
        self.P = P
        self._Phi = np.eye(NC)
        self._T = 0.0

    def _update(self, PHt: np.ndarray, Sinv: np.ndarray, nu: np.ndarray) -> None:
        """x += K nu, P updated, K = P H' S^-1; the calibration states frozen in fault
        mode (their gain 0, the Joseph form keeping P consistent)."""
        K = PHt @ Sinv
        if self.fault_mode:
            K[IL:] = 0.0
        # the Joseph form (any gain; keeps P symmetric and positive with 10 states of
        # very different scales, where P - K H P lost it in fault mode)
        KH_P = K @ PHt.T
        P = self.P - KH_P - KH_P.T + K @ np.linalg.inv(Sinv) @ K.T
        self.P = 0.5 * (P + P.T)
        self.s += K @ nu

    def _gyro_update(self, t: float, z: float, live: bool) -> None:
        span = t - self._g_t0
        W, Ul, Ur = self._gint
        self._gint = [0.0, 0.0, 0.0]
        self._g_t0 = t
        if span <= 0.0:
            return
        self._flush()
        s = self.s
        R2 = 2.0 * self.R
        k = 1.0 + s[IG]
        w0 = (W + (s[IL] * Ul - s[IR] * Ur) / R2) / span
        H = np.zeros(NC)
        H[IW], H[IB] = -1.0, 1.0
        H[IL], H[IR], H[IG] = k * Ul / (R2 * span), -k * Ur / (R2 * span), w0
        PHt = self.P @ H
        S = float(H @ PHt) + self.lam_gyro * self.gyro_var + self._enc_q2 / (span * span)
        nu = float(z - (k * w0 - s[IW] + s[IB]))
        if self.adaptive and live and not self.fault_mode:
            self._adapt_gyro(nu * nu, S)
        self._update(PHt[:, None], np.array([[1.0 / S]]), np.array([nu]))
        if live:
            self.n_gyro += 1
            self.gyro_nis = nu * nu / S
            if not self.fault_mode:
                self.gyro_S = S

    def _fuse_pose(self, zx: float, zy: float, zt: float) -> float | None:
        self._flush()
        s, P = self.s, self.P
        r_xy, r_th = self.r_xy * self.lam_pose, self.r_th * self.lam_pose
        S = P[:3, :3] + np.diag([r_xy, r_xy, r_th])
        Sinv = np.linalg.inv(S)
        nu = np.array([zx - s[IX], zy - s[IY], (zt - s[IT] + math.pi) % _TWO_PI - math.pi])
        nis = float(nu @ Sinv @ nu)
        if self.adaptive and not (self.replaying or self.fault_mode or nis > self.spec.gate_chi2):
            self._adapt_pose(tuple(nu.tolist()), (P[0, 0], P[1, 1], P[2, 2]))
        if nis > self.spec.gate_chi2 and self._rejects < self.spec.gate_max_rejects:
            self._rejects += 1
            self.n_rejected += 1
            self.pose_rejected = True
            return None
        self._rejects = 0
        self._update(P[:, :3].copy(), Sinv, nu)
        return nis

    def _restore(self, e: tuple) -> None:
        s, Phi, self._T, P, gint, self._g_t0 = e[7:]
        self.s, self._Phi, self.P, self._gint = s.copy(), Phi.copy(), P.copy(), list(gint)

    # -- modes (as PoseEstimator's) -----------------------------------------------------

    def declare_fault(self) -> None:
        if self.fault_mode:
            return
        self.fault_mode = True
        self.q = self._q_fault
        if not self.fault_states:
            return
        sp = self.spec
        self._flush()
        for i, sig in ((IV, sp.dv_sigma_fault_mps), (IW, sp.dw_sigma_fault_radps),
                       (IA, sp.dv_rate_sigma_fault_mps2)):
            self.P[i, i] = max(self.P[i, i], sig * sig)

    def clear_fault(self) -> None:
        if not self.fault_mode or not self.fault_states:
            return
        self.fault_mode = False
        self.q = self._q_nominal
        self._flush()
        sp = self.spec
        for i in (IV, IW, IA):
            self.s[i] = 0.0
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
        self.P[IV, IV] = sp.dv_sigma0_mps ** 2
        self.P[IW, IW] = sp.dw_sigma0_radps ** 2
        self._sync()

    # -- read-outs ----------------------------------------------------------------------

    def fault_wald(self) -> float:
        P = self.P
        a, b, d = P[IV, IV], P[IV, IW], P[IW, IW]
        dv, dw = self.s[IV], self.s[IW]
        det = a * d - b * b
        if a > 0.0 and d > 0.0 and det > 0.0:
            return float((d * dv * dv - 2.0 * b * dv * dw + a * dw * dw) / det)
        if a > 0.0:
            return float(dv * dv / a)
        if d > 0.0:
            return float(dw * dw / d)
        return 0.0

    def pose_variances(self) -> tuple[float, float, float]:
        Phi = self._Phi
        P = Phi @ self.P @ Phi.T
        q = self.q * self._T
        return float(P[0, 0] + q[0]), float(P[1, 1] + q[1]), float(P[2, 2] + q[2])

    def state(self) -> tuple[float, ...]:
        return tuple(self.s.tolist())

    def calibrated(self) -> dict[str, float]:
        """The calibrated robot: each wheel's radius, the half track, and their sigmas."""
        s, P = self.s, self.P
        g = float(s[IG])
        return {"wheel_radius_left_m": self.r * (1.0 + float(s[IL])),
                "wheel_radius_right_m": self.r * (1.0 + float(s[IR])),
                "half_track_m": self.R / (1.0 + g),
                "sigma_radius_left_frac": math.sqrt(max(0.0, P[IL, IL])),
                "sigma_radius_right_frac": math.sqrt(max(0.0, P[IR, IR])),
                "sigma_track_frac": math.sqrt(max(0.0, P[IG, IG])) / (1.0 + g)}

    def _trace_row(self, t: float) -> tuple[float, ...]:
        c = self.calibrated()
        return (t, c["wheel_radius_left_m"], c["wheel_radius_right_m"], c["half_track_m"],
                c["sigma_radius_left_frac"], c["sigma_radius_right_frac"], c["sigma_track_frac"])

    def calibration_report(self, max_rows: int = 400) -> dict[str, Any]:
        step = max(1, math.ceil(len(self.trace) / max_rows))
        ul, ur, T = self.u_sum
        return {"mean_rim_speeds_mps": [ul / T, ur / T] if T > 0 else None,"model": {"wheel_radius_m": self.r, "half_track_m": self.R},
                "prior_sigma_frac": {"radius_left": self.P0_calib[0],
                                     "radius_right": self.P0_calib[1],
                                     "track": self.P0_calib[2]},
                "final": self.calibrated(),
                "trace_columns": ["t_s", "wheel_radius_left_m", "wheel_radius_right_m",
                                  "half_track_m", "sigma_radius_left_frac",
                                  "sigma_radius_right_frac", "sigma_track_frac"],
                "trace": [list(r) for r in self.trace[::step]]}
