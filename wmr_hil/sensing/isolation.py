"""Fault isolation: which wheel or channel is at fault, from the controller's estimates.

Two residuals, each mapped into wheel space with the controller's nominal model
(paper convention: "left" yaws positive, see :mod:`wmr_hil.control.signals`):

- **velocity** (from the fault observer, eq. 24): Delta_v_hat, Delta_omega_hat are the
  gap between what the wheels report and how the pose moves. Per wheel, as a wheel
  speed, ``d_left = (Dv + R Dw) / r`` and ``d_right = (Dv - R Dw) / r``. A slipping
  wheel, a wheel losing speed, or a biased encoder shows on its own wheel only; the
  paper's case 2 faults (Dv = 0.25 v sin t with Dw = 0.3 w) show on both.
- **torque** (from the i-PID's F_hat, eq. 16-17): what the drives deliver less than
  commanded, ``(tau_left, tau_right) = A^-1 F_hat``, *plus the friction the robot's own
  model expects* at the measured wheel speed, ``b w + tau_c w / sqrt(w^2 + w_s^2)``
  (:class:`~wmr_hil.control.params.RobotParams`; 0 on Table 1's frictionless robot, where the
  residual is A^-1 F_hat exactly). F_hat absorbs everything the nominal rigid-body model
  leaves out, and friction is a torque deficit the drives always have: without the
  model's friction, a fault-free robot with friction (``case1_realistic``: 0.365 N m on a
  circle, 100 % of the torque asked) reads as "both drive torques" at once. A drive
  losing effectiveness k leaves ``-k tau`` on its own wheel, but only while torque is
  asked of it, and only where it exceeds what the model errors alone give: the +-20 %
  mass/inertia error gives at most 25 % of the *inertial* torque (the torque asked less
  the expected friction), a friction error at most ``friction_rel`` of the expected
  friction; the threshold is ``torque_rel * |tau - f| + friction_rel * |f|`` (and at least
  ``torque_threshold``).

A residual is *flagged* once it exceeds its threshold continuously for ``hold_s``; the
channel is the wheel whose residual is ``ratio`` times the other's, else ``both``.
Only the span after the evaluation start (the start-up transient) is considered, since
the transient's own model error would otherwise flag. Velocity isolation cannot tell a
slipping wheel from a biased encoder: both break the same kinematic relation; the
report says "left wheel speed (slip or encoder)".

When it cannot tell (issue 24, ``[isolation] both_ratio``): a residual whose wheels
differ by more than ``both_ratio`` but less than ``ratio`` is neither one wheel's nor
clearly both; it is reported as ``ambiguous`` with its candidates, and the run keeps the
fault type of the detection. Without ``both_ratio`` (the default) everything under
``ratio`` is "both", as before.
"""

from __future__ import annotations

from wmr_hil.control.kinematics import wheels_from_body
from wmr_hil.control.params import RobotParams


#: what a velocity residual says, by which wheel it is on
VELOCITY_CHANNELS = {"left": "left wheel speed (slip or encoder)",
                     "right": "right wheel speed (slip or encoder)",
                     "both": "both wheel speeds (body velocity)",
                     "ambiguous": "ambiguous (one wheel or both: the residual cannot tell)"}


