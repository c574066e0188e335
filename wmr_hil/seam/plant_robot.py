"""The robot the plant really is, where it differs from the controllers' robot file
(a scenario's ``[plant_robot]``, ``--plant-robot FILE``: issue 24's calibration and
model mismatch as configuration).

Two parts, so that every plant can be given a mismatch:

- the fields of :class:`~wmr_hil.control.params.RobotParams` other than the wheel radius
  (mass, inertia, track, friction, motor lag, torque limit) are handed to the plant as its
  robot: the reference plant and the bus nodes take the robot whole, an FMU only through
  the robot fields its mapping sets (any other differing field is refused, exit 2);
- the wheel radii, one per wheel, are realised at the seam by :class:`WheelRadii`, on any
  link: the plant runs at the robot file's radius ``r``, and wheel i of radius ``r_i``
  gets the torque ``tau_i r / r_i`` (so the force on the ground is ``tau_i / r_i``) and
  reports the speed ``w_i r / r_i`` (the true speed of a wheel of radius ``r_i`` rolling
  as the plant's does). For the rigid-body model (eq. 9-10) that is exactly a plant with
  those wheels. Friction and motor lag act at the plant's wheels of radius ``r``: with a
  radius error ``e`` the viscous friction force differs by about ``2 e`` (4 % of the
  friction for a 2 % radius error), a second-order effect, said here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from wmr_hil.control.params import RobotParams
from wmr_hil.control.signals import Measurement
from wmr_hil.seam.link import Link


@dataclass(frozen=True)
class PlantRobot:
    """The plant's robot: ``robot`` (its wheel radius the model's) and each wheel's radius."""

    robot: RobotParams
    wheel_radius_left_m: float
    wheel_radius_right_m: float

    @classmethod
    def of(cls, model: RobotParams, base: RobotParams | None = None,
           **given: Any) -> "PlantRobot":
        """From the controllers' robot ``model``, a robot file ``base`` to start from (default:
        the model) and the fields ``given`` (None: unset)."""
        given = {k: v for k, v in given.items() if v is not None}
        rl = given.pop("wheel_radius_left_m", None)
        rr = given.pop("wheel_radius_right_m", None)
        robot = replace(base if base is not None else model, **given)
        r = robot.wheel_radius_m
        # the plant runs at the model's radius: the wheels' own radii are WheelRadii's
        return cls(replace(robot, wheel_radius_m=model.wheel_radius_m),
                   r if rl is None else rl, r if rr is None else rr)

    def scales(self, model: RobotParams) -> tuple[float, float] | None:
        """(r_left / r, r_right / r) against the model's radius; None: both the model's."""
        r = model.wheel_radius_m
        if self.wheel_radius_left_m == r and self.wheel_radius_right_m == r:
            return None
        return self.wheel_radius_left_m / r, self.wheel_radius_right_m / r

    def differences(self, model: RobotParams) -> dict[str, tuple[float, float]]:
        """The fields where the plant differs from the model: name -> (model, plant)."""
        out = {f.name: (getattr(model, f.name), getattr(self.robot, f.name))
               for f in fields(RobotParams)
               if getattr(model, f.name) != getattr(self.robot, f.name)}
        for side in ("left", "right"):
            v = getattr(self, f"wheel_radius_{side}_m")
            if v != model.wheel_radius_m:
                out[f"wheel_radius_{side}_m"] = (model.wheel_radius_m, v)
        return out

    def as_dict(self, model: RobotParams) -> dict[str, Any]:
        return {"robot": {f.name: getattr(self.robot, f.name) for f in fields(RobotParams)},
                "wheel_radius_left_m": self.wheel_radius_left_m,
                "wheel_radius_right_m": self.wheel_radius_right_m,
                "differs_from_model": {k: {"model": a, "plant": b}
                                       for k, (a, b) in self.differences(model).items()}}


class WheelRadii(Link):
    """A link whose plant has wheels of other radii than its own (see the module text):
    torques in scaled by ``r / r_i``, wheel speeds out by ``r / r_i``. Everything else is
    the inner link's."""

    def __init__(self, inner: Link, scale_left: float, scale_right: float):
        self.inner = inner
        self.kl, self.kr = scale_left, scale_right
        self.name = inner.name
        self.time_mode = inner.time_mode
        self.plant_channels = inner.plant_channels
        self.rigid_body = inner.rigid_body

    def _out(self, m: Measurement) -> Measurement:
        return m._replace(wheel_left_radps=m.wheel_left_radps / self.kl,
                          wheel_right_radps=m.wheel_right_radps / self.kr)

    def start(self) -> Measurement:
        return self._out(self.inner.start())

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        return self._out(self.inner.exchange(tau_left_nm / self.kl, tau_right_nm / self.kr,
                                             dt_s))

    def set_plant_input(self, channel: str, value: float) -> None:
        self.inner.set_plant_input(channel, value)

    def plant_input_setter(self, channel: str):
        return self.inner.plant_input_setter(channel)

    def parameters(self) -> Any:
        return self.inner.parameters()

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "wheel_radius_scale": [self.kl, self.kr]}

    def robot_fields(self) -> frozenset[str]:
        return self.inner.robot_fields()

    def channel_detail(self, channel: str) -> str:
        return self.inner.channel_detail(channel)

    def channel_fix(self, channel: str) -> str:
        return self.inner.channel_fix(channel)

    def command_zero(self) -> None:
        self.inner.command_zero()

    def _shutdown(self) -> None:
        self.inner.shutdown()

    def close(self) -> None:
        self.inner.close()

    def __getattr__(self, name: str) -> Any:  # a link's own extras (counters, node info)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
