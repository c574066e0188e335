"""The faults a scenario declares, before they run: their channels and kinds, the
declared fault (:class:`FaultSpec`, its magnitude profile a
:class:`~wmr_hil.seam.schedule.ScheduledChannel`), its checks, and the fault compiled for
the tick (window, magnitude closure, seeded RNG, held state) that the fault layer
(:mod:`wmr_hil.seam.faults`, the link wrapper) applies.
"""

from __future__ import annotations

import collections
import math
import random
from dataclasses import KW_ONLY, dataclass
from typing import Any

from wmr_hil.control.signals import PLANT_CHANNELS, Measurement
from wmr_hil.seam.frames import FrameFaultSpec, burst_lost
from wmr_hil.seam.schedule import PROFILE_FIELDS, Magnitude, ScheduledChannel

ACTUATOR_CHANNELS = ("tau_left", "tau_right")
ACTUATOR_KINDS = ("loss_of_effectiveness", "bias", "stuck", "saturation", "dropout")
SENSOR_SIGNALS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps",
                  "wheel_left_radps", "wheel_right_radps")
SENSOR_GROUPS = {"pose": ("x_m", "y_m", "theta_rad"),
                 "encoders": ("wheel_left_radps", "wheel_right_radps")}
SENSOR_CHANNELS = SENSOR_SIGNALS + tuple(SENSOR_GROUPS)
SENSOR_KINDS = ("bias", "drift", "noise", "stuck", "delay", "dropout", "nan")
BUS_CHANNEL = "bus"
#: sample-level bus faults (every link) and frame-level ones (CAN only; the FMI-LS-BUS
#: CAN operations' vocabulary: Bus Error -> error_frame, Status bus-off -> bus_off)
BUS_KINDS = ("loss", "burst_loss", "delay", "reorder", "corruption")
CAN_BUS_KINDS = ("error_frame", "bus_off")
PLANT_KIND = "plant"

_IDX = {name: i for i, name in enumerate(Measurement._fields)}


@dataclass(frozen=True)
class FaultSpec(Magnitude):
    """One fault as the scenario declares it: channel, kind, window and profile (positional
    or by keyword), the magnitude (:class:`~wmr_hil.seam.schedule.Magnitude`: value, ...,
    ramp_in_s, the incipient fault's rise from start_s) and the rest by keyword."""

    channel: str
    kind: str = PLANT_KIND
    start_s: float = 0.0
    end_s: float = math.inf
    profile: str = "step"
    _: KW_ONLY
    probability: float = 0.0
    burst_length: int = 1
    delay_s: float = 0.0
    seed: int = 0
    where: str = "faults"  # where it was declared (for messages)

    @property
    def category(self) -> str:
        if self.channel in PLANT_CHANNELS:
            return "plant"
        if self.channel in ACTUATOR_CHANNELS:
            return "actuator"
        if self.channel in SENSOR_CHANNELS:
            return "sensor"
        if self.channel == BUS_CHANNEL:
            return "bus"
        return "?"

    def magnitude(self) -> ScheduledChannel:
        return ScheduledChannel(self.channel, **{n: getattr(self, n) for n in PROFILE_FIELDS})


def check_spec(f: FaultSpec) -> list[str]:
    """Problems with one fault (kind valid for its channel, parameters in range)."""
    w = f.where
    cat = f.category
    kinds = {"plant": (PLANT_KIND,), "actuator": ACTUATOR_KINDS, "sensor": SENSOR_KINDS,
             "bus": BUS_KINDS + CAN_BUS_KINDS}.get(cat)
    if kinds is None:
        every = PLANT_CHANNELS + ACTUATOR_CHANNELS + SENSOR_CHANNELS + (BUS_CHANNEL,)
        return [f"{w}.channel: unknown '{f.channel}'; expected one of {', '.join(every)}"]
    probs = []
    if f.kind not in kinds:
        probs.append(f"{w}.kind: '{f.kind}' does not apply to {cat} channel '{f.channel}'; "
                     f"expected one of {', '.join(kinds)}")
    if f.kind in ("dropout", "loss", "reorder", "corruption", "burst_loss") and not (0 < f.probability <= 1):
        probs.append(f"{w}.probability: must be in (0, 1] for kind '{f.kind}', got {f.probability}")
    if f.kind == "burst_loss" and f.burst_length < 1:
        probs.append(f"{w}.burst_length: must be >= 1, got {f.burst_length}")
    if f.kind == "delay" and not f.delay_s > 0:
        probs.append(f"{w}.delay_s: must be > 0 for kind 'delay', got {f.delay_s}")
    if f.profile == "v_proportional_sinusoid" and f.channel not in ("v_loss_frac", "omega_loss_frac"):
        probs.append(f"{w}.profile: 'v_proportional_sinusoid' applies to the loss-fraction "
                     f"channels v_loss_frac, omega_loss_frac (Delta = fraction x velocity), "
                     f"not to '{f.channel}'")
    if f.end_s <= f.start_s:
        probs.append(f"{w}.end_s: must be > start_s ({f.start_s}), got {f.end_s}")
    if f.channel in ("v_loss_frac", "omega_loss_frac"):
        probs += _loss_fraction_problems(f)
    return probs


