"""A delayed pose fused at the tick it was taken at (replay), for the estimators of
:mod:`wmr_hil.sensing.estimator` and :mod:`wmr_hil.sensing.calibration`.

The estimator keeps a history ``_hist`` of its ticks, each entry ``(t, v_e, w_e, h, gz,
poses, pin, *state)``: the tick's inputs, the poses fused at it, and the state before it
(``_restore(entry)`` puts that state back). A pose older than the history is counted
(``n_too_old``); one of this tick is fused now; an older one rewinds to its tick, is fused
there, and the ticks since are run again (``_tick(..., live=False)``) with their own poses.
"""

from __future__ import annotations


class PoseReplay:
    """Mixed into the estimators; they provide ``_hist``, ``dt``, ``n_too_old``,
    ``pose_nis``, ``replaying``, ``_fuse_pose``, ``_restore`` and ``_tick``."""

    def _pose_arrived(self, stamp: float, zx: float, zy: float, zt: float) -> None:
        hist = self._hist
        eps = 0.5 * self.dt
        if not hist or stamp < hist[0][0] - eps:
            self.n_too_old += 1  # older than the history: cannot be fused at its time
            return
        if stamp >= hist[-1][0] - eps:  # taken this tick: fuse now
            nis = self._fuse_pose(zx, zy, zt)
            e = hist.pop()
            hist.append(e[:5] + (e[5] + ((zx, zy, zt),),) + e[6:])
            self.pose_nis = nis
            return
        # rewind to the tick the pose was taken at, fuse it there, re-run the ticks since
        later = []
        while hist[-1][0] > stamp + eps:
            later.append(hist.pop())
        e = hist.pop()
        self._restore(e)
        for p in e[5]:  # poses fused earlier at that tick, in order (rare)
            self._fuse_pose(*p)
        self.pose_nis = self._fuse_pose(zx, zy, zt)
        hist.append(e[:5] + (e[5] + ((zx, zy, zt),),) + e[6:])
        self.replaying = True
        for e in reversed(later):
            self._tick(e[0], e[1], e[2], e[3], e[4], live=False, poses=e[5], pin=e[6])
            for p in e[5]:
                self._fuse_pose(*p)
        self.replaying = False
