"""Wheel <-> body kinematics of the differential-drive robot, in the paper's convention.

The one home of the wheel convention (DESIGN.md, eq. 9 and B0 in eq. 5): wheel 1 is the
left wheel and a *left* torque turns the robot to positive yaw, so

    v = r (w_left + w_right) / 2,        omega = r (w_left - w_right) / (2 R)
    w_left = (v + R omega) / r,          w_right = (v - R omega) / r

with r the wheel radius [m] and R half the track [m] (``RobotParams.half_track_m``).
The usual differential-drive convention (right wheel faster turns left) is the mirror
image: a plant or a drive of that make is mapped at its interface (direction, wheel
order), never by changing these formulas.
"""

from __future__ import annotations

from dataclasses import dataclass


def body_from_wheels(w_left_radps: float, w_right_radps: float, wheel_radius_m: float,
                     half_track_m: float) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) from the two wheel speeds [rad/s]."""
    return (0.5 * wheel_radius_m * (w_left_radps + w_right_radps),
            wheel_radius_m * (w_left_radps - w_right_radps) / (2.0 * half_track_m))


def wheels_from_body(v_mps: float, omega_radps: float, wheel_radius_m: float,
                     half_track_m: float) -> tuple[float, float]:
    """(w_left, w_right) [rad/s] that give the body velocities (v [m/s], omega [rad/s])."""
    return ((v_mps + half_track_m * omega_radps) / wheel_radius_m,
            (v_mps - half_track_m * omega_radps) / wheel_radius_m)


@dataclass(frozen=True, slots=True)
class Kinematics:
    """The same two maps with r and R bound once (hot paths: one call, no lookups)."""

    wheel_radius_m: float
    half_track_m: float

    @classmethod
    def of(cls, robot) -> "Kinematics":
        """From anything with ``wheel_radius_m`` and ``half_track_m`` (a RobotParams)."""
        return cls(robot.wheel_radius_m, robot.half_track_m)

    def body(self, w_left_radps: float, w_right_radps: float) -> tuple[float, float]:
        r = self.wheel_radius_m
        return (0.5 * r * (w_left_radps + w_right_radps),
                r * (w_left_radps - w_right_radps) / (2.0 * self.half_track_m))

    def wheels(self, v_mps: float, omega_radps: float) -> tuple[float, float]:
        r, rr = self.wheel_radius_m, self.half_track_m * omega_radps
        return ((v_mps + rr) / r, (v_mps - rr) / r)
