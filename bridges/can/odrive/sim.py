"""Simulated ODrive axes (CAN Simple, firmware 0.5 or 0.6) serving the bench's plant.

Each axis answers what a real axis does: Clear_Errors, Set_Controller_Mode,
Set_Limits, Set_Axis_State (IDLE / CLOSED_LOOP_CONTROL), Set_Input_Torque (honoured only
in CLOSED_LOOP_CONTROL with torque control), Estop (axis error ESTOP_REQUESTED, IDLE), RTR
requests of its Get_ messages, and its cyclic Heartbeat.

Stepping (ODrive has no SYNC): in ``lockstep`` (simulation only, for tests) the bench steps
the plant once per pair of Set_Input_Torque (one per axis), then both axes send
Get_Encoder_Estimates and the localisation node the pose; in ``wall`` the axes run on their
own clock and send Get_Encoder_Estimates cyclically every ``odrive.encoder_rate_ms``,
stepping the plant by the elapsed time. A new run (the plant reset) begins when an axis
enters CLOSED_LOOP_CONTROL after the plant has moved.

Misbehaviour for tests (``[sim] misbehave``, per wheel, N = plant steps after the run's
start): ``axis_error@N`` (heartbeat axis error, axis to IDLE), ``heartbeat_stops@N``,
``no_heartbeat``, ``no_closed_loop`` (stays IDLE), ``boot_error`` (an axis error latched
from power-up, MOTOR_FAILED / DRV_FAULT, until Clear_Errors), ``slow@N`` (each cycle's step takes N ms:
axes slower than their clock, fewer cycles than ``encoder_rate_ms`` promises).
"""

from __future__ import annotations

import math
import time

import can

from ..bench import DriveOnBench, OnBench
from ..drives_config import WHEELS, WheelConfig
from . import proto as op
from .config import OdriveConfig


class SimOdriveAxis(DriveOnBench):
    def __init__(self, group: "SimOdriveAxes", wheel: WheelConfig, misbehave: str | None):
        super().__init__(group, wheel, misbehave)
        self.fw = group.cfg.firmware
        self.state = op.AXIS_IDLE
        self.error = 0
        self.disarm = 0  # the error bits of the last disarm (0.6 Get_Error)
        self.control_mode, self.input_mode = 0, 0
        self.torque = 0.0
        self.fresh = False
        self.pos_turns = group.cfg.sim.position_start_turns  # Pos_Estimate [motor turns]
        self.hb_silent = self.kind == "no_heartbeat"
        if self.kind == "boot_error":
            self.error = self.disarm = op.SIM_AXIS_ERROR[self.fw]
        b = self.bench
        fid = lambda c: op.frame_id(self.id, c)  # noqa: E731
        b.handlers[fid(op.SET_INPUT_TORQUE)] = self._on_torque
        b.handlers[fid(op.SET_AXIS_STATE)] = self._on_axis_state
        b.handlers[fid(op.SET_CONTROLLER_MODE)] = self._on_mode
        b.handlers[fid(op.SET_LIMITS)] = lambda m: None
        b.handlers[fid(op.CLEAR_ERRORS)] = self._on_clear
        b.handlers[fid(op.ESTOP)] = self._on_estop
        b.remote_handlers[fid(op.GET_ENCODER_ESTIMATES)] = lambda m: self.send_estimates()
        b.remote_handlers[fid(op.HEARTBEAT)] = lambda m: self._send_heartbeat()
        b.remote_handlers[fid(op.GET_IQ)] = lambda m: b.send(
            fid(op.GET_IQ), op.encode_pair_f32(self.torque / group.cfg.torque_constant_nm_per_a,
                                              self.applied() / group.cfg.torque_constant_nm_per_a))
        if self.fw == "0.6":
            b.remote_handlers[fid(op.GET_ERROR)] = lambda m: b.send(
                fid(op.GET_ERROR), op.encode_get_error(self.error, self.disarm))
            b.remote_handlers[fid(op.GET_TORQUES)] = lambda m: b.send(
                fid(op.GET_TORQUES), op.encode_pair_f32(self.torque, self.applied()))
        b.add_timer(self._heartbeat, group.cfg.heartbeat_period_ms / 1000.0)

    def _heartbeat(self, _now: float) -> float:
        if not self.hb_silent:
            self._send_heartbeat()
        return self.group.cfg.heartbeat_period_ms / 1000.0

    def _send_heartbeat(self) -> None:
        self.bench.send(op.frame_id(self.id, op.HEARTBEAT), op.encode_heartbeat(self.error, self.state, self.fw))

    def _on_torque(self, msg: can.Message) -> None:
        self.torque = op.decode_torque(msg.data)
        self.fresh = True
        self.group.on_torque()

    def _on_axis_state(self, msg: can.Message) -> None:
        want = op.decode_u32(msg.data, "Set_Axis_State")
        if want == op.AXIS_CLOSED_LOOP:
            if self.kind == "no_closed_loop" or self.error:
                return
            if self.state != op.AXIS_CLOSED_LOOP:
                self.bench.reset()
            self.state = op.AXIS_CLOSED_LOOP
        elif want == op.AXIS_IDLE:
            self.state = op.AXIS_IDLE
            self.torque = 0.0
        self._send_heartbeat()

    def _on_mode(self, msg: can.Message) -> None:
        self.control_mode, self.input_mode = op.decode_controller_mode(msg.data)

    def _on_clear(self, msg: can.Message) -> None:
        self.error = 0
        self._send_heartbeat()

    def _on_estop(self, msg: can.Message) -> None:
        self.error |= 0x4000 if self.fw == "0.5" else 0x2000000
        self.state = op.AXIS_IDLE
        self._send_heartbeat()

    def applied(self) -> float:
        """Motor torque applied over the coming step: the setpoint in closed loop, torque control."""
        ok = self.state == op.AXIS_CLOSED_LOOP and self.control_mode == op.CONTROL_TORQUE and not self.error
        return self.torque if ok else 0.0

    def wheel_speed(self) -> float:
        m = self.bench.m
        return m.wheel_left_radps if self.wheel.name == "left" else m.wheel_right_radps

    def send_estimates(self) -> None:
        if self.bench.m is None:
            return
        vel = self.wheel.motor_speed(self.wheel_speed()) / (2.0 * math.pi)
        self.bench.send(op.frame_id(self.id, op.GET_ENCODER_ESTIMATES),
                        op.encode_encoder_estimates(self.pos_turns, vel))

    def after_step(self, h_s: float, n: int) -> None:
        # the trapezoid of the wheel speed over the step (exact for the paper's plant)
        p = self.bench.m_prev
        w = self.wheel_speed()
        w0 = w if p is None else (p.wheel_left_radps if self.wheel.name == "left" else p.wheel_right_radps)
        self.pos_turns += self.wheel.motor_speed(0.5 * (w0 + w)) * h_s / (2.0 * math.pi)
        if self.after and n == self.after:
            if self.kind == "axis_error":
                self.error |= op.SIM_AXIS_ERROR[self.fw]
                self.disarm = self.error
                self.state = op.AXIS_IDLE
                self._send_heartbeat()
            elif self.kind == "heartbeat_stops":
                self.hb_silent = True


