"""The state estimator's covariance algebra on a flat row-major 7 x 7 list: propagation
with the accumulated sparse transition, the scalar update, and the read-outs (full
covariance, pose variances, the fault states' Wald statistic). Pure; the estimator
(:mod:`wmr_hil.sensing.estimator`) owns the state, the timing and the replay.
"""

from __future__ import annotations

#: state size and the covariance's flat (row-major) layout
N = 7
_R = range(N)
IX, IY, IT, IV, IW, IB, IA = range(N)


class CovarianceAlgebra:
    """Base of :class:`~wmr_hil.sensing.estimator.PoseEstimator`: the methods that read and
    write its ``P`` (row-major), ``_phi``/``_atw``/``_T`` (the transition accumulated since
    the last propagation), ``q`` (process noise) and the state ``x .. a``."""

    def _flush(self) -> None:
        """P <- Phi P Phi' + Q T with the accumulated transition; Phi <- I. Phi's rows x,
        y, theta, dv are the only non-trivial ones: M = Phi P mixes those rows of P, and
        M Phi' the same columns of M."""
        T = self._T
        P = self.P
        ph = self._phi
        xt, xv, xw, xa, yt, yv, yw, ya = ph
        tw = self._atw
        r0, r1, r2, r3, r4, r5, r6 = (P[0:7], P[7:14], P[14:21], P[21:28], P[28:35],
                                      P[35:42], P[42:49])
        rows = ([a + xt * b + xv * c + xw * d + xa * e for a, b, c, d, e in zip(r0, r2, r3, r4, r6)],
                [a + yt * b + yv * c + yw * d + ya * e for a, b, c, d, e in zip(r1, r2, r3, r4, r6)],
                [a + tw * d for a, d in zip(r2, r4)],
                [a + T * e for a, e in zip(r3, r6)],
                r4, r5, r6)
        out: list[float] = []
        for m0, m1, m2, m3, m4, m5, m6 in rows:
            out += (m0 + xt * m2 + xv * m3 + xw * m4 + xa * m6,
                    m1 + yt * m2 + yv * m3 + yw * m4 + ya * m6,
                    m2 + tw * m4, m3 + T * m6, m4, m5, m6)
        if T > 0.0:
            q = self.q
            for i in _R:
                out[i * 8] += q[i] * T  # the diagonal of a 7 x 7 row-major list
        self.P = out
        self._phi = [0.0] * 8
        self._atw = 0.0
        self._T = 0.0

    def _correct(self, ph: list[float], S: float, nu: float) -> None:
        """Scalar update with P H' = ``ph``, innovation variance ``S``, innovation ``nu``."""
        k = nu / S
        self.x += ph[0] * k
        self.y += ph[1] * k
        self.th += ph[2] * k
        self.dv += ph[3] * k
        self.dw += ph[4] * k
        self.b += ph[5] * k
        self.a += ph[6] * k
        P = self.P
        inv = 1.0 / S
        out: list[float] = []
        for i in _R:
            row = P[N * i:N * i + N]
            a = ph[i] * inv
            out += [p - a * q for p, q in zip(row, ph)] if a != 0.0 else row
        self.P = out

    # -- read-outs ------------------------------------------------------------------------

    def covariance(self) -> list[list[float]]:
        """The full covariance at the current time (propagated; the filter is unchanged)."""
        saved = (self.P[:], self._phi[:], self._atw, self._T)
        self._flush()
        P = [self.P[N * i:N * i + N] for i in _R]
        self.P, self._phi, self._atw, self._T = saved
        return P

    def pose_variances(self) -> tuple[float, float, float]:
        """Var x, var y, var theta at the current time: the pose diagonal of
        :meth:`covariance`, from the sparse rows of the accumulated transition (x and y:
        1 at themselves and theta, dv, dw, a; theta: 1 and dw), the filter unchanged."""
        P = self.P
        xt, xv, xw, xa, yt, yv, yw, ya = self._phi
        tw, T, q = self._atw, self._T, self.q
        P22, P23, P24, P26 = P[16], P[17], P[18], P[20]
        P33, P34, P36, P44, P46, P66 = P[24], P[25], P[27], P[32], P[34], P[48]
        common_x = (xt * xt * P22 + xv * xv * P33 + xw * xw * P44 + xa * xa * P66
                    + 2.0 * (xt * xv * P23 + xt * xw * P24 + xt * xa * P26 + xv * xw * P34
                             + xv * xa * P36 + xw * xa * P46))
        vx = P[0] + 2.0 * (xt * P[2] + xv * P[3] + xw * P[4] + xa * P[6]) + common_x
        common_y = (yt * yt * P22 + yv * yv * P33 + yw * yw * P44 + ya * ya * P66
                    + 2.0 * (yt * yv * P23 + yt * yw * P24 + yt * ya * P26 + yv * yw * P34
                             + yv * ya * P36 + yw * ya * P46))
        vy = P[8] + 2.0 * (yt * P[9] + yv * P[10] + yw * P[11] + ya * P[13]) + common_y
        vt = P22 + 2.0 * tw * P24 + tw * tw * P44
        if T > 0.0:
            vx += q[IX] * T
            vy += q[IY] * T
            vt += q[IT] * T
        return vx, vy, vt

    def fault_wald(self) -> float:
        """dv, dw against their covariance (2 dof; 1 dof if one has no variance):
        the test statistic of 'no velocity loss'. Uses the last fused covariance."""
        P = self._Pt
        a, b, d = P[IV * N + IV], P[IV * N + IW], P[IW * N + IW]
        dv, dw = self.dv, self.dw
        det = a * d - b * b
        if a > 0.0 and d > 0.0 and det > 0.0:
            return (d * dv * dv - 2.0 * b * dv * dw + a * dw * dw) / det
        if a > 0.0:
            return dv * dv / a
        if d > 0.0:
            return dw * dw / d
        return 0.0
