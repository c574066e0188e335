"""The simulated robot as its own process: spawn (dies with us), wait for READY, stop by PID."""

from __future__ import annotations

import subprocess
import tempfile
import time
from typing import IO

from wmr_hil.run.procs import spawn, stderr_tail, stop as stop_child, wait_ready  # noqa: F401


def start_robot(cmd: list[str], env: dict[str, str], timeout_s: float
                ) -> tuple[subprocess.Popen, IO[bytes]]:
    """Start the robot process and wait (bounded) for its READY line."""
    err = tempfile.TemporaryFile()
    proc = spawn(cmd, "ros2 simulated robot", stdout=subprocess.PIPE, stderr=err, env=env)
    try:
        wait_ready(proc, "ros2: simulated robot", err, time.monotonic() + timeout_s, timeout_s)
    except BaseException:
        stop_child(proc, grace_s=0.5, term_s=2.0)
        err.close()
        raise
    return proc, err


def stop_robot(p: subprocess.Popen) -> int | None:
    """SIGTERM (its clean stop), then SIGKILL; its exit code."""
    if p.poll() is None:
        p.terminate()
    return stop_child(p, grace_s=2.0, term_s=2.0)


def read_stats(err: IO[bytes] | None) -> dict | None:
    """The simulated robot's counters (its last ``{"stats": ...}`` stderr line)."""
    import json
    if err is None:
        return None
    try:
        err.seek(0)
        for line in reversed(err.read().decode("utf-8", "replace").splitlines()):
            if line.startswith('{"stats"'):
                return json.loads(line)["stats"]
    except (OSError, ValueError):
        pass
    return None
