"""Pure maps between the paper's wheels and a ros2_control robot's joints and topics.

Joint side (what ``/joint_states`` and the effort controller speak): per wheel a joint
``name``, a ``gear_ratio`` (motor turns per wheel turn) and a ``direction`` (+1, or -1 for
a mirrored motor), so that, with the wheel in the paper's sense (wmr_hil/control/kinematics.py),

    joint velocity [rad/s] = direction * gear_ratio * wheel velocity [rad/s]
    joint position [rad]   = direction * gear_ratio * wheel angle [rad]
    joint effort [N m]     = direction * wheel torque [N m] / gear_ratio

The pose crosses as ``nav_msgs/Odometry``: a yaw quaternion (0, 0, sin(theta/2),
cos(theta/2)), read back as 2 atan2(z, w) and unwrapped against the last heading (the
paper's heading is continuous; a quaternion knows it modulo 2 pi). Time crosses as integer
nanoseconds (``builtin_interfaces/Time``). No rclpy here: the simulated robot, the link
and the tests share these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi
#: the label of an effort command's first dimension: the lockstep step it is for
SEQ_LABEL = "wmr_hil_seq="
NS = 1_000_000_000


@dataclass(frozen=True)
class Joint:
    """One wheel's joint: its name in the robot, gear ratio (> 0) and direction (+1/-1)."""

    name: str
    gear_ratio: float = 1.0
    direction: int = 1

    def velocity(self, wheel_radps: float) -> float:
        return self.direction * self.gear_ratio * wheel_radps

    def wheel_velocity(self, joint_radps: float) -> float:
        return self.direction * joint_radps / self.gear_ratio

    def effort(self, wheel_nm: float) -> float:
        return self.direction * wheel_nm / self.gear_ratio

    def wheel_torque(self, joint_nm: float) -> float:
        return self.direction * joint_nm * self.gear_ratio


def seconds_to_ns(t_s: float) -> int:
    return int(round(t_s * NS))


def ns_to_seconds(ns: int) -> float:
    return ns / NS  # correctly rounded (true division of exact integers)


def split_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a ``builtin_interfaces/Time``."""
    return ns // NS, ns % NS


def yaw_quaternion(theta_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``theta_rad`` about z."""
    h = 0.5 * theta_rad
    return 0.0, 0.0, math.sin(h), math.cos(h)


def yaw_of(z: float, w: float, previous_rad: float) -> float:
    """The heading of a yaw quaternion, unwrapped to the branch nearest ``previous_rad``."""
    th = 2.0 * math.atan2(z, w)
    return th + TWO_PI * round((previous_rad - th) / TWO_PI)


def command_array(order: tuple[str, ...], left: Joint, right: Joint, tau_left_nm: float,
                  tau_right_nm: float) -> list[float]:
    """The effort controller's array: joint efforts in the controller's joint order."""
    eff = {left.name: left.effort(tau_left_nm), right.name: right.effort(tau_right_nm)}
    return [eff[n] for n in order]


def torques_of(data, order: tuple[str, ...], left: Joint, right: Joint) -> tuple[float, float]:
    """Back from the controller's array to the paper's (tau_left, tau_right)."""
    i, j = order.index(left.name), order.index(right.name)
    return left.wheel_torque(data[i]), right.wheel_torque(data[j])
