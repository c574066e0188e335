"""The frame set of ``configs/can/wmr.dbc`` and the constants both of its ends share: the
whole protocol of the ``wmr`` profile, and the pose / plant-fault / heartbeat frames that a
localisation node sends for every profile (:mod:`.pose`, :mod:`.bench`)."""

from __future__ import annotations

from wmr_hil.resources import config_path

DEFAULT_DBC = config_path("can") / "wmr.dbc"

# NodeCommand.command, HeartbeatDrive.nmt_state (CANopen NMT state values)
CMD_START, CMD_STOP = 1, 2
NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 4, 5, 127
MODE_CODE = {"lockstep": 0, "wall": 1}
# HeartbeatDrive.fault_flags
FAULT_PLANT, FAULT_ERROR_FRAME, FAULT_BAD_FRAME, FAULT_SYNC_GAP = 1, 2, 4, 8

#: the frames of one control cycle, in the order they are sent
CYCLE_TX = ("TorqueCmd", "SYNC")
CYCLE_RX = ("WheelFbLeft", "WheelFbRight", "PoseXY", "PoseTheta")
PLANT_FAULT_FRAMES = {"PlantFaultMass": ("delta_mass_kg", "delta_inertia_kgm2"),
                      "PlantFaultLoss": ("v_loss_frac", "omega_loss_frac")}
#: messages whose frame id is function code | node id, and whose node
NODE_OF = {"TorqueCmd": "drive", "PlantFaultMass": "drive", "PlantFaultLoss": "drive",
           "WheelFbLeft": "drive", "WheelFbRight": "drive", "NodeCommand": "drive",
           "HeartbeatDrive": "drive", "PoseXY": "localisation", "PoseTheta": "localisation"}
DBC_NODE_IDS = {"drive": 1, "localisation": 2}
