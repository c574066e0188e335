"""Signals that cross the controller/plant seam. Units live in the names.

Wheel convention (the paper's, eq. 5 and 9): wheel 1 is called "left", and a positive
left-minus-right torque yaws the robot to *positive* heading:

    v     = r * (w_left + w_right) / 2
    omega = r * (w_left - w_right) / (2 R)

A plant of another make with the usual convention (right wheel faster turns left) is
mapped by its plant mapping file (swap the wheels), never by code.
"""

from __future__ import annotations

from typing import NamedTuple


class Measurement(NamedTuple):
    """What a plant reports at one instant.

    ``v_mps``/``omega_radps`` are the wheel-side body velocities (encoders, the states of
    eq. 9); the pose moves with the *real* velocities of eq. 11, which the wheels cannot
    see. That difference is what the fault observer estimates.
    """

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float
    wheel_left_radps: float
    wheel_right_radps: float


#: Plant-side channels (eq. 10, 11): exist only inside a plant that offers them.
#: ``v_loss_frac`` k_v gives v_real = (1 - k_v) v, i.e. Delta_v = k_v v (eq. 11);
#: likewise ``omega_loss_frac``. ``delta_mass_kg``/``delta_inertia_kgm2`` are the
#: Delta_m, Delta_I of eq. (10).
PLANT_CHANNELS: tuple[str, ...] = (
    "delta_mass_kg",
    "delta_inertia_kgm2",
    "v_loss_frac",
    "omega_loss_frac",
)
