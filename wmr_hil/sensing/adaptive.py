"""Innovation-based noise adaptation (issue 24, ``[estimator] adaptive_noise``): the
estimator's pose and gyro measurement variances are scaled by factors that follow the
normalised innovations (covariance matching, Mehra's idea in its scalar form), so that a
datasheet sigma off by a factor of two is learnt in about ``adapt_window_s``. Only the
measured part of S is scaled; a sample the outlier gate sets aside teaches nothing, nor
does one in fault mode (a fault is not noise).
"""

from __future__ import annotations


class AdaptiveNoise:
    """Mixed into :class:`~wmr_hil.sensing.estimator.PoseEstimator`: ``lam_pose``,
    ``lam_gyro`` (the scales), ``_g_pose``, ``_g_gyro`` (the averaging gains per sample)."""

    def _adapt_gyro(self, nu2: float, S: float) -> None:
        """E[nu^2] = S: the measured part's scale follows nu^2 against S (bounded)."""
        r = self.lam_gyro * self.gyro_var
        if r <= 0.0:
            return
        target = self.lam_gyro * max(0.05, min(20.0, (nu2 - (S - r)) / r))
        lam = self.lam_gyro + self._g_gyro * (target - self.lam_gyro)
        self.lam_gyro = max(0.1, min(25.0, lam))

    def _adapt_pose(self, nis: float, p_trace: float, r_trace: float) -> None:
        """The pose's scale: NIS / 3 against 1, the share of R in S (a big outlier,
        past the gate, counts as at most 20 times the expected)."""
        share = r_trace / (p_trace + r_trace) if p_trace + r_trace > 0 else 1.0
        ratio = max(0.05, min(20.0, 1.0 + (nis / 3.0 - 1.0) / max(share, 0.1)))
        lam = self.lam_pose + self._g_pose * (self.lam_pose * ratio - self.lam_pose)
        self.lam_pose = max(0.1, min(25.0, lam))

