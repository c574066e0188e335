"""Child processes that die with their parent: the one helper every node spawn uses.

A link that starts a node in its own process (a CAN drive node, a zenoh plant node, any
bridge process) starts it with :func:`spawn`; the node calls :func:`die_with_parent`
first thing in its ``main``. Together they make the node end with the process that
started it, in every kill order, SIGKILL of the parent included:

- ``PR_SET_PDEATHSIG`` (Linux ``prctl``): the kernel sends the node SIGTERM (its clean
  stop: zero torque, bus closed) the moment its parent dies;
- the race is closed by the parent's pid, passed in ``$WMR_HIL_PARENT_PID``: if the
  parent died before the node could ask for the signal, ``getppid()`` already differs
  and the node stops at once;
- a parent watch (a daemon thread polling ``getppid()`` every 0.2 s) covers what the
  signal cannot: the signal follows the *thread* that spawned the node (documented
  ``prctl(2)`` behaviour), and a platform without ``prctl``. A node that is still alive
  5 s after its parent is gone exits hard.

:func:`stop` ends a child: wait (it may be stopping on its own), SIGTERM, then SIGKILL.
:func:`wait_ready` waits (bounded) for a node's ``READY`` line; :func:`stderr_tail` quotes
the end of its stderr in an error message.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import select
import signal
import subprocess
import sys
import threading
import time
from typing import IO, Any

from wmr_hil.exceptions import LinkInitializationError

#: the spawning process's pid, for the child's race check
PARENT_ENV = "WMR_HIL_PARENT_PID"
PR_SET_PDEATHSIG = 1
WATCH_PERIOD_S = 0.2
HARD_EXIT_AFTER_S = 5.0


def spawn(cmd: list[str], what: str = "node", **popen_kw: Any) -> subprocess.Popen:
    """Start ``cmd`` as a child that dies with this process (its ``main`` must call
    :func:`die_with_parent`). ``popen_kw`` go to :class:`subprocess.Popen`."""
    env = dict(popen_kw.pop("env", None) or os.environ)
    env[PARENT_ENV] = str(os.getpid())
    popen_kw.setdefault("stdin", subprocess.DEVNULL)
    try:
        return subprocess.Popen(cmd, env=env, **popen_kw)
    except OSError as exc:
        raise LinkInitializationError(f"{what}: cannot start {' '.join(cmd[:4])} ...: {exc}") from exc


def _set_pdeathsig(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _orphaned(sig: int) -> None:
    """The parent is gone: stop as on ``sig`` (the node's clean stop), then hard."""
    try:
        os.kill(os.getpid(), sig)
    except OSError:
        pass
    time.sleep(HARD_EXIT_AFTER_S)
    os._exit(128 + int(sig))


def _watch(parent: int, sig: int) -> None:
    while True:
        time.sleep(WATCH_PERIOD_S)
        if os.getppid() != parent:
            _orphaned(sig)
            return


def die_with_parent(sig: int = signal.SIGTERM) -> dict[str, Any] | None:
    """In a node started by :func:`spawn`: end with the parent (see the module doc).
    Does nothing in a process started by hand (no ``$WMR_HIL_PARENT_PID``). Returns what
    it armed, for tests and logs."""
    raw = os.environ.pop(PARENT_ENV, None)  # not inherited by anything this node starts
    if not raw:
        return None
    try:
        parent = int(raw)
    except ValueError:
        return None
    armed = _set_pdeathsig(sig)
    if os.getppid() != parent:  # the parent died before the signal was armed
        threading.Thread(target=_orphaned, args=(sig,), daemon=True).start()
    else:
        threading.Thread(target=_watch, args=(parent, sig), name="parent-watch",
                         daemon=True).start()
    return {"parent": parent, "pdeathsig": armed}


def stop(proc: subprocess.Popen, grace_s: float = 2.0, term_s: float = 5.0) -> int | None:
    """End a child: wait ``grace_s`` (it may be stopping on its own), then SIGTERM and
    wait ``term_s``, then SIGKILL. Returns its exit status."""
    if proc.poll() is None:
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=term_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=term_s)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None and not stream.closed:
            stream.close()
    return proc.returncode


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


def wait_ready(proc: subprocess.Popen, what: str, err: IO[bytes] | None, deadline: float,
               timeout_s: float) -> None:
    """Wait (until ``deadline``, monotonic) for the READY line on ``proc``'s stdout, then
    close it. ``what`` names the node in the errors (``"zenoh: plant node"``)."""
    out = proc.stdout
    line = b""
    while not line.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0:
            raise LinkInitializationError(
                f"{what} (pid {proc.pid}) not ready within {timeout_s} s{stderr_tail(err)}")
        r, _, _ = select.select([out], [], [], left)
        if r:
            ch = os.read(out.fileno(), 4096)
            if not ch:
                rc = proc.wait(timeout=5)
                raise LinkInitializationError(
                    f"{what} exited with code {rc} before it was ready{stderr_tail(err)}")
            line += ch
    if not line.startswith(b"READY"):
        raise LinkInitializationError(f"{what} said {line[:200]!r}, expected READY")
    out.close()
