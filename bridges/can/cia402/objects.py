"""CiA 301 / CiA 402 facts and small pure functions over them (no bus, no canopen import).

Object indices, the 402 state machine (statusword decoding, controlword commands), EMCY
frames and their code classes, PDO mapping entries and the unit conversions of the
``cia402`` profile. Decoders take bytes and return plain values or raise ``ValueError``.
"""

from __future__ import annotations

import math
import struct

# -- object indices (CiA 301 communication area, CiA 402 drive profile) ------------------------
DEVICE_TYPE, ERROR_REGISTER, COB_ID_SYNC, COMM_CYCLE_PERIOD = 0x1000, 0x1001, 0x1005, 0x1006
COB_ID_EMCY, PRODUCER_HEARTBEAT, IDENTITY, SYNC_OVERFLOW = 0x1014, 0x1017, 0x1018, 0x1019
RPDO1_COMM, RPDO1_MAP, TPDO1_COMM, TPDO2_COMM, TPDO1_MAP, TPDO2_MAP = (
    0x1400, 0x1600, 0x1800, 0x1801, 0x1A00, 0x1A01)
CONTROLWORD, STATUSWORD, MODES_OF_OPERATION, MODES_DISPLAY = 0x6040, 0x6041, 0x6060, 0x6061
POSITION_ACTUAL, VELOCITY_ACTUAL, TARGET_TORQUE, MAX_TORQUE = 0x6064, 0x606C, 0x6071, 0x6072
RATED_TORQUE, TORQUE_ACTUAL, INTERPOLATION_PERIOD, SUPPORTED_MODES = 0x6076, 0x6077, 0x60C2, 0x6502
ERROR_CODE = 0x603F

#: 0x6060 value of cyclic synchronous torque mode; 0x6502 bit of CST
MODE_CST = 10
SUPPORTED_CST_BIT = 1 << 9
#: 0x1000 low word of a CiA 402 drive
PROFILE_402 = 0x0192

# -- NMT (CiA 301) ------------------------------------------------------------------------------
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82
#: heartbeat byte 0 -> state
NMT_STATES = {0x00: "INITIALISING", 0x04: "STOPPED", 0x05: "OPERATIONAL", 0x7F: "PRE-OPERATIONAL"}

# -- the 402 state machine ----------------------------------------------------------------------
CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION = 0x0006, 0x0007, 0x000F
CW_DISABLE_VOLTAGE, CW_QUICK_STOP, CW_FAULT_RESET = 0x0000, 0x0002, 0x0080

NOT_READY, SWITCH_ON_DISABLED, READY_TO_SWITCH_ON = (
    "NOT READY TO SWITCH ON", "SWITCH ON DISABLED", "READY TO SWITCH ON")
SWITCHED_ON, OPERATION_ENABLED, QUICK_STOP_ACTIVE = "SWITCHED ON", "OPERATION ENABLED", "QUICK STOP ACTIVE"
FAULT_REACTION_ACTIVE, FAULT = "FAULT REACTION ACTIVE", "FAULT"

#: (mask, value, state), tested in order (CiA 402 statusword bits 0-3, 5, 6)
_SW_STATES = ((0x4F, 0x00, NOT_READY), (0x4F, 0x40, SWITCH_ON_DISABLED),
              (0x6F, 0x21, READY_TO_SWITCH_ON), (0x6F, 0x23, SWITCHED_ON),
              (0x6F, 0x27, OPERATION_ENABLED), (0x6F, 0x07, QUICK_STOP_ACTIVE),
              (0x4F, 0x0F, FAULT_REACTION_ACTIVE), (0x4F, 0x08, FAULT))

#: the statusword a drive shows in each state (bits 0-6; what a simulated drive reports)
STATUSWORD_OF = {NOT_READY: 0x0000, SWITCH_ON_DISABLED: 0x0040, READY_TO_SWITCH_ON: 0x0021,
                 SWITCHED_ON: 0x0023, OPERATION_ENABLED: 0x0027, QUICK_STOP_ACTIVE: 0x0007,
                 FAULT_REACTION_ACTIVE: 0x000F, FAULT: 0x0008}