def _loss_fraction_problems(f: FaultSpec) -> list[str]:
    """A loss fraction (eq. 11: Δ = fraction x velocity) lies in [0, 1) for a step or a
    ramp; a sinusoid's (offset ± amplitude, its sign alternating as case 2's Δv) in (-1, 1)."""
    w = f.where
    if f.profile == "step" and not 0.0 <= f.value < 1.0:
        return [f"{w}.value: a loss fraction of {f.channel} must be in [0, 1), got {f.value}"]
    if f.profile == "ramp":
        if f.value != 0.0 and not 0.0 <= f.value < 1.0:
            return [f"{w}.value: a loss fraction's ramp limit must be in [0, 1), got {f.value}"]
        if f.value == 0.0 and (f.slope_per_s < 0 or (math.isfinite(f.end_s) and
                                                     f.slope_per_s * (f.end_s - f.start_s) >= 1.0)):
            return [f"{w}.slope_per_s: the loss fraction of {f.channel} must stay in [0, 1) over "
                    f"[start_s, end_s), got slope {f.slope_per_s} over {f.end_s - f.start_s} s"]
    if f.profile in ("sinusoid", "v_proportional_sinusoid") and not abs(f.offset) + abs(f.amplitude) < 1.0:
        return [f"{w}.amplitude: a loss fraction of {f.channel} must stay in (-1, 1): "
                f"|offset| + |amplitude| < 1, got offset {f.offset}, amplitude {f.amplitude}"]
    return []


class _Active:
    """A fault compiled for the tick: window, magnitude closure, its own RNG and state."""

    __slots__ = ("spec", "a", "b", "mag", "rng", "held", "burst_left", "queue", "queue_in",
                 "n", "kind", "idx", "p", "count")

    def __init__(self, spec: FaultSpec, dt_s: float, stream: int = 0):
        self.spec = spec
        self.kind = spec.kind
        self.a, self.b = spec.start_s, spec.end_s
        self.mag = spec.magnitude().compile()
        self.rng = random.Random(spec.seed * 2 + stream)
        self.held: Any = None
        self.burst_left = 0
        self.n = max(1, round(spec.delay_s / dt_s)) if spec.kind == "delay" else 0
        self.queue: collections.deque = collections.deque()     # commands (out)
        self.queue_in: collections.deque = collections.deque()  # measurements (in)
        self.p = spec.probability
        self.count = 0
        ch = spec.channel
        if ch in SENSOR_GROUPS:
            self.idx = tuple(_IDX[s] for s in SENSOR_GROUPS[ch])
        elif ch in _IDX:
            self.idx = (_IDX[ch],)
        elif ch in ACTUATOR_CHANNELS:
            self.idx = (ACTUATOR_CHANNELS.index(ch),)
        else:
            self.idx = ()

    #: per-tick loss decision (random, or in bursts), as a bus decides per frame
    lost = burst_lost


def frame_fault(f: FaultSpec, direction: str) -> FrameFaultSpec:
    """A bus fault of the scenario as the public frame-fault spec a link applies."""
    return FrameFaultSpec(f.kind, direction, f.start_s, f.end_s, f.probability,  # type: ignore[arg-type]
                          f.burst_length, f.delay_s, f.seed)


def _summed(fns: list) -> Any:
    """Several schedule entries on one channel: their values added in order, from 0.0."""
    def value(t: float) -> float:
        v = 0.0
        for fn in fns:
            v += fn(t)
        return v
    return value
