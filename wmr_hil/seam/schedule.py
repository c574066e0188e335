"""Scheduled values for plant-side channels (the paper's faults, the mass/inertia profile).

A :class:`ScheduledChannel` is active on ``[start_s, end_s)`` and gives its profile's value
there, ``0`` outside. Profiles are functions of absolute time ``t`` (the paper's
Delta_v = 0.25 v sin(t) uses sin(t), not sin(t - onset)):

- ``step``    : ``value``
- ``ramp``    : from 0 at ``start_s`` rising at ``slope_per_s``, optionally capped at ``value``
- ``sinusoid``: ``offset + amplitude sin(omega_radps t + phase_rad)``
- any of them with ``ramp_in_s > 0``: an incipient fault, the value scaled by
  ``min(1, (t - start_s) / ramp_in_s)`` (e.g. a velocity loss rising over 2 s)
- ``v_proportional_sinusoid``: the paper's Delta_v = 0.25 v sin(t): on a loss-fraction
  channel (``v_loss_frac``, ``omega_loss_frac``) the fraction is the sinusoid, so the
  loss itself is proportional to the velocity (eq. 11); evaluated as ``sinusoid``
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True, slots=True, kw_only=True)
class Magnitude:
    """A magnitude profile's parameters, declared once: a :class:`ScheduledChannel`, a fault
    (:class:`~wmr_hil.seam.faultspec.FaultSpec`) and a scenario's ``[[faults]]`` entry
    (:class:`~wmr_hil.config.models.FaultEntry`, its fields made from these) carry them.
    Keyword-only (after each class's own positional fields)."""

    value: float = 0.0
    slope_per_s: float = 0.0
    offset: float = 0.0
    amplitude: float = 0.0
    omega_radps: float = 0.0
    phase_rad: float = 0.0
    #: incipient fault: the profile's value times min(1, (t - start_s) / ramp_in_s)
    ramp_in_s: float = 0.0


@dataclass(frozen=True, slots=True)
class ScheduledChannel(Magnitude):
    channel: str
    profile: str
    start_s: float = 0.0
    end_s: float = math.inf

    def value_at(self, t: float) -> float:
        if self.ramp_in_s > 0.0 and self.start_s <= t < self.end_s:
            return self._value(t) * min(1.0, (t - self.start_s) / self.ramp_in_s)
        return self._value(t)

    def _value(self, t: float) -> float:
        if not (self.start_s <= t < self.end_s):
            return 0.0
        p = self.profile
        if p == "step":
            return self.value
        if p in ("sinusoid", "v_proportional_sinusoid"):
            return self.offset + self.amplitude * math.sin(self.omega_radps * t + self.phase_rad)
        if p == "ramp":
            y = self.slope_per_s * (t - self.start_s)
            if self.value != 0.0:
                y = min(y, self.value) if self.value > 0 else max(y, self.value)
            return y
        raise ValueError(f"profile: unknown '{p}'")

    def compile(self):
        """The same as :meth:`value_at`, as a closure with the profile resolved (hot path)."""
        a, b = self.start_s, self.end_s
        sin = math.sin
        if self.ramp_in_s > 0.0:
            return self.value_at
        if self.profile == "step":
            v = self.value
            return lambda t: v if a <= t < b else 0.0
        if self.profile in ("sinusoid", "v_proportional_sinusoid"):
            off, amp, w, ph = self.offset, self.amplitude, self.omega_radps, self.phase_rad
            return lambda t: off + amp * sin(w * t + ph) if a <= t < b else 0.0
        return self.value_at


#: the magnitude profile's fields (the window, the profile, :class:`Magnitude`): a fault
#: (``FaultSpec``) and a scenario's ``[[faults]]`` entry carry the same names
PROFILE_FIELDS: tuple[str, ...] = ("profile", "start_s", "end_s") + tuple(f.name for f in fields(Magnitude))


class Schedule:
    """Scheduled plant channels; several entries on one channel add up. The loop turns a
    schedule into plant faults of the fault layer (:func:`wmr_hil.run.loop.as_fault_layer`)."""

    def __init__(self, entries: list[ScheduledChannel]):
        self.entries = list(entries)
        self.channels = sorted({e.channel for e in self.entries})
