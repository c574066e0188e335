"""Profile ``odrive``: ODrive axes speaking CAN Simple (firmware 0.5 or 0.6, ``odrive.firmware``;
layouts in ``configs/can/odrive_cansimple_0_5.dbc`` / ``..._0_6.dbc``). See ``docs/drives.md``.

Bring-up (per axis, at :meth:`start`): Clear_Errors, Set_Controller_Mode (torque control,
passthrough input), Set_Limits, Set_Input_Torque 0, Set_Axis_State CLOSED_LOOP_CONTROL,
confirmed by the heartbeat's axis state (and no axis error) within ``odrive.state_timeout_s``;
the first wheel speeds by an RTR request of Get_Encoder_Estimates.
Cyclic: Set_Input_Torque per wheel (motor N m = wheel N m / (direction * gear ratio),
clamped to ``odrive.torque_limit_nm``); the answer is Get_Encoder_Estimates of both axes
(turns/s of the motor) and, with ``pose.source = "can"``, the pose. ODrive has no SYNC:
against real axes the link runs on the wall clock; the simulated axes' lockstep mode (one
plant step per pair of torque commands) is for tests only.
Supervision: a heartbeat silent for ``odrive.heartbeat_timeout_s``, an axis error or an axis
leaving CLOSED_LOOP_CONTROL in the heartbeat (named by its error bits), each a safe stop.
Stop: torque 0, then Set_Axis_State IDLE.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import can

from wmr_hil.exceptions import LinkInitializationError

from ..realdrive import RealDriveProfile
from ..senders import RATE_MARGIN, TWIN_WINDOW, FeedbackBudget
from . import proto as op
from .config import OdriveConfig, load_odrive_config

log = logging.getLogger(__name__)

_K_HB, _K_ENC, _K_ERR = range(3)


class OdriveProfile(RealDriveProfile):
    name = "odrive"
    BRIDGE_HELP = "serve two simulated ODrive axes (CAN Simple) and a localisation node on a CAN bus"
    SIM = "wmr_hil.bridges.can.odrive.sim:SimOdriveAxes"
    load_config = staticmethod(load_odrive_config)

    @classmethod
    def check_dbc(cls, path: Any) -> dict[str, Any] | None:
        """An ODrive CAN Simple DBC (it has Set_Input_Torque): its layouts against the profile's."""
        return op.check_dbc(path)

    def __init__(self, link: Any, config: OdriveConfig | None):
        super().__init__(link, config)
        self.fw = config.firmware
        ids = [w.node_id for w in self.wheels]
        self._kind: dict[int, tuple[int, int]] = {}
        for k, n in enumerate(ids):
            self._kind[op.frame_id(n, op.HEARTBEAT)] = (_K_HB, k)
            self._kind[op.frame_id(n, op.GET_ENCODER_ESTIMATES)] = (_K_ENC, k)
            if self.fw == "0.6":
                self._kind[op.frame_id(n, op.GET_ERROR)] = (_K_ERR, k)
        self._own = {op.frame_id(n, c) for n in ids for c in range(32)}
        self._torque_ids = [op.frame_id(n, op.SET_INPUT_TORQUE) for n in ids]
        #: motor N m per wheel N m, and wheel rad/s per motor turn/s, per wheel
        self._tau_k = [w.motor_torque_per_wheel() for w in self.wheels]
        self._vel_k = [w.wheel_speed_per_motor() for w in self.wheels]
        self._lim = config.torque_limit_nm
        self.axis_state: list[int | None] = [None, None]
        self.axis_error = [0, 0]
        self.active_errors = [0, 0]
        self.disarm_reason = [0, 0]
        self._got_err = [False, False]
        self._hb_fresh = [False, False]
        #: what bring-up found and did (errors at bring-up, by name), for the report
        self.bringup_errors: list[str] = []
        self.position_turns = [0.0, 0.0]
        self._got_enc = [False, False]
        enc = {op.frame_id(n, op.GET_ENCODER_ESTIMATES): f"Get_Encoder_Estimates of {self._who(k)}"
               for k, n in enumerate(ids)}
        if self._lockstep:  # the simulated axes answer each torque pair once
            self._budget = FeedbackBudget(link, enc, 2, "one per pair of Set_Input_Torque sent")
        else:  # the axes' own clock (the plant's time: when their latest feedback came)
            self.own_clock_feedback = True
            self._budget = FeedbackBudget(
                link, enc, TWIN_WINDOW, f"the axes' rate (odrive.encoder_rate_ms = "
                f"{config.encoder_rate_ms} ms, +{RATE_MARGIN - 1:.0%})", 1e3 / config.encoder_rate_ms)

    # -- set-up ----------------------------------------------------------------------------
    def _send(self, k: int, cmd: int, data: bytes, remote: bool = False) -> None:
        self.link.send(can.Message(arbitration_id=op.frame_id(self.wheels[k].node_id, cmd),
                                    is_extended_id=False, is_rx=False, data=data,
                                    is_remote_frame=remote, dlc=8 if remote else len(data)))

    def _find_drives(self, deadline: float) -> None:
        """Both axes' heartbeats."""
        s = self.link.settings
        self._attach_until(
            lambda: None not in self.axis_state, deadline,
            lambda: f"odrive: no heartbeat from "
                    f"{', '.join(self._who(k) for k in range(2) if self.axis_state[k] is None)} on "
                    f"{s.interface} '{s.channel}' within {s.start_timeout_s} s (firmware {self.fw} layout)")

    def _boot_errors(self) -> None:
        """The axes' errors as they are now (a heartbeat of each after the start began),
        reported by name before anything is sent; refused unless ``odrive.clear_errors``,
        which then sends Clear_Errors (only then, and only to an axis with an error)."""
        cfg = self.config
        self._hb_fresh = [False, False]
        self._wait(lambda: all(self._hb_fresh), cfg.state_timeout_s,
                   lambda: "odrive: no heartbeat at bring-up from " + ", ".join(
                       self._who(k) for k in range(2) if not self._hb_fresh[k]))
        self.bringup_errors = []
        for k in range(2):
            err = self.axis_error[k]
            if not err:
                continue
            st = self.axis_state[k]
            found = (f"{self._who(k)}: axis error 0x{err:08X} ({op.error_names(err, self.fw)}) "
                     f"latched at bring-up (axis state {op.AXIS_STATES.get(st, st)})")
            if not cfg.clear_errors:
                raise LinkInitializationError(f"{found}; not cleared: set odrive.clear_errors = true "
                                              f"to send Clear_Errors")
            self.bringup_errors.append(f"{found}; Clear_Errors sent (odrive.clear_errors = true)")
            log.warning("%s", self.bringup_errors[-1])
            self._send(k, op.CLEAR_ERRORS, op.clear_errors_payload(self.fw))

    def _bring_up(self) -> tuple[float, float]:
        cfg = self.config
        self._boot_errors()
        for k in range(2):
            self._send(k, op.SET_CONTROLLER_MODE,
                       op.encode_controller_mode(op.CONTROL_TORQUE, op.INPUT_PASSTHROUGH))
            self._send(k, op.SET_LIMITS, op.encode_pair_f32(cfg.velocity_limit_turns_s, cfg.current_limit_a))
            self._send(k, op.SET_INPUT_TORQUE, op.encode_torque(0.0))
            self._send(k, op.SET_AXIS_STATE, op.encode_u32(op.AXIS_CLOSED_LOOP))
        for k in range(2):
            self._wait(lambda: self.axis_state[k] == op.AXIS_CLOSED_LOOP and not self.axis_error[k],
                       cfg.state_timeout_s, lambda: self._state_text(k, "did not reach CLOSED_LOOP_CONTROL"))
        self._got_enc = [False, False]
        for k in range(2):
            self._send(k, op.GET_ENCODER_ESTIMATES, b"", remote=True)
        self._wait(lambda: all(self._got_enc), cfg.state_timeout_s,
                   lambda: "odrive: no answer to the RTR of Get_Encoder_Estimates from "
                           + ", ".join(self._who(k) for k in range(2) if not self._got_enc[k]))
        return self._wl, self._wr

    def _state_text(self, k: int, what: str) -> str:
        st = self.axis_state[k]
        return (f"{self._who(k)}: {what} (heartbeat axis state {op.AXIS_STATES.get(st, st)}, axis error "
                f"0x{self.axis_error[k]:08X}: {op.error_names(self.axis_error[k], self.fw)})")

    # -- the cycle (hot path) --------------------------------------------------------------
    def send_cycle(self, tau_left_nm: float, tau_right_nm: float) -> None:
        if self._pf_dirty:
            self._send_plant_faults()
        k, lim, send = self._tau_k, self._lim, self.link.send
        ml = tau_left_nm * k[0]
        mr = tau_right_nm * k[1]
        ml = 0.0 if ml != ml else max(-lim, min(lim, ml))  # NaN -> 0
        mr = 0.0 if mr != mr else max(-lim, min(lim, mr))
        send(can.Message(arbitration_id=self._torque_ids[0], is_extended_id=False, is_rx=False,
                         data=op.encode_torque(ml)))
        self._mark_tx()
        self._budget.grant(self._tx_wall)
        send(can.Message(arbitration_id=self._torque_ids[1], is_extended_id=False, is_rx=False,
                         data=op.encode_torque(mr)))

    def _on_own(self, f: can.Message, fid: int, spec: Any, data: bytes) -> bool:
        kind, k = spec
        if kind == _K_ENC:
            if self._cyclic and not self._budget.admit(fid, data, f.timestamp):
                return False  # more than our cycles / the axes' rate explain (two senders)
            pos, vel = op.decode_encoder_estimates(data)
            self.position_turns[k] = pos
            self._q[k] = pos * self._vel_k[k]  # wheel rad (turns x 2 pi x direction / gear)
            self._got_enc[k] = True
            if k == 0:
                self._wl = vel * self._vel_k[0]
            else:
                self._wr = vel * self._vel_k[1]
            return True
        if kind == _K_HB:
            self._on_heartbeat(k, *op.decode_heartbeat(data, self.fw), f.timestamp)
        else:
            self.active_errors[k], self.disarm_reason[k] = op.decode_get_error(data)
            self._got_err[k] = True
        return False

    def _unlisted(self, f: can.Message, fid: int, data: bytes) -> None:
        if fid in self._own and not f.is_extended_id:
            self.link.count("unexpected")  # our own commands (another host?)
        else:
            self.link.count("unknown_id")

    @staticmethod
    def reports_position(config: Any) -> bool:
        return True  # Pos_Estimate in every Get_Encoder_Estimates

    def _on_heartbeat(self, k: int, err: int, state: int, ts: float) -> None:
        self.axis_state[k] = state
        self.axis_error[k] = err
        self._hb_fresh[k] = True
        self._heartbeat_seen(k, ts)
        if self._cyclic:
            if err:
                self.link.fail(f"{self._who(k)}: axis error 0x{err:08X} ({op.error_names(err, self.fw)}) "
                                f"in the heartbeat (axis state {op.AXIS_STATES.get(state, state)}); "
                                f"stopping the run")
            elif state != op.AXIS_CLOSED_LOOP:
                self.link.fail(f"{self._who(k)}: the heartbeat shows axis state "
                                f"{op.AXIS_STATES.get(state, state)}, not CLOSED_LOOP_CONTROL; stopping the run")

    # -- stop ------------------------------------------------------------------------------
    def command_zero(self) -> None:
        for tid in self._torque_ids:
            self.link.send_quiet(can.Message(arbitration_id=tid, is_extended_id=False, is_rx=False,
                                              data=op.encode_torque(0.0)))

    def stop(self) -> None:
        """Torque 0, then Set_Axis_State IDLE."""
        self._cyclic = False
        self.command_zero()
        for w in self.wheels:
            self.link.send_quiet(can.Message(arbitration_id=op.frame_id(w.node_id, op.SET_AXIS_STATE),
                                              is_extended_id=False, is_rx=False,
                                              data=op.encode_u32(op.AXIS_IDLE)))

    # -- reporting -------------------------------------------------------------------------
    def schedule(self) -> dict[str, Any]:
        per = [("Set_Input_Torque left", 8), ("Set_Input_Torque right", 8),
               ("Get_Encoder_Estimates left", 8), ("Get_Encoder_Estimates right", 8)]
        pose, on_change = self._pose_schedule()
        hz = 1000.0 / self.config.heartbeat_period_ms
        return {"per_tick": per + pose, "periodic": [("Heartbeat left", 8, hz), ("Heartbeat right", 8, hz)],
                "on_change": on_change}

    def report(self) -> list[dict[str, Any]]:
        """Each axis: state and error from its heartbeat; firmware 0.6 also Get_Error (RTR)."""
        if self.fw == "0.6":
            self._got_err = [False, False]
            with self.pumping():
                for k in range(2):
                    self._send(k, op.GET_ERROR, b"", remote=True)
                end = time.monotonic() + self.config.state_timeout_s
                while not all(self._got_err) and time.monotonic() < end:
                    time.sleep(0.002)
        out = []
        for k, w in enumerate(self.wheels):
            st = self.axis_state[k]
            d = {"drive": self._who(k), "wheel": w.name, "node_id": w.node_id,
                 "firmware": self.fw, "axis_state": op.AXIS_STATES.get(st, st),
                 "axis_error": f"0x{self.axis_error[k]:08X} ({op.error_names(self.axis_error[k], self.fw)})",
                 "heartbeat_ms": self.config.heartbeat_period_ms,
                 "at_bring_up": "; ".join(n for n in self.bringup_errors
                                          if n.startswith(self._who(k) + ":")) or "no error"}
            if self.fw == "0.6":
                d["active_errors"] = (f"0x{self.active_errors[k]:08X} "
                                      f"({op.error_names(self.active_errors[k], self.fw)})"
                                      if self._got_err[k] else "no answer to Get_Error")
                d["disarm_reason"] = f"0x{self.disarm_reason[k]:08X}"
            out.append(d)
        return out

    def stats(self) -> dict[str, Any]:
        return {"cycles": self._cycle}