def state_of(statusword: int) -> str:
    """The 402 state a statusword shows (``ValueError`` for a combination no state has)."""
    for mask, value, state in _SW_STATES:
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} shows no CiA 402 state")


def next_state(state: str, controlword: int) -> str:
    """The device side of the 402 state machine: the state after ``controlword``."""
    cw = controlword
    if state in (FAULT, FAULT_REACTION_ACTIVE):
        return SWITCH_ON_DISABLED if state == FAULT and cw & 0x80 else state
    if not cw & 0x02:                      # disable voltage
        return SWITCH_ON_DISABLED
    if not cw & 0x04:                      # quick stop (bit 2 low)
        return QUICK_STOP_ACTIVE if state == OPERATION_ENABLED else SWITCH_ON_DISABLED
    low = cw & 0x0F
    if low == 0x06:                        # shutdown
        return READY_TO_SWITCH_ON
    if low == 0x07:                        # switch on / disable operation
        return SWITCHED_ON if state in (READY_TO_SWITCH_ON, SWITCHED_ON, OPERATION_ENABLED) else state
    if low == 0x0F:                        # enable operation (switch on + enable from ready)
        if state in (SWITCHED_ON, OPERATION_ENABLED, QUICK_STOP_ACTIVE):
            return OPERATION_ENABLED
        return SWITCHED_ON if state == READY_TO_SWITCH_ON else state
    return state


# -- EMCY (CiA 301 sec. 7.2.7.3) --------------------------------------------------------------
#: error code classes (the high byte or high nibble of the code) and their meaning
EMCY_CLASSES = (
    (0xFFFF, 0x0000, "error reset or no error"), (0xFFFF, 0x8110, "CAN overrun (objects lost)"),
    (0xFFFF, 0x8120, "CAN in error passive mode"), (0xFFFF, 0x8130, "life guard or heartbeat error"),
    (0xFFFF, 0x8140, "recovered from bus off"), (0xFFFF, 0x8150, "CAN-ID collision"),
    (0xFFFF, 0x8210, "PDO not processed due to length error"), (0xFFFF, 0x8220, "PDO length exceeded"),
    (0xFFFF, 0x8240, "unexpected SYNC data length"), (0xFFFF, 0x8250, "RPDO timeout"),
    (0xFF00, 0x2100, "current, device input side"), (0xFF00, 0x2200, "current inside the device"),
    (0xFF00, 0x2300, "current, device output side"), (0xFF00, 0x3100, "mains voltage"),
    (0xFF00, 0x3200, "voltage inside the device"), (0xFF00, 0x3300, "output voltage"),
    (0xFF00, 0x4100, "ambient temperature"), (0xFF00, 0x4200, "device temperature"),
    (0xFF00, 0x6100, "internal software"), (0xFF00, 0x6200, "user software"),
    (0xFF00, 0x6300, "data set"), (0xFF00, 0x8100, "communication"),
    (0xFF00, 0x8200, "protocol error"), (0xFF00, 0xFF00, "device specific"),
    (0xF000, 0x1000, "generic error"), (0xF000, 0x2000, "current"), (0xF000, 0x3000, "voltage"),
    (0xF000, 0x4000, "temperature"), (0xF000, 0x5000, "device hardware"),
    (0xF000, 0x6000, "device software"), (0xF000, 0x7000, "additional modules"),
    (0xF000, 0x8000, "monitoring"), (0xF000, 0x9000, "external error"),
    (0xF000, 0xF000, "additional functions"),
)


