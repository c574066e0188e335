"""Sensor models: what a real robot measures, between the plant's true state and the
controller (scenario content, not faults; the fault layer still adds its faults on top).

- **Pose source** (localisation: lidar, motion capture): a sample of the true pose is
  *taken* at ``rate_hz`` (at the first control tick at or after each nominal time
  ``k / rate_hz``), with Gaussian noise ``sigma_xy_m`` on x and y and ``sigma_theta_rad`` on
  the heading (reported wrapped to [-pi, pi)), optionally an outlier (probability
  ``outlier_probability``, extra noise ``outlier_sigma_m`` / ``outlier_sigma_theta_rad``),
  and *delivered* ``latency_s`` later (at the first tick at or after taken + latency). A
  delivered sample carries the time it was taken (``pose_t_s``): that is what a
  localisation stack stamps it with.
- **Wheel encoders**: counts ``floor(phi N / 2 pi + noise)`` of each wheel's angle phi
  (the trapezoid integral of the plant's wheel speed over each tick, exact for the
  paper's constant-acceleration steps), read at the control rate; the reported wheel
  speed is the count difference over the tick, ``(c_k - c_k-1) 2 pi / (N dt)``, and
  ``v``, ``omega`` follow from it with the robot geometry. ``counts_per_rev = 0`` is an
  ideal (continuous) encoder; ``noise_counts`` adds Gaussian edge jitter (in counts,
  not accumulated).
- **Gyro** (optional): at ``rate_hz``, the mean true yaw rate over its sample interval
  (the heading increment over the interval divided by it, as an IMU's delta-angle
  output gives it) plus a bias ``bias_radps`` and Gaussian noise ``sigma_radps``; with
  ``bias_walk_radps_per_sqrt_s`` the bias drifts as a random walk (a step of sigma
  ``walk sqrt(T)`` per sample interval T, its own seeded stream).

Presets by name: ``ideal`` (today's perfect sensing: the true state every tick, no
sensor model in the loop at all, so results are the same bit for bit), ``mocap``,
``lidar``, ``lidar_coarse``, ``odometry_only``. Every random stream is seeded (``seed``), like the faults.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from wmr_hil.control.kinematics import Kinematics
from wmr_hil.control.params import RobotParams
from wmr_hil.control.signals import Measurement

_TWO_PI = 2.0 * math.pi


#: a :class:`~wmr_hil.control.signals.Measurement`'s fields (the first eight, so the fault
#: layer's sensor faults apply to a Sensed unchanged), then the multirate parts' stamps
Sensed = NamedTuple("Sensed", [*((f, float) for f in Measurement._fields), ("pose_t_s", float),
                               ("gyro_radps", float), ("gyro_t_s", float)])
Sensed.__doc__ = """A Measurement plus the stamps of the multirate parts.

    ``x_m, y_m, theta_rad``: the latest *delivered* pose sample, taken at ``pose_t_s``
    (``-inf`` before the first one); ``v_mps`` ... ``wheel_right_radps``: from the
    encoders at ``t_s``; ``gyro_radps``: the latest gyro sample, the mean yaw rate over
    ``(gyro_t_s - its period, gyro_t_s]`` (``gyro_t_s = -inf``: none yet, or no gyro).
    """


@dataclass(frozen=True)
class PoseSourceSpec:
    rate_hz: float
    latency_s: float = 0.0
    sigma_xy_m: float = 0.0
    sigma_theta_rad: float = 0.0
    outlier_probability: float = 0.0
    outlier_sigma_m: float = 0.0
    outlier_sigma_theta_rad: float = 0.0


@dataclass(frozen=True)
class EncoderSpec:
    #: counts per wheel revolution (0: ideal, continuous)
    counts_per_rev: int = 0
    #: Gaussian edge jitter, in counts (not accumulated)
    noise_counts: float = 0.0


@dataclass(frozen=True)
class GyroSpec:
    rate_hz: float
    sigma_radps: float = 0.0
    #: the bias at t = 0
    bias_radps: float = 0.0
    #: drift: the bias is a random walk with this density [rad/s per sqrt(s)] (0: constant)
    bias_walk_radps_per_sqrt_s: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """The whole sensor suite. ``pose = None``: no pose source (odometry only)."""

    name: str = "ideal"
    pose: PoseSourceSpec | None = None
    encoders: EncoderSpec = field(default_factory=EncoderSpec)
    gyro: GyroSpec | None = None
    seed: int = 0
    #: True only for ``ideal``: no sensor model at all (the true state every tick)
    ideal: bool = True

    def with_seed(self, seed: int) -> "SensorSpec":
        return replace(self, seed=seed)

    def describe(self) -> str:
        if self.ideal:
            return "ideal (true state every tick)"
        parts = []
        p = self.pose
        if p is None:
            parts.append("no pose source")
        else:
            parts.append(f"pose {p.rate_hz:g} Hz, {p.latency_s * 1e3:g} ms, "
                         f"{p.sigma_xy_m * 1e3:g} mm / {math.degrees(p.sigma_theta_rad):g} deg"
                         + (f", outliers {p.outlier_probability:g}" if p.outlier_probability else ""))
        e = self.encoders
        parts.append(f"encoders {e.counts_per_rev} counts/rev" if e.counts_per_rev else "ideal encoders")
        g = self.gyro
        if g is not None:
            parts.append(f"gyro {g.rate_hz:g} Hz, {g.sigma_radps:g} rad/s, bias {g.bias_radps:g} rad/s")
        return f"{self.name}: " + ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        from dataclasses import asdict
        return asdict(self)


#: What every non-ideal preset shares: 16-bit wheel encoders (2^16 counts per wheel
#: revolution, e.g. a 4096-line motor encoder, x4, through a 4:1 gear) and a MEMS gyro
#: at 200 Hz (0.003 rad/s per sample, 0.3 deg/s of uncalibrated bias).
ENCODERS_16BIT = EncoderSpec(counts_per_rev=65536)
MEMS_GYRO = GyroSpec(rate_hz=200.0, sigma_radps=0.003, bias_radps=0.005)

PRESETS: dict[str, SensorSpec] = {
    "ideal": SensorSpec(),
    "mocap": SensorSpec("mocap", PoseSourceSpec(100.0, 0.005, 0.001, math.radians(0.5)),
                        ENCODERS_16BIT, MEMS_GYRO, ideal=False),
    "lidar": SensorSpec("lidar", PoseSourceSpec(20.0, 0.030, 0.01, math.radians(1.0)),
                        ENCODERS_16BIT, MEMS_GYRO, ideal=False),
    # a coarse scan matcher: 2 cm / 3 deg at 10 Hz, 100 ms late (issue 24)
    "lidar_coarse": SensorSpec("lidar_coarse", PoseSourceSpec(10.0, 0.100, 0.02, math.radians(3.0)),
                               ENCODERS_16BIT, MEMS_GYRO, ideal=False),
    "odometry_only": SensorSpec("odometry_only", None, ENCODERS_16BIT, None, ideal=False),
}


def preset(name: str) -> SensorSpec:
    try:
        return PRESETS[name]
    except KeyError:
        from wmr_hil.exceptions import ConfigError
        raise ConfigError(f"sensors.preset: unknown '{name}'; expected one of "
                          f"{', '.join(PRESETS)}") from None


class SensorModel:
    """Turns the plant's true measurement at each tick into what the sensors report
    (a :class:`Sensed`). Pure apart from its own seeded random streams."""

    __slots__ = ("spec", "r", "R", "dt", "_rng_pose", "_rng_enc", "_rng_gyro",
                 "_next_pose", "_pose_period", "_latency", "_queue", "_pose",
                 "_phi_l", "_phi_r", "_c_l", "_c_r", "_prev", "_cpr", "_k_enc",
                 "_next_gyro", "_gyro_period", "_gyro_th0", "_gyro_t0", "_gyro", "_eps",
                 "_initial_pose", "_last_wheels", "_kin", "_rng_drift", "_bias")

    def __init__(self, spec: SensorSpec, robot: RobotParams, dt_s: float):
        self.spec = spec
        self.r, self.R = robot.wheel_radius_m, robot.half_track_m
        self._kin = Kinematics.of(robot)
        self.dt = dt_s
        self._eps = 1e-9 * dt_s + 1e-12  # tick-time comparisons
        base = spec.seed * 4
        self._rng_pose = random.Random(base + 1)
        self._rng_enc = random.Random(base + 2)
        self._rng_gyro = random.Random(base + 3)
        p = spec.pose
        self._pose_period = 1.0 / p.rate_hz if p is not None else math.inf
        self._latency = p.latency_s if p is not None else 0.0
        self._next_pose = 0.0
        self._queue: list[tuple[float, float, float, float]] = []  # (taken, x, y, th)
        self._pose = (math.nan, math.nan, math.nan, -math.inf)
        self._cpr = spec.encoders.counts_per_rev
        self._k_enc = self._cpr / _TWO_PI if self._cpr else 0.0
        self._phi_l = self._phi_r = 0.0
        self._c_l = self._c_r = 0
        self._prev: Any = None
        g = spec.gyro
        self._gyro_period = 1.0 / g.rate_hz if g is not None else math.inf
        self._next_gyro = self._gyro_period
        self._gyro_th0 = 0.0
        self._gyro_t0 = 0.0
        self._gyro = (0.0, -math.inf)
        self._rng_drift = random.Random(base)  # base + 0: unused by the other streams
        #: the gyro's bias now (drifting with bias_walk_radps_per_sqrt_s)
        self._bias = g.bias_radps if g is not None else 0.0
        self._initial_pose = (0.0, 0.0, 0.0)
        self._last_wheels = (0.0, 0.0)

    # -- the parts ----------------------------------------------------------------------

    def _pose_sample(self, t: float, x: float, y: float, th: float) -> None:
        p = self.spec.pose
        rng = self._rng_pose
        sxy, sth = p.sigma_xy_m, p.sigma_theta_rad
        nx = rng.gauss(0.0, sxy) if sxy > 0 else 0.0
        ny = rng.gauss(0.0, sxy) if sxy > 0 else 0.0
        nt = rng.gauss(0.0, sth) if sth > 0 else 0.0
        if p.outlier_probability > 0 and rng.random() < p.outlier_probability:
            nx += rng.gauss(0.0, p.outlier_sigma_m)
            ny += rng.gauss(0.0, p.outlier_sigma_m)
            nt += rng.gauss(0.0, p.outlier_sigma_theta_rad)
        tw = (th + nt + math.pi) % _TWO_PI - math.pi
        self._queue.append((t, x + nx, y + ny, tw))

    def _count(self, phi: float) -> int:
        k = self._k_enc
        n = self.spec.encoders.noise_counts
        c = phi * k
        if n > 0:
            c += self._rng_enc.gauss(0.0, n)
        return math.floor(c)

    # -- the tick -----------------------------------------------------------------------

    def start(self, m: Any) -> Sensed:
        """The first reading (t = 0): a pose sample is taken, the encoders read 0."""
        self._prev = m
        self._gyro_th0 = m.theta_rad
        self._gyro_t0 = m.t_s
        self._initial_pose = (m.x_m, m.y_m, m.theta_rad)
        return self._out(m, m.t_s, m.wheel_left_radps, m.wheel_right_radps, first=True)

    def sense(self, m: Any) -> Sensed:
        """The plant's true measurement ``m`` at the end of a tick -> what the sensors say."""
        prev = self._prev
        dt = m.t_s - prev.t_s
        if dt <= 0.0:  # no new plant sample (a lost exchange): nothing new is measured
            return self._out(prev, m.t_s, None, None)
        self._prev = m
        if self._cpr:
            self._phi_l += 0.5 * (prev.wheel_left_radps + m.wheel_left_radps) * dt
            self._phi_r += 0.5 * (prev.wheel_right_radps + m.wheel_right_radps) * dt
            cl, cr = self._count(self._phi_l), self._count(self._phi_r)
            q = _TWO_PI / (self._cpr * dt)
            wl = (cl - self._c_l) * q
            wr = (cr - self._c_r) * q
            self._c_l, self._c_r = cl, cr
        else:
            wl, wr = m.wheel_left_radps, m.wheel_right_radps
        return self._out(m, m.t_s, wl, wr)

    def _out(self, m: Any, t: float, wl: float | None, wr: float | None,
             first: bool = False) -> Sensed:
        eps = self._eps
        if self.spec.pose is not None and t + eps >= self._next_pose:
            self._pose_sample(t, m.x_m, m.y_m, m.theta_rad)
            while self._next_pose <= t + eps:
                self._next_pose += self._pose_period
        q = self._queue
        while q and q[0][0] + self._latency <= t + eps:
            taken, x, y, th = q.pop(0)
            self._pose = (x, y, th, taken)
        g = self.spec.gyro
        if g is not None and not first and t + eps >= self._next_gyro:
            period = self._gyro_period
            # the heading increment, wrapped: a plant may report its heading wrapped
            dth = (m.theta_rad - self._gyro_th0 + math.pi) % _TWO_PI - math.pi
            span = t - self._gyro_t0
            rate = dth / span
            self._gyro_th0 = m.theta_rad
            self._gyro_t0 = t
            rng = self._rng_gyro
            if g.bias_walk_radps_per_sqrt_s > 0:
                self._bias += self._rng_drift.gauss(
                    0.0, g.bias_walk_radps_per_sqrt_s * math.sqrt(span))
                z = rate + self._bias + (rng.gauss(0.0, g.sigma_radps) if g.sigma_radps > 0 else 0.0)
            else:
                z = rate + g.bias_radps + (rng.gauss(0.0, g.sigma_radps) if g.sigma_radps > 0 else 0.0)
            self._gyro = (z, t)
            while self._next_gyro <= t + eps:
                self._next_gyro += period
        x, y, th, pt = self._pose
        if pt == -math.inf:  # nothing delivered yet: the configured start pose, unstamped
            x, y, th = self._initial_pose
        if wl is None:  # repeat of the last encoder reading
            wl, wr = self._last_wheels
        self._last_wheels = (wl, wr)
        return Sensed(t, x, y, th, *self._kin.body(wl, wr), wl, wr,
                      pt, self._gyro[0], self._gyro[1])
