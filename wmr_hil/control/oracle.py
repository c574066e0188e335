"""The truth, for the ``oracle`` controller only.

A :class:`TruthHandle` is made by the runner from the run's fault layer (anything with
``t``, ``injected``, ``actuator_truth()``, ``sensor_truth()`` and ``sensors``: this module
imports nothing of the seam) and handed to the
oracle's constructor, and to nothing else: no other controller has a parameter, an
attribute or a module-level path that leads to it (tests/test_oracle.py walks their
object graphs). Through it the oracle reads, at the tick's time, what the fault layer is
injecting (the plant channels: velocity-loss fractions, mass and inertia changes; the
actuator faults' loss of effectiveness and bias; the sensor faults' bias and drift), the
sensor model's gyro bias, and the plant's true parameters (friction, motor lag).
"""

from __future__ import annotations

from typing import Any


class TruthHandle:
    """Read-only view of a fault layer's truth at the current tick."""

    __slots__ = ("_layer", "robot")

    def __init__(self, layer: Any, plant_robot: Any):
        self._layer = layer
        #: the plant's own parameters (the controllers only know their nominal model)
        self.robot = plant_robot

    @property
    def t(self) -> float:
        return self._layer.t

    def plant(self, channel: str) -> float:
        """The value the layer drives a plant channel with now (0 if none)."""
        return self._layer.injected.get(channel, 0.0)

    def actuator(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((effectiveness left, right), (bias left, right) N m) of the active actuator
        faults at this tick (stuck, saturation and dropout are not invertible)."""
        return self._layer.actuator_truth()

    def sensor_bias(self) -> dict[str, float]:
        """Additive sensor faults (bias, drift) active now, per measurement field."""
        return self._layer.sensor_truth()

    @property
    def gyro_bias_radps(self) -> float:
        sm = self._layer.sensors
        if sm is None or sm.spec.gyro is None:
            return 0.0
        return sm.spec.gyro.bias_radps