#: codes CiA 402 (IEC 61800-7-201) gives a meaning of their own, beyond CiA 301's class
EMCY_CODES = {
    0x2310: "continuous over-current", 0x2320: "short circuit or earth leakage",
    0x3210: "DC link over-voltage", 0x3220: "DC link under-voltage",
    0x4210: "excess temperature, device", 0x4310: "excess temperature, drive",
    0x7121: "motor blocked", 0x8611: "following error",
}
#: CiA 402's subclasses of CiA 301's "additional modules" (0x7xxx)
EMCY_CLASSES_402 = ((0xFF00, 0x7100, "motor"), (0xFF00, 0x7200, "measurement circuit"),
                    (0xFF00, 0x7300, "sensor"), (0xFF00, 0x7400, "computation circuit"),
                    (0xFF00, 0x7500, "communication"), (0xFF00, 0x7600, "data storage"))


def emcy_class(code: int) -> str:
    """The code's class (CiA 301, with CiA 402's subclasses of 0x7xxx)."""
    for mask, value, text in EMCY_CLASSES_402 + EMCY_CLASSES:
        if code & mask == value:
            return text
    return "unknown error code class"


def emcy_meaning(code: int) -> str:
    """What an EMCY code means: its own meaning where CiA 301/402 give one, then its class
    ("continuous over-current; current, device output side")."""
    cls = emcy_class(code)
    own = EMCY_CODES.get(code)
    return cls if own is None else f"{own}; {cls}"


def decode_emcy(data: bytes) -> tuple[int, int, bytes]:
    """An EMCY frame: (error code, error register, manufacturer-specific bytes)."""
    if len(data) != 8:
        raise ValueError(f"EMCY: expected 8 bytes, got {len(data)}")
    code, register = struct.unpack_from("<HB", data)
    return code, register, bytes(data[3:])


def encode_emcy(code: int, register: int, manufacturer: bytes = b"") -> bytes:
    return struct.pack("<HB", code, register) + bytes(manufacturer).ljust(5, b"\0")[:5]


# -- PDO mapping entries -----------------------------------------------------------------------
def mapping_entry(index: int, subindex: int, bits: int) -> int:
    """The UNSIGNED32 of a PDO mapping parameter entry: index << 16 | sub << 8 | bit length."""
    return index << 16 | subindex << 8 | bits


def split_entry(entry: int) -> tuple[int, int, int]:
    return entry >> 16, entry >> 8 & 0xFF, entry & 0xFF


_FMT = {(8, False): "B", (16, False): "H", (32, False): "I", (8, True): "b", (16, True): "h",
        (32, True): "i"}


def pdo_format(fields: list[tuple[int, bool]]) -> struct.Struct:
    """A little-endian ``struct`` for a PDO of ``(bits, signed)`` fields, in mapping order."""
    try:
        return struct.Struct("<" + "".join(_FMT[f] for f in fields))
    except KeyError as exc:
        raise ValueError(f"PDO mapping: unsupported field {exc.args[0]} (8/16/32-bit integers only)") from None


# -- units ------------------------------------------------------------------------------------
def interpolation_period(dt_s: float) -> tuple[int, int]:
    """0x60C2 (value, index) with value * 10**index = dt_s exactly, value 1..255 (CiA 402)."""
    for index in range(0, -7, -1):
        v = dt_s / 10.0 ** index
        if abs(v - round(v)) < 1e-9 * max(1.0, v) and 1 <= round(v) <= 255:
            return int(round(v)), index
    raise ValueError(f"dt_s: {dt_s!r} s has no 0x60C2 representation value * 10^index (value 1..255)")


def torque_to_permille(tau_motor_nm: float, rated_torque_mnm: int, max_torque_permille: int) -> int:
    """Target torque 0x6071: motor torque in per mille of the rated torque 0x6076, rounded to
    the nearest integer and clamped to +-0x6072 (non-finite -> 0)."""
    if not math.isfinite(tau_motor_nm):
        return 0
    p = round(tau_motor_nm * 1e6 / rated_torque_mnm)  # N m -> mN m -> per mille
    return max(-max_torque_permille, min(max_torque_permille, p))


def permille_to_torque(permille: int, rated_torque_mnm: int) -> float:
    return permille * rated_torque_mnm * 1e-6
