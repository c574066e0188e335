"""Robot parameters (Table 1) and the initial state. Units in names."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class RobotParams:
    """Table 1 of the paper."""

    mass_kg: float = 15.0
    inertia_kgm2: float = 2.5
    wheel_radius_m: float = 0.1
    #: R: half the distance between the two driven wheels
    half_track_m: float = 0.5
    #: per-wheel torque limit; the paper gives none (a setting, see docs/paper.md)
    tau_max_nm: float = 20.0
    #: not in the paper (0 = Table 1's frictionless robot; configs/robot_realistic.toml):
    #: viscous friction per wheel [N m per rad/s of wheel speed]
    wheel_viscous_friction_nms: float = 0.0
    #: Coulomb friction per wheel [N m], with the smooth sign w / sqrt(w^2 + w_s^2)
    wheel_coulomb_friction_nm: float = 0.0
    #: w_s of that smooth sign [rad/s of wheel speed] (must be > 0)
    coulomb_smoothing_radps: float = 0.05
    #: first-order lag of each motor's torque behind its command [s] (0 = none)
    motor_time_constant_s: float = 0.0

    @property
    def frictionless(self) -> bool:
        """No friction and no motor lag: Table 1's rigid-body model exactly (eq. 9-10)."""
        return (self.wheel_viscous_friction_nms == 0.0 and self.wheel_coulomb_friction_nm == 0.0
                and self.motor_time_constant_s == 0.0)


@dataclass(frozen=True, slots=True)
class InitialState:
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_mps: float = 0.0
    omega_radps: float = 0.0
