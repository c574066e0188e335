"""Two senders under one feedback id on the real-drive profiles (issue 13).

CAN has no sender authentication: a frame's identifier says what it is, not who sent it.
The ``wmr`` profile's feedback carries a cycle counter, so a twin shows as a counter that
arrives again (``wmr/profile.py``). CiA 402 TPDOs and ODrive's Get_Encoder_Estimates carry
none, but each is the answer to something this host does or knows, so the number of them
that can be *explained* is known:

- CiA 402, TPDOs of transmission type 1: one per SYNC, per COB-ID. Each SYNC the link sends
  grants one frame of each TPDO id.
- ODrive in lockstep (the simulated axes, one answer per torque pair): each pair sent grants
  one Get_Encoder_Estimates per axis.
- ODrive on the wall clock: the axes send on their own clock every ``odrive.encoder_rate_ms``;
  time grants frames at that rate with a 25 % margin (a drive's clock, the bus and this host
  jitter; a twin doubles the rate).

A frame nothing explains (a *surplus*) is counted (``duplicate``) and not used. Data unlike
every one of the id's :data:`RECENT` last explained frames is a bus fault at once (a second
node that is not a copy: CAN's own double reception repeats a frame bit for bit). A frame
stamped before the latest stimulus was sent (``grant(ts)``) is explained only by the grants
before it, so a copy answering the same SYNC stays a copy even when it is read after the
next one. Which of two frames under one id is the extra one cannot be told on CAN: a copy
stamped after the next stimulus is explained by it, the genuine answer then becomes the
surplus, with other data, and the twin is reported as other data. Identical surpluses are a bus fault
from :data:`TWIN_LIMIT` within :data:`TWIN_WINDOW` cycles, as for ``wmr``. The
grants saturate at ``cap``: frames late by up to ``cap`` cycles (a stalled host or drive, a
lost frame) are still explained; a twin that answers every stimulus drains them and is
found within about ``cap`` cycles (lockstep: ``cap`` 2, so within the first cycles).

On the wall clock a CiA 402 drive (or the thread of a simulated one on a loaded host) that
falls behind answers the SYNCs it missed in a burst: each is still the expected node's
answer to a SYNC this host sent, so the grants reach over :data:`LATE_HORIZON_S` of cycles
(:func:`wall_cap`) and such a burst is lateness; how late a plant may be is the loop's
plant-lag supervision, which stops the run naming the lag long before the horizon.
"""

from __future__ import annotations

import math
from typing import Any

#: identical repeats of an accepted feedback frame tolerated within TWIN_WINDOW cycles
#: (CAN's own double reception, an error in the last bit of EOF, gives one now and then;
#: a second node answering the same SYNC gives three every cycle); every profile's
TWIN_LIMIT, TWIN_WINDOW = 3, 64

#: wall clock: time grants frames this much faster than the configured rate
RATE_MARGIN = 1.25
#: a surplus equal to one of this many last explained frames of its id is a repeat (a copy
#: may arrive after the next genuine answer)
RECENT = 8
#: wall clock, SYNC-driven feedback: answers late by up to this long (or by the link's
#: response timeout, if longer) are explained; a plant lagging more is the loop's
#: plant-lag stop (``run_loop(max_plant_lag_s=)``, default well below this) first
LATE_HORIZON_S = 2.0


def wall_cap(dt_s: float, response_timeout_s: float = 0.0) -> int:
    """The grants' cap on the wall clock for SYNC-driven feedback: every cycle of the late
    horizon, and never fewer than :data:`TWIN_WINDOW`."""
    return max(TWIN_WINDOW, int(math.ceil(max(LATE_HORIZON_S, response_timeout_s) / dt_s)) + 1)


