"""ODrive CAN Simple (firmware 0.5 and 0.6): ids, layouts and small pure codecs.

11-bit id = node_id << 5 | cmd_id, little-endian payloads, IEEE float32. The layouts are
those of ``configs/can/odrive_cansimple_0_5.dbc`` / ``..._0_6.dbc`` (the tests check these
functions against cantools on those files). Torque and velocity are motor side: N m,
turns, turns/s. Decoders raise ``ValueError`` on a bad frame.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from wmr_hil.resources import config_path

FIRMWARES = ("0.5", "0.6")
DBC = {"0.5": config_path("can") / "odrive_cansimple_0_5.dbc",
       "0.6": config_path("can") / "odrive_cansimple_0_6.dbc"}

HEARTBEAT, ESTOP, GET_ERROR, SET_AXIS_STATE = 0x001, 0x002, 0x003, 0x007
GET_ENCODER_ESTIMATES, SET_CONTROLLER_MODE, SET_INPUT_TORQUE, SET_LIMITS = 0x009, 0x00B, 0x00E, 0x00F
GET_IQ, CLEAR_ERRORS, GET_TORQUES = 0x014, 0x018, 0x01C

AXIS_IDLE, AXIS_CLOSED_LOOP = 1, 8
CONTROL_TORQUE, INPUT_PASSTHROUGH = 1, 1
AXIS_STATES = {0: "UNDEFINED", 1: "IDLE", 2: "STARTUP_SEQUENCE", 3: "FULL_CALIBRATION_SEQUENCE",
               4: "MOTOR_CALIBRATION", 6: "ENCODER_INDEX_SEARCH", 7: "ENCODER_OFFSET_CALIBRATION",
               8: "CLOSED_LOOP_CONTROL", 9: "LOCKIN_SPIN", 10: "ENCODER_DIR_FIND", 11: "HOMING",
               12: "ENCODER_HALL_POLARITY_CALIBRATION", 13: "ENCODER_HALL_PHASE_CALIBRATION"}

#: axis error bits, per firmware (0.5: AxisError; 0.6: ODriveError)
AXIS_ERRORS = {
    "0.5": {0x1: "INVALID_STATE", 0x40: "MOTOR_FAILED", 0x80: "SENSORLESS_ESTIMATOR_FAILED",
            0x100: "ENCODER_FAILED", 0x200: "CONTROLLER_FAILED", 0x800: "WATCHDOG_TIMER_EXPIRED",
            0x1000: "MIN_ENDSTOP_PRESSED", 0x2000: "MAX_ENDSTOP_PRESSED", 0x4000: "ESTOP_REQUESTED",
            0x20000: "HOMING_WITHOUT_ENDSTOP", 0x40000: "OVER_TEMP", 0x80000: "UNKNOWN_POSITION"},
    "0.6": {0x1: "INITIALIZING", 0x2: "SYSTEM_LEVEL", 0x4: "TIMING_ERROR", 0x8: "MISSING_ESTIMATE",
            0x10: "BAD_CONFIG", 0x20: "DRV_FAULT", 0x40: "MISSING_INPUT", 0x100: "DC_BUS_OVER_VOLTAGE",
            0x200: "DC_BUS_UNDER_VOLTAGE", 0x400: "DC_BUS_OVER_CURRENT", 0x800: "DC_BUS_OVER_REGEN_CURRENT",
            0x1000: "CURRENT_LIMIT_VIOLATION", 0x2000: "MOTOR_OVER_TEMP", 0x4000: "INVERTER_OVER_TEMP",
            0x8000: "VELOCITY_LIMIT_VIOLATION", 0x10000: "POSITION_LIMIT_VIOLATION",
            0x1000000: "WATCHDOG_TIMER_EXPIRED", 0x2000000: "ESTOP_REQUESTED",
            0x4000000: "SPINOUT_DETECTED", 0x8000000: "BRAKE_RESISTOR_DISARMED",
            0x10000000: "THERMISTOR_DISCONNECTED", 0x40000000: "CALIBRATION_ERROR"},
}
#: an error the simulated axis raises when told to misbehave (present in both tables' spirit)
SIM_AXIS_ERROR = {"0.5": 0x40, "0.6": 0x20}   # MOTOR_FAILED / DRV_FAULT

_F = struct.Struct("<f")
_FF = struct.Struct("<ff")
_II = struct.Struct("<II")
_I = struct.Struct("<I")
_HB5 = struct.Struct("<IBBBB")   # 0.5: error, state, motor flag, encoder flag, controller/trajectory byte
_HB6 = struct.Struct("<IBBBB")   # 0.6: error, state, procedure result, trajectory done, reserved


def frame_id(node_id: int, cmd: int) -> int:
    return (node_id << 5) | cmd


def split_id(can_id: int) -> tuple[int, int]:
    return can_id >> 5, can_id & 0x1F


def error_names(bits: int, firmware: str) -> str:
    table = AXIS_ERRORS[firmware]
    names = [n for b, n in table.items() if bits & b]
    rest = bits & ~sum(b for b in table if bits & b)
    if rest:
        names.append(f"0x{rest:X}")
    return ", ".join(names) or "none"


def decode_heartbeat(data: bytes, firmware: str) -> tuple[int, int]:
    """(axis error bits, axis state)."""
    err, state, *_ = _unpack(_HB5 if firmware == "0.5" else _HB6, data, "Heartbeat")
    return err, state


def encode_heartbeat(err: int, state: int, firmware: str, flags: int = 0) -> bytes:
    if firmware == "0.5":
        motor = 1 if err & 0x40 else 0
        return _HB5.pack(err, state, motor, 1 if err & 0x100 else 0, 1 if err & 0x200 else 0)
    return _HB6.pack(err, state, 0, flags & 1, 0)


def _unpack(layout: struct.Struct, data: bytes, what: str) -> tuple:
    """``data`` unpacked by ``layout``; a payload of another length is refused, naming ``what``."""
    if len(data) != layout.size:
        raise ValueError(f"{what}: expected {layout.size} bytes, got {len(data)}")
    return layout.unpack(data)


def decode_encoder_estimates(data: bytes) -> tuple[float, float]:
    """(position in turns, velocity in turns/s), motor side."""
    pos, vel = _unpack(_FF, data, "Get_Encoder_Estimates")
    if not (math.isfinite(pos) and math.isfinite(vel)):
        raise ValueError(f"Get_Encoder_Estimates: non-finite ({pos!r}, {vel!r})")
    return pos, vel


def encode_encoder_estimates(pos_turns: float, vel_turns_s: float) -> bytes:
    return _FF.pack(pos_turns, vel_turns_s)


#: Set_Input_Torque and Set_Axis_State go out as ODrive's published CAN Simple DBC lays them
#: out: DLC 8, the value in bytes 0-3, the rest zero
_PAD4 = bytes(4)


def encode_torque(tau_nm: float) -> bytes:
    return _F.pack(tau_nm) + _PAD4


def _first4(data: bytes, what: str) -> bytes:
    """The value of a DLC-8 command (an axis reads bytes 0-3; a 4-byte frame is taken too)."""
    if len(data) not in (4, 8):
        raise ValueError(f"{what}: expected 8 bytes (or 4), got {len(data)}")
    return bytes(data[:4])


def decode_torque(data: bytes) -> float:
    (t,) = _F.unpack(_first4(data, "Set_Input_Torque"))
    if not math.isfinite(t):
        raise ValueError(f"Set_Input_Torque: non-finite {t!r}")
    return t


def encode_u32(v: int) -> bytes:
    """Set_Axis_State's payload (DLC 8)."""
    return _I.pack(v) + _PAD4


