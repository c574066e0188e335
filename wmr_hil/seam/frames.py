"""Bus faults at the bus interface, as the fault layer hands them to a link.

The fault layer (:mod:`wmr_hil.seam.faults`) decides *which* bus faults a run has and
*when*; a link whose transport has frames (CAN) may offer to apply them to the frames
themselves. What crosses this seam is public and small:

- :class:`FrameFaultSpec`: one frame-level fault (loss, burst loss, delay, reordering,
  corruption) for one direction, frozen; :meth:`FrameFaultSpec.start` gives the running
  state a bus wrapper decides frames with (:class:`FrameFault`, seeded from the spec);
- :class:`FrameFaultCapable`: a link that applies frame faults (``install_frame_faults``,
  ``set_fault_time``);
- :class:`BusFaultCapable`: a link with bus-level faults (``error_frame``, ``bus_off``:
  ``install_bus_faults``, ``trigger_bus_fault``).

A link offers a capability by having the methods (the protocols are
``runtime_checkable``); the fault layer asks with ``isinstance``, never with ``hasattr``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Literal, Mapping, Protocol, Sequence, runtime_checkable

#: the frame-level kinds (sample-level elsewhere: wmr_hil.seam.faults.BUS_KINDS)
FRAME_KINDS = ("loss", "burst_loss", "delay", "reorder", "corruption")
#: the bus-level kinds (FMI-LS-BUS CAN operations: Bus Error, Status bus-off)
BUS_LEVEL_KINDS = ("error_frame", "bus_off")


@dataclass(frozen=True)
class FrameFaultSpec:
    """One frame-level fault for one direction of a bus.

    ``kind``: one of :data:`FRAME_KINDS`; ``direction``: ``"rx"`` (frames the link
    receives) or ``"tx"`` (frames it sends); active while ``start_s <= t < end_s`` in the
    loop's time (``set_fault_time``). ``probability``: per frame (loss, burst_loss,
    corruption, reorder); ``burst_length``: frames lost in a row once a loss starts;
    ``delay_s``: how late a delayed frame arrives or leaves. ``seed``: the fault's seed;
    each direction draws from its own stream (``seed * 2 + 1`` received, ``seed * 2``
    sent), so the same seed gives the same frames lost.
    """

    kind: str
    direction: Literal["rx", "tx"]
    start_s: float = 0.0
    end_s: float = math.inf
    probability: float = 0.0
    burst_length: int = 1
    delay_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FRAME_KINDS:
            raise ValueError(f"frame fault kind: '{self.kind}' is not one of {', '.join(FRAME_KINDS)}")
        if self.direction not in ("rx", "tx"):
            raise ValueError(f"frame fault direction: must be 'rx' or 'tx', got {self.direction!r}")

    @property
    def stream(self) -> int:
        """Which of the fault's two random streams this direction draws from."""
        return 1 if self.direction == "rx" else 0

    def start(self) -> "FrameFault":
        """A fresh running state (its own random stream) for a bus wrapper."""
        return FrameFault(self)


def burst_lost(f: "FrameFault | object") -> bool:
    """One loss decision: random with probability ``p``, or in bursts of the spec's
    ``burst_length`` (``f``: anything with ``kind``, ``spec``, ``p``, ``rng``,
    ``burst_left``; the fault layer's sample-level faults decide the same way)."""
    if f.kind == "burst_loss" or f.spec.burst_length > 1:  # type: ignore[attr-defined]
        if f.burst_left > 0:  # type: ignore[attr-defined]
            f.burst_left -= 1  # type: ignore[attr-defined]
            return True
        if f.rng.random() < f.p:  # type: ignore[attr-defined]
            f.burst_left = f.spec.burst_length - 1  # type: ignore[attr-defined]
            return True
        return False
    return f.rng.random() < f.p  # type: ignore[attr-defined]


class FrameFault:
    """A :class:`FrameFaultSpec` running on a bus: its window ``[a, b)``, its random
    stream and its burst state. :meth:`lost` decides one frame."""

    __slots__ = ("spec", "kind", "a", "b", "p", "rng", "burst_left")

    def __init__(self, spec: FrameFaultSpec):
        self.spec = spec
        self.kind = spec.kind
        self.a, self.b = spec.start_s, spec.end_s
        self.p = spec.probability
        self.rng = random.Random(spec.seed * 2 + spec.stream)
        self.burst_left = 0

    def active(self, t_s: float) -> bool:
        return self.a <= t_s < self.b

    lost = burst_lost


@runtime_checkable
class FrameFaultCapable(Protocol):
    """A link that applies frame-level faults on its own bus (wall-clock runs)."""

    def install_frame_faults(self, rx: Sequence[FrameFaultSpec],
                             tx: Sequence[FrameFaultSpec]) -> Mapping[str, int]:
        """Apply these faults to the frames received (``rx``) and sent (``tx``) from now
        on; returns the live counts of what they did (``rx_loss``, ``tx_delay``...),
        which the fault layer reads, also after the link is shut down."""
        ...

    def set_fault_time(self, t_s: float) -> None:
        """The loop's time, against which the faults' windows are read."""
        ...


@runtime_checkable
class BusFaultCapable(Protocol):
    """A link with bus-level faults (:data:`BUS_LEVEL_KINDS`: CAN error frames, bus-off)."""

    def install_bus_faults(self, kinds: Sequence[str]) -> None:
        """Ready the bus for these kinds (called once, before the run)."""
        ...

    def trigger_bus_fault(self, kind: str) -> None:
        """Make one happen now."""
        ...