class FeedbackBudget:
    """Per feedback id: frames explained by this host's stimuli (or the configured rate)."""

    __slots__ = ("link", "names", "cap", "rate_hz", "cause", "_tok", "_prev", "_last", "_ts",
                 "_twins", "_n", "_grant_ts")

    def __init__(self, link: Any, names: dict[int, str], cap: int, cause: str,
                 rate_hz: float | None = None):
        self.link = link
        #: id -> what the frame is, for the message ("TPDO1 of cia402 drive left (node 1)")
        self.names = names
        self.cap = float(cap)
        #: what explains the frames, for the message ("one per SYNC")
        self.cause = cause
        #: wall clock (ODrive): frames per second the senders are configured for
        self.rate_hz = None if rate_hz is None else rate_hz * RATE_MARGIN
        self._tok: dict[int, float] = {}
        #: per id, the grants before the latest one (for frames stamped before it)
        self._prev: dict[int, float] = {}
        #: per id, the last RECENT explained frames' data (newest last)
        self._last: dict[int, list[bytes]] = {}
        self._ts: dict[int, float | None] = {}
        self._twins: list[int] = []
        self._n = 0
        self.reset()

    def reset(self) -> None:
        """The cyclic phase begins: nothing granted yet. Time-based: the full ``cap`` (the
        axes were sending before; a sender's own jitter, a step that took longer, brings
        two frames closer than the period now and then)."""
        first = self.cap if self.rate_hz is not None else 0.0
        self._tok = dict.fromkeys(self.names, first)
        self._prev = dict.fromkeys(self.names, first)
        self._grant_ts = float("-inf")
        self._last = {i: [] for i in self.names}
        self._ts = dict.fromkeys(self.names, None)
        self._twins = []
        self._n = 0

    def grant(self, ts: float) -> None:
        """One cycle about to be sent at ``ts`` (a SYNC, a torque pair; the frames' own time
        base, ``time.time()``): each id may answer once more. A frame stamped before ``ts``
        was on the bus before it, so only the grants before it explain that one (CAN's
        double reception, a late copy). On the wall clock with a rate, time grants instead;
        the cycle only counts for the window."""
        self._n += 1
        if self.rate_hz is not None:
            return
        self._grant_ts = ts
        tok, prev, cap = self._tok, self._prev, self.cap
        for i, t in tok.items():
            prev[i] = t
            t += 1.0
            tok[i] = t if t < cap else cap

    def admit(self, fid: int, data: bytes, ts: float) -> bool:
        """True: the frame is explained, use it. False: a surplus, counted and not used (a
        bus fault when it conflicts or repeats too often)."""
        t = self._tok[fid]
        if self.rate_hz is not None:
            last = self._ts[fid]
            self._ts[fid] = ts
            if last is not None and ts > last:
                t += (ts - last) * self.rate_hz
                if t > self.cap:
                    t = self.cap
        elif ts < self._grant_ts:  # on the bus before the latest stimulus
            p = self._prev[fid]
            if p >= 1.0:
                self._prev[fid] = p - 1.0
                self._tok[fid] = t - 1.0
                self._keep(fid, data)
                return True
            self._surplus(fid, data)
            return False
        if t >= 1.0:
            self._tok[fid] = t = t - 1.0
            if self._prev[fid] > t:
                self._prev[fid] = t
            self._keep(fid, data)
            return True
        self._tok[fid] = t
        self._surplus(fid, data)
        return False

    def _keep(self, fid: int, data: bytes) -> None:
        h = self._last[fid]
        h.append(data)
        if len(h) > RECENT:
            del h[0]

    def _surplus(self, fid: int, data: bytes) -> None:
        lk = self.link
        lk.count("duplicate")
        s = lk.settings
        where = f"{self.names[fid]} (id 0x{fid:03X}) on {s.interface} '{s.channel}'"
        recent = self._last[fid]
        d = bytes(data)
        if recent and all(d != bytes(x) for x in recent):
            last = recent[-1]
            lk.count("conflicting")
            lk.fail(f"can: bus fault: two senders of {where}: a frame beyond {self.cause} with "
                     f"other data than the last {len(recent)} explained (the last {bytes(last).hex()}, "
                     f"this one {d.hex()}); another node sends under this id (or another "
                     f"controller drives the bus); stopping the run")
            return
        tw = self._twins
        n = self._n
        tw.append(n)
        while tw and n - tw[0] >= TWIN_WINDOW:
            tw.pop(0)
        if len(tw) >= TWIN_LIMIT:
            lk.fail(f"can: bus fault: two senders of {where}: {len(tw)} identical frames beyond "
                     f"{self.cause} within {TWIN_WINDOW} cycles; another node sends under this id "
                     f"(or another controller drives the bus); stopping the run")
