"""Innovation-based noise adaptation (issue 24, ``[estimator] adaptive_noise``): the
estimator's pose and gyro measurement variances are scaled by factors learnt from the
innovations by covariance matching (Mehra): ``lam R0 = E[nu nu'] - H P H'``, a running
mean over the first ``adapt_window_s`` then an exponential average over that window, so
that a datasheet sigma off by a factor of two is learnt within the window (while it
lasts, the detector allows ``noise_margin`` times the sigma). A sample the outlier gate
sets aside teaches nothing, nor does one in fault mode (a fault is not noise).
"""

from __future__ import annotations

#: bounds of the learnt scales (of the variance: 0.1 to 25, a sigma 0.32x to 5x)
LAM_MIN, LAM_MAX = 0.1, 25.0


class AdaptiveNoise:
    """Mixed into the estimators: ``lam_pose``, ``lam_gyro`` (the scales), ``_g_pose``,
    ``_g_gyro`` (the averaging gains per sample once the window is full), ``r_xy``,
    ``r_th``, ``gyro_var`` (the assumed variances)."""

    _n_pose = 0
    _n_gyro = 0
    _m_pose = 1.0
    _m_gyro = 1.0

    def _adapt_gyro(self, nu2: float, S: float) -> None:
        """One gyro innovation: ``nu^2 - (S - lam g0)`` estimates the gyro's variance."""
        g0 = self.gyro_var
        if g0 <= 0.0:
            return
        self._n_gyro += 1
        target = (nu2 - (S - self.lam_gyro * g0)) / g0
        self._m_gyro += max(1.0 / self._n_gyro, self._g_gyro) * (target - self._m_gyro)
        self.lam_gyro = max(LAM_MIN, min(LAM_MAX, self._m_gyro))

    def _adapt_pose(self, nu: tuple[float, float, float], P: tuple[float, float, float]) -> None:
        """One pose innovation ``nu`` with the filter's pose variances ``P`` (x, y, theta):
        the position's and the heading's estimates of the scale, averaged."""
        nx, ny, nt = nu
        self._n_pose += 1
        t_xy = (nx * nx + ny * ny - P[0] - P[1]) / (2.0 * self.r_xy)
        t_th = (nt * nt - P[2]) / self.r_th
        target = 0.5 * (t_xy + t_th)
        self._m_pose += max(1.0 / self._n_pose, self._g_pose) * (target - self._m_pose)
        self.lam_pose = max(LAM_MIN, min(LAM_MAX, self._m_pose))