def decode_u32(data: bytes, what: str) -> int:
    return _I.unpack(_first4(data, what))[0]


def encode_controller_mode(control: int, input_mode: int) -> bytes:
    return _II.pack(control, input_mode)


def decode_controller_mode(data: bytes) -> tuple[int, int]:
    return _unpack(_II, data, "Set_Controller_Mode")


def encode_pair_f32(a: float, b: float) -> bytes:
    return _FF.pack(a, b)


def decode_get_error(data: bytes) -> tuple[int, int]:
    return _unpack(_II, data, "Get_Error")


def encode_get_error(active: int, disarm_reason: int) -> bytes:
    return _II.pack(active, disarm_reason)


def clear_errors_payload(firmware: str) -> bytes:
    return b"" if firmware == "0.5" else b"\x00"


def check_dbc(path: Any) -> dict[str, Any] | None:
    """``wmr-hil validate`` on a DBC: an ODrive CAN Simple one (it has Set_Input_Torque) is
    checked against these ids (a report); any other is not ours (None)."""
    import cantools

    from wmr_hil.exceptions import LinkConfigError
    try:
        db = cantools.database.load_file(str(path))
    except Exception:
        return None  # not for us: the wmr check says what is wrong
    names = {m.name: m for m in db.messages}
    if "Set_Input_Torque" not in names:
        return None
    want = {"Heartbeat": HEARTBEAT, "Set_Axis_State": SET_AXIS_STATE,
            "Get_Encoder_Estimates": GET_ENCODER_ESTIMATES, "Set_Controller_Mode": SET_CONTROLLER_MODE,
            "Set_Input_Torque": SET_INPUT_TORQUE, "Clear_Errors": CLEAR_ERRORS}
    bad = [f"{n} (expected cmd id 0x{i:03X})" for n, i in want.items()
           if n not in names or names[n].frame_id & 0x1F != i]
    if bad:
        raise LinkConfigError(f"{path}: an ODrive CAN Simple DBC lacks or misplaces {', '.join(bad)}")
    fw = "0.6" if "Get_Torques" in names else "0.5"
    return {"kind": f"CAN database (ODrive CAN Simple, firmware {fw} layout)", "warnings": [],
            "lines": [f"{len(db.messages)} messages; the profile's {len(want)} at their cmd ids"]}