class Isolator:
    __slots__ = ("r", "R", "m", "I", "t0", "thr_w", "thr_tau", "rel_tau", "hold", "ratio",
                 "_since_v", "_since_t", "velocity", "torque", "_cand_v", "_cand_t",
                 "b", "tc", "ws2", "rel_f", "both_ratio", "confirm", "_pending", "_seen")

    def __init__(self, model: RobotParams, t0_s: float, wheel_threshold_radps: float = 0.3,
                 torque_threshold_nm: float = 0.05, hold_s: float = 0.02, ratio: float = 3.0,
                 torque_rel_threshold: float = 0.35, friction_rel_threshold: float = 0.25,
                 both_ratio: float | None = None, confirm_s: float = 0.5):
        self.both_ratio = both_ratio
        #: with both_ratio: a one-wheel verdict must keep its class this long, else it is
        #: ambiguous (a fault's onset transient can pass through one wheel's pattern)
        self.confirm = confirm_s if both_ratio is not None else 0.0
        self._pending: dict | None = None
        self._seen: set[str] = set()
        self.r, self.R = model.wheel_radius_m, model.half_track_m
        self.m, self.I = model.mass_kg, model.inertia_kgm2
        # the friction the model expects (the plant's smooth Coulomb sign, wmr_hil/seam/reference.py)
        self.b = model.wheel_viscous_friction_nms
        self.tc = model.wheel_coulomb_friction_nm
        self.ws2 = model.coulomb_smoothing_radps ** 2
        self.rel_f = friction_rel_threshold
        self.t0 = t0_s
        self.thr_w, self.thr_tau, self.hold, self.ratio = (
            wheel_threshold_radps, torque_threshold_nm, hold_s, ratio)
        self.rel_tau = torque_rel_threshold
        self._since_v: float | None = None
        self._since_t: float | None = None
        self._cand_v = self._cand_t = ""
        self.velocity: dict | None = None
        self.torque: dict | None = None

    def _which(self, a: float, b: float) -> str:
        a, b = abs(a), abs(b)
        if a >= self.ratio * b:
            return "left"
        if b >= self.ratio * a:
            return "right"
        if self.both_ratio is not None and max(a, b) > self.both_ratio * min(a, b):
            return "ambiguous"
        return "both"

    def friction(self, w: float) -> float:
        """The friction torque the model expects on a wheel turning at ``w`` [N m]."""
        return self.b * w + self.tc * w / (w * w + self.ws2) ** 0.5

    def add(self, t: float, dv: float, dw: float, Fv: float, Fw: float,
            tau_l: float = 0.0, tau_r: float = 0.0, w_l: float = 0.0, w_r: float = 0.0) -> None:
        if t < self.t0:
            return
        if self.velocity is None:
            dl, dr = wheels_from_body(dv, dw, self.r, self.R)
            if max(abs(dl), abs(dr)) > self.thr_w:
                which = self._which(dl, dr)
                if self._pending is not None:
                    self._seen.add(which)
                    if t - self._pending["time_s"] >= self.hold + self.confirm:
                        self._settle()
                elif self._since_v is None or which != self._cand_v:
                    self._since_v, self._cand_v = t, which
                elif t - self._since_v >= self.hold:
                    verdict = {"channel": VELOCITY_CHANNELS[which],
                               "wheel": which, "time_s": self._since_v,
                               "residual_radps": [dl, dr]}
                    if which == "ambiguous":
                        verdict["candidates"] = [VELOCITY_CHANNELS["both"],
                                                 VELOCITY_CHANNELS["left" if abs(dl) > abs(dr) else "right"]]
                    if self.confirm > 0.0 and which in ("left", "right"):
                        self._pending, self._seen = verdict, {which}
                    else:
                        self.velocity = verdict
            else:
                if self._pending is not None:
                    self._settle()
                self._since_v = None
        if self.torque is None:
            a = 0.5 * self.r * self.m * Fv
            b = 0.5 * self.r * self.I * Fw / self.R
            tl, tr = a + b, a - b
            if self.b or self.tc:  # F_hat holds -f: the expected friction is no fault
                fl, fr = self.friction(w_l), self.friction(w_r)
                tl += fl
                tr += fr
            else:
                fl = fr = 0.0
            # a torque residual counts when it is large both absolutely and against what
            # the model errors give: the +-20 % mass/inertia error up to ~25 % of the
            # inertial torque (asked less friction), friction's error rel_f of friction
            rel, rel_f = self.rel_tau, self.rel_f
            hit_l = (abs(tl) > self.thr_tau
                     and abs(tl) > rel * abs(tau_l - fl) + rel_f * abs(fl))
            hit_r = (abs(tr) > self.thr_tau
                     and abs(tr) > rel * abs(tau_r - fr) + rel_f * abs(fr))
            if hit_l or hit_r:
                which = "both" if (hit_l and hit_r) else ("left" if hit_l else "right")
                if self._since_t is None or which != self._cand_t:
                    self._since_t, self._cand_t = t, which
                elif t - self._since_t >= self.hold:
                    self.torque = {"channel": f"{which} drive torque" if which != "both"
                                   else "both drive torques", "wheel": which,
                                   "time_s": self._since_t, "residual_nm": [tl, tr]}
            else:
                self._since_t = None

    def _settle(self) -> None:
        """The confirmation of a one-wheel verdict is over: kept if its class held."""
        v, seen = self._pending, self._seen
        self._pending = None
        if len(seen) > 1:
            v = dict(v, channel=VELOCITY_CHANNELS["ambiguous"], wheel="ambiguous",
                     candidates=[VELOCITY_CHANNELS[c] for c in sorted(seen) if c != "ambiguous"])
        self.velocity = v

    def report(self) -> dict:
        if self._pending is not None:
            self._settle()
        first = min((x for x in (self.velocity, self.torque) if x is not None),
                    key=lambda x: x["time_s"], default=None)
        return {"isolation_channel": first["channel"] if first else None,
                "isolation_time_s": first["time_s"] if first else None,
                "isolation_candidates": first.get("candidates") if first else None,
                "isolation_velocity": self.velocity, "isolation_torque": self.torque}
