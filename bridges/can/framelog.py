"""The frame log: every frame of a link, both ways, to a python-can writer (.blf .asc .log)."""

from __future__ import annotations

import copy
import threading
import time
from pathlib import Path
from typing import Any

import can

from wmr_hil.exceptions import LinkConfigError

class _FrameLog:
    """Every frame, both ways, through a python-can writer chosen by suffix (.blf .asc .log)."""

    SUFFIXES = (".blf", ".asc", ".log")

    def __init__(self, path: str | Path, channel: Any):
        p = Path(path)
        if p.suffix.lower() not in self.SUFFIXES:
            raise LinkConfigError(
                f"log_file: must end in {', '.join(self.SUFFIXES)}, got {str(path)!r}")
        try:
            self.writer = can.Logger(str(p))
        except Exception as exc:
            raise LinkConfigError(f"log_file: cannot open {str(path)!r}: {exc}") from exc
        if p.suffix.lower() == ".blf":
            # BLF stores a 16-bit channel number, which python-can takes from the channel
            # name's trailing digits ('test-<uuid>' may end in a huge one): number it 1
            from can.util import channel2int
            n = channel2int(channel)
            channel = n if n is not None and 0 <= n <= 0xFFFF else 1
        self.channel = channel
        self.lock = threading.Lock()
        #: the latest timestamp written: the log's time never goes backwards
        self.last_ts = 0.0
        #: frames whose own stamp was before one already written (logged at that one's time)
        self.reordered = 0

    def tx(self, msg: can.Message) -> None:
        msg.is_rx = False
        msg.channel = self.channel
        with self.lock:
            msg.timestamp = max(time.time(), self.last_ts)
            self.last_ts = msg.timestamp
            self.writer.on_message_received(msg)

    def rx(self, msg: can.Message) -> None:
        """A received frame, at its receive time. A sender thread may stamp a frame and be
        preempted before it is queued (the virtual bus), so stamps can arrive out of order:
        such a frame is logged at the latest time written (a copy; the profile sees its
        own stamp)."""
        msg.channel = self.channel
        with self.lock:
            if msg.timestamp < self.last_ts:
                self.reordered += 1
                msg = copy.copy(msg)
                msg.timestamp = self.last_ts
            else:
                self.last_ts = msg.timestamp
            self.writer.on_message_received(msg)

    def close(self) -> None:
        with self.lock:
            self.writer.stop()
