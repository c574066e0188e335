"""The simulated robot as its own process: spawn (dies with us), wait for READY, stop by PID."""

from __future__ import annotations

import os
import select
import subprocess
import tempfile
import time
from typing import IO

from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.run.procs import spawn, stop as stop_child


def stderr_tail(stderr: IO[bytes] | None) -> str:
    """``"; its stderr ends with: ..."`` for an error message, or ``""``."""
    if stderr is None:
        return ""
    try:
        stderr.seek(0)
        tail = stderr.read()[-1500:].decode("utf-8", "replace").strip()
    except (OSError, ValueError):
        return ""
    return f"; its stderr ends with:\n{tail}" if tail else ""


def start_robot(cmd: list[str], env: dict[str, str], timeout_s: float
                ) -> tuple[subprocess.Popen, IO[bytes]]:
    """Start the robot process and wait (bounded) for its READY line."""
    err = tempfile.TemporaryFile()
    proc = spawn(cmd, "ros2 simulated robot", stdout=subprocess.PIPE, stderr=err, env=env)
    deadline = time.monotonic() + timeout_s
    out, line = proc.stdout, b""
    try:
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkInitializationError(
                    f"ros2: simulated robot (pid {proc.pid}) not ready within {timeout_s} s"
                    f"{stderr_tail(err)}")
            r, _, _ = select.select([out], [], [], left)
            if r:
                ch = os.read(out.fileno(), 4096)
                if not ch:
                    rc = proc.wait(timeout=5)
                    raise LinkInitializationError(
                        f"ros2: simulated robot exited with code {rc} before it was ready"
                        f"{stderr_tail(err)}")
                line += ch
        if not line.startswith(b"READY"):
            raise LinkInitializationError(f"ros2: simulated robot said {line[:200]!r}, expected READY")
    except BaseException:
        stop_child(proc, grace_s=0.5, term_s=2.0)
        err.close()
        raise
    out.close()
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
