"""zenoh bridge: the plant node as its own process (spawn, wait for READY, stop by PID)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.run.procs import spawn, stderr_tail, stop as stop_child, wait_ready as _wait_ready  # noqa: F401
from wmr_hil.control.params import InitialState, RobotParams


def node_command(node_ep: str, robot_id: str, plant: str, robot: RobotParams,
                 initial: InitialState, rk4_step_s: float, plant_config: Any = None,
                 session_config: str | Path | None = None) -> list[str]:
    """The command line of a node that listens on ``node_ep`` and serves one link."""
    if plant_config is not None and not isinstance(plant_config, (str, Path)):
        raise LinkInitializationError(
            f"zenoh: node='process' needs plant_config as a file path, got "
            f"{type(plant_config).__name__}; use node='thread' to pass an object")
    cmd = [sys.executable, "-m", "wmr_hil.bridges.zenoh", "node",
           "--robot-id", robot_id, "--plant", plant,
           "--listen", node_ep, "--no-connect",
           "--robot-json", json.dumps(asdict(robot)),
           "--initial-json", json.dumps(asdict(initial)),
           "--rk4-step", repr(rk4_step_s), "--ready-stdout", "--exit-on-stop",
           "--parent-pid", str(os.getpid())]
    if session_config is not None:
        cmd += ["--session-config", str(session_config)]
    if plant_config is not None:
        cmd += ["--plant-config", str(plant_config)]
    return cmd


def start_node(cmd: list[str]) -> tuple[subprocess.Popen, IO[bytes]]:
    """Start the node; returns the process and the temporary file its stderr goes to."""
    err = tempfile.TemporaryFile()
    proc = spawn(cmd, "zenoh plant node", stdout=subprocess.PIPE, stderr=err)  # dies with us
    return proc, err


def wait_ready(proc: subprocess.Popen, err: IO[bytes] | None, deadline: float,
               timeout_s: float) -> None:
    """Wait (until ``deadline``, monotonic) for the node's READY line on its stdout."""
    _wait_ready(proc, "zenoh: plant node", err, deadline, timeout_s)


def stop_process(p: subprocess.Popen, grace_s: float = 2.0) -> None:
    """Wait for the node to exit (it does on STOP); terminate, then kill, if it does not."""
    stop_child(p, grace_s=grace_s, term_s=grace_s)
