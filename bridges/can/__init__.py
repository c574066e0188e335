"""The ``can`` link: the controller and a two-wheel motor-driver node on a CAN bus.

Both ends of one protocol (``configs/can/wmr.dbc``, all encoding and decoding through
cantools), over any python-can interface:

- :class:`CanLink` is the controller end (the :class:`~wmr_hil.seam.link.Link` the loop uses);
- :class:`CanDriveNode` is the plant end: a simulated motor-driver node that serves a
  plant link (the plant FMU through :class:`wmr_hil.bridges.fmu.FmuLink`, or the pure-Python
  reference plant) on the bus, as a thread (``start_thread``) or as its own process
  (``python -m wmr_hil.bridges.can node ...`` / ``wmr-hil bridge can ...``).

One control cycle (both modes; CANopen's cyclic synchronous torque mode does it so)::

    controller: [PlantFaultMass] [PlantFaultLoss] TorqueCmd SYNC(c)
    drive node:  steps its plant, then WheelFbLeft(c) WheelFbRight(c) PoseXY PoseTheta(c)

In ``lockstep`` the node steps by the ``dt`` it was started with and :meth:`CanLink.exchange`
waits for the answer carrying ``c`` (deterministic, virtual time). In ``wall`` the node steps
by its own clock's elapsed time and ``exchange`` sends the cycle and returns the freshest
complete measurement at once (a receive thread assembles the answers).

Bad frames (unknown ids, wrong length, undecodable or out-of-range payloads) are counted and
ignored; error frames and bus-off stop the run with :class:`LinkOperationError`; a node
that stops answering raises :class:`LinkTimeoutError` (lockstep) or goes stale (wall).
See ``docs/can.md``.

Layout: one folder per drive profile (``wmr/``, ``cia402/``, ``odrive/``: profile,
protocol or codec, config, simulated drive), beside the shared bus parts: ``settings``
(the link config), ``registry`` (the drive profiles, entry-point group
``wmr_hil.drive_profile``), ``profile`` (the profile contract) and ``port`` (what a profile
may use of the link), ``link`` / ``linkport`` (the controller end), ``frames`` (wmr.dbc's
frame set), ``codec``, ``busload``, ``faultbus``, ``vbus``, ``framelog``, ``plants``,
``serving``, ``check`` (``validate``), ``cli`` (the simulated sides as processes); and what
the real-drive profiles share: ``realdrive``, ``senders``, ``drives_config``, ``pose``,
``bench``. Shared modules never import a profile folder (profiles are reached through the
registry by name); a profile folder imports shared modules only.
"""

from __future__ import annotations

from .busload import frame_bits_worst_case
from .cli import main, register_cli
from .faultbus import FaultInjectingBus, describe_error_frame, open_bus
from .frames import (CMD_START, CMD_STOP, CYCLE_RX, CYCLE_TX, DBC_NODE_IDS, DEFAULT_DBC, FAULT_BAD_FRAME,
                     FAULT_ERROR_FRAME, FAULT_PLANT, FAULT_SYNC_GAP, MODE_CODE, NMT_OPERATIONAL,
                     NMT_PRE_OPERATIONAL, NMT_STOPPED, NODE_OF, PLANT_FAULT_FRAMES)
from .link import CanLink
from .plants import channel_mask, channels_of, make_plant_factory
from .registry import DRIVE_PROFILES, make_sim, profile_class
from .settings import CAN_CONFIG_DIR, DEFAULT_CONFIG, FORBIDDEN_INTERFACES, CanSettings, load_settings
from .wmr.cli import add_node_arguments, node_cli_args, node_main
from .wmr.node import CanDriveNode
from .wmr.protocol import Protocol, schedule_load

__all__ = [
    "CAN_CONFIG_DIR", "CMD_START", "CMD_STOP", "CYCLE_RX", "CYCLE_TX", "DBC_NODE_IDS",
    "DEFAULT_CONFIG", "DEFAULT_DBC", "FAULT_BAD_FRAME", "FAULT_ERROR_FRAME", "FAULT_PLANT",
    "DRIVE_PROFILES", "FAULT_SYNC_GAP", "FORBIDDEN_INTERFACES", "MODE_CODE", "NMT_OPERATIONAL",
    "NMT_PRE_OPERATIONAL", "NMT_STOPPED", "NODE_OF", "PLANT_FAULT_FRAMES", "CanDriveNode",
    "CanLink", "CanSettings", "FaultInjectingBus", "Protocol", "add_node_arguments",
    "channel_mask", "channels_of", "describe_error_frame", "frame_bits_worst_case",
    "load_settings", "main", "make_plant_factory", "make_sim", "node_cli_args", "node_main",
    "open_bus", "profile_class", "register_cli", "schedule_load",
]
