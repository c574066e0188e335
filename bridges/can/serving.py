"""The lifecycle every simulated CAN peer that serves the bus on its own thread shares:
the wmr drive node (:class:`~.wmr.node.CanDriveNode`) and the real-drive bench
(:class:`~.bench.SimBench`)."""

from __future__ import annotations

import threading


class ServesOnThread:
    """``start_thread`` / ``request_stop`` / ``stop`` / ``_close``. The class provides
    ``serve()``, ``THREAD_NAME`` and the attributes ``_stop`` (a ``threading.Event``),
    ``_thread``, ``_closed``, ``plant``, ``bus`` and ``_own_bus``."""

    THREAD_NAME = "can-sim"

    def start_thread(self):
        self._thread = threading.Thread(target=self.serve, name=self.THREAD_NAME, daemon=True)
        self._thread.start()
        return self

    def request_stop(self) -> None:
        self._stop.set()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop serving (joins the thread), release the plant and the bus. Safe twice."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        self._close()

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.plant.shutdown()
        finally:
            if self._own_bus:
                self.bus.shutdown()
