"""Plant links that fail on purpose, for the campaign tests' failure campaign.

Installed for the test's worker processes as a third-party link plugin (the
``wmr_hil.link`` entry-point group, through a ``.dist-info`` folder on their path), just
as a user's own plant would be:

- ``test_raise``: raises a RuntimeError at its 100th exchange (a bug in a plant model);
- ``test_segfault``: dereferences a NULL pointer at its 100th exchange, which kills the
  worker process with SIGSEGV (a crashing FMU);
- ``test_slow``: sleeps ``SLOW_S`` in every exchange (a plant slower than its limit);
- ``test_hang``: at its 100th exchange sleeps ``HANG_S`` without returning (a plant that
  hangs inside its own code, where the loop cannot stop it).
"""

from __future__ import annotations

import ctypes
import time

from wmr_hil.seam.reference import ReferencePlantLink

FAIL_AT_TICK = 100
SLOW_S = 0.002
HANG_S = 600.0


class _Failing(ReferencePlantLink):
    def start(self):
        self._n = 0
        return super().start()

    def exchange(self, tau_left_nm, tau_right_nm, dt_s):
        self._n += 1
        if self._n == FAIL_AT_TICK:
            self.fail()
        return super().exchange(tau_left_nm, tau_right_nm, dt_s)


class RaisingLink(_Failing):
    name = "test_raise"

    def fail(self):
        raise RuntimeError(f"test plant raised at exchange {self._n}")


class SegfaultLink(_Failing):
    name = "test_segfault"

    def fail(self):
        ctypes.string_at(0)  # SIGSEGV: the process dies here


class SlowLink(ReferencePlantLink):
    name = "test_slow"

    def exchange(self, tau_left_nm, tau_right_nm, dt_s):
        time.sleep(SLOW_S)
        return super().exchange(tau_left_nm, tau_right_nm, dt_s)


class HangLink(_Failing):
    name = "test_hang"

    def fail(self):
        time.sleep(HANG_S)


ENTRY_POINTS = """[wmr_hil.link]
test_raise = campaign_plants:RaisingLink
test_segfault = campaign_plants:SegfaultLink
test_slow = campaign_plants:SlowLink
test_hang = campaign_plants:HangLink
"""


def install(folder):
    """Make ``folder`` an importable home of these links (add it to sys.path/PYTHONPATH)."""
    import shutil
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(Path(__file__), folder / "campaign_plants.py")
    info = folder / "wmr_hil_test_plants-0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: wmr-hil-test-plants\nVersion: 0\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return folder