class SimOdriveAxes(OnBench):
    """The two simulated axes of one bench (the ``odrive`` profile's simulated side)."""

    def add_drives(self, cfg: OdriveConfig, mode: str, dt_s: float) -> None:
        self.mode = mode
        self.dt_s = dt_s
        self.axes = [SimOdriveAxis(self, cfg.wheels[w], cfg.sim.misbehave.get(w)) for w in WHEELS]
        self.bench.on_reset.append(self._on_reset)
        if mode == "wall":
            self.bench.add_timer(self._cyclic, cfg.encoder_rate_ms / 1000.0)

    def _on_reset(self) -> None:
        for a in self.axes:
            a.pos_turns = self.cfg.sim.position_start_turns
            a.fresh = False

    def _step(self, h: float) -> None:
        a, b = self.axes
        bench = self.bench
        if bench.step(a.wheel.wheel_torque(a.applied()), b.wheel.wheel_torque(b.applied()), h) is None:
            for ax in self.axes:
                ax.error |= op.SIM_AXIS_ERROR[ax.fw]
                ax.state = op.AXIS_IDLE
                ax._send_heartbeat()
            return
        n = bench.steps
        for ax in self.axes:
            ax.after_step(h, n)
        for ax in self.axes:
            ax.send_estimates()
        bench.send_pose(n & 0xFF)

    def on_torque(self) -> None:
        """Lockstep: one plant step per pair of torque commands (one per axis)."""
        if self.mode != "lockstep" or not all(a.fresh for a in self.axes):
            return
        if not any(a.state == op.AXIS_CLOSED_LOOP for a in self.axes) or self.bench.m is None:
            for a in self.axes:
                a.fresh = False
            return
        for a in self.axes:
            a.fresh = False
        self._step(self.dt_s)

    def _cyclic(self, _now: float) -> float:
        period = self.cfg.encoder_rate_ms / 1000.0
        for a in self.axes:
            if a.kind == "slow":  # a step that takes N ms: the axes fall behind their clock
                time.sleep(a.after * 1e-3)
        if any(a.state == op.AXIS_CLOSED_LOOP for a in self.axes) and self.bench.m is not None:
            self._step(self.bench.step_h(period))
        return period

