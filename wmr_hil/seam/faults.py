"""The fault layer: one scheduled, seeded fault library that wraps any link.

A :class:`FaultLayer` is a :class:`~wmr_hil.seam.link.Link` around a link. Each tick it

1. drives the plant-side channels (the paper's Delta_v, Delta_omega as loss fractions;
   the mass and inertia profiles) through the plant's own inputs;
2. applies actuator faults to the torque commands on their way out;
3. applies bus faults to the command and measurement samples (loss, burst loss, delay,
   reordering, corruption) — on CAN, frame-level faults (error frames, bus-off) are
   handed to the CAN link's bus wrapper, so they sit exactly at the bus interface;
4. applies sensor faults to the measurement on its way in.

Every fault has a channel, a kind, a window ``[start_s, end_s)``, a magnitude profile
(step, ramp, sinusoid) and a seed; the same seed gives the same run. What each fault did
is kept in :attr:`FaultLayer.injected` (plant channels), :attr:`applied_torques` and
:attr:`true_measurement`, which the loop records beside the signals they touched.
"""

from __future__ import annotations

import collections
import math
from typing import Any, Iterable, Mapping

from wmr_hil.exceptions import ConfigError, UnsupportedChannelError
from wmr_hil.seam.frames import (BusFaultCapable, FrameFaultCapable, FrameFaultSpec,
                                   burst_lost)
from wmr_hil.seam.link import Link
from wmr_hil.control.kinematics import body_from_wheels
from wmr_hil.control.params import RobotParams
from wmr_hil.seam.realise import realise
from wmr_hil.seam.faultspec import (  # noqa: F401 (the fault vocabulary's names, re-exported)
    ACTUATOR_CHANNELS, ACTUATOR_KINDS, SENSOR_SIGNALS, SENSOR_GROUPS, SENSOR_CHANNELS, SENSOR_KINDS, BUS_CHANNEL, BUS_KINDS, CAN_BUS_KINDS, PLANT_KIND, _IDX, FaultSpec, check_spec, _Active, frame_fault, _summed)
from wmr_hil.control.signals import PLANT_CHANNELS, Measurement

class FaultLayer(Link):
    """Wraps ``inner`` and applies ``faults`` (FaultSpec list) on every tick. ``robot``
    (the controller's model) gives the wheel geometry for encoder faults, and the nominal
    mass and inertia of an emulated mass or inertia change (:mod:`wmr_hil.seam.realise`)."""

    time_mode = "lockstep"

    def __init__(self, inner: Link, faults: Iterable[FaultSpec], dt_s: float,
                 robot: RobotParams | None = None, scenario: str | None = None,
                 sensors: Any = None):
        self.inner = inner
        #: the sensor model (:mod:`wmr_hil.sensing.sensors`) between the plant's true state and
        #: what the faults act on; None: the true state (ideal sensing)
        self.sensors = sensors
        self.robot = robot if robot is not None else RobotParams()
        self.name = inner.name
        self.time_mode = inner.time_mode
        self.plant_channels = inner.plant_channels
        self.specs = list(faults)
        self.dt_s = dt_s
        problems = [p for f in self.specs for p in check_spec(f)]
        if problems:
            raise ConfigError(problems)
        self._check_link(scenario)
        self.t = 0.0
        self._plant: dict[str, list] = {}
        for f in self.specs:
            if f.category == "plant":
                self._plant.setdefault(f.channel, []).append(f.magnitude().compile())
        emulated = self.realisation.emulated
        self._plant_items = [(c, fns, inner.plant_input_setter(c)) for c, fns in self._plant.items()
                             if c not in emulated]
        #: per plant channel, one function of t (several schedule entries summed in order)
        self._plant_fns = [(c, fns[0] if len(fns) == 1 else _summed(fns), setter)
                           for c, fns, setter in self._plant_items]
        self.injected = {c: 0.0 for c in self._plant}
        self._last_set: dict[str, float | None] = {c: None for c in self._plant}
        # emulated mass / inertia: torque sum and difference scaled by m/(m+dm), I/(I+dI)
        self._emul_items = [(c, self._plant[c]) for c in emulated]
        self._emul_names = frozenset(emulated)
        self._emulating = bool(emulated)
        self._k_sum = self._k_diff = 1.0
        self._act = [_Active(f, dt_s) for f in self.specs if f.category == "actuator"]
        self._sens = [_Active(f, dt_s) for f in self.specs if f.category == "sensor"]
        # each direction has its own state and random stream (commands out, samples in)
        bus = [f for f in self.specs if f.category == "bus" and f.kind in BUS_KINDS]
        #: on a CAN bus in a wall-clock run the bus faults act on frames, through the
        #: link's python-can bus wrapper; elsewhere (and in lockstep, where a lost SYNC
        #: would stop the plant's time) on the samples
        self.frame_level = bool(bus) and isinstance(inner, FrameFaultCapable) \
            and inner.time_mode == "wall"
        self._frame_counts: Mapping[str, int] = {}
        if self.frame_level:
            self._frame_counts = inner.install_frame_faults(  # type: ignore[union-attr]
                [frame_fault(f, "rx") for f in bus],
                [frame_fault(f, "tx") for f in bus if f.kind != "reorder"])
            bus = []
        self._bus_out = [_Active(f, dt_s) for f in bus if f.kind != "reorder"]
        self._bus = [_Active(f, dt_s, stream=1) for f in bus]
        self._can = [f for f in self.specs if f.category == "bus" and f.kind in CAN_BUS_KINDS]
        self._passthrough = not (self._act or self._sens or self._bus) and sensors is None
        self.applied_torques = (0.0, 0.0)
        self._delivered = (0.0, 0.0)
        self.true_measurement: Measurement | None = None
        self._out: Measurement | None = None
        self.counters = collections.Counter()
        self._can_due = sorted(((f.start_s, f.kind) for f in self._can), reverse=True)
        if self._can:
            self.inner.install_bus_faults(tuple(f.kind for f in self._can))  # type: ignore[attr-defined]

    def _check_link(self, scenario: str | None) -> None:
        """Refuse at start what this link cannot carry; decide what is emulated."""
        self.realisation = realise(self.specs, self.inner, self.robot, scenario)
        can_faults = [f for f in self.specs if f.category == "bus" and f.kind in CAN_BUS_KINDS]
        if can_faults and not isinstance(self.inner, BusFaultCapable):
            kinds = ", ".join(sorted({f.kind for f in can_faults}))
            where = ", ".join(f.where for f in can_faults)
            raise UnsupportedChannelError(
                f"scenario {scenario + ' ' if scenario else ''}cannot run on this plant: {where}: "
                f"bus fault(s) {kinds} exist only on a CAN bus; link '{self.inner.name}' "
                f"cannot carry them (CAN-only kinds: {', '.join(CAN_BUS_KINDS)}); to run it, "
                f"use --plant can")

    # -- the tick -------------------------------------------------------------------------

    def begin_tick(self, t: float) -> None:
        """Called by the loop before the controller runs: sets the time and the plant
        channels for ``[t, t + dt)``."""
        self.t = t
        if self.frame_level:
            self.inner.set_fault_time(t)  # type: ignore[attr-defined]
        due = self._can_due
        while due and due[-1][0] <= t:
            _, kind = due.pop()
            self.counters[f"can_{kind}"] += 1
            self.inner.trigger_bus_fault(kind)  # type: ignore[attr-defined]
        inj = self.injected
        last = self._last_set
        for c, fn, setter in self._plant_fns:
            v = fn(t)
            inj[c] = v
            if v != last[c]:
                setter(v)
                last[c] = v
        if self._emulating:
            self._emulate(t)

    def _emulate(self, t: float) -> None:
        """The emulated channels' values for ``[t, t + dt)`` -> the torque scale factors."""
        inj, changed = self.injected, False
        for c, fns in self._emul_items:
            v = 0.0
            for fn in fns:
                v += fn(t)
            if v != inj[c]:
                inj[c] = v
                changed = True
        if changed:
            m, i = self.robot.mass_kg, self.robot.inertia_kgm2
            # only the emulated channels: a native one already reaches the plant through its
            # input (a native mass with an emulated inertia must not scale the torque sum)
            emul = self._emul_names
            dm = inj["delta_mass_kg"] if "delta_mass_kg" in emul else 0.0
            di = inj["delta_inertia_kgm2"] if "delta_inertia_kgm2" in emul else 0.0
            if not (m + dm > 0 and i + di > 0):
                raise ConfigError(f"{'delta_mass_kg' if not m + dm > 0 else 'delta_inertia_kgm2'}: "
                                  f"m + dm = {m + dm!r} kg, I + dI = {i + di!r} kg m^2 at t = {t} s; "
                                  "both must stay > 0")
            self._k_sum = m / (m + dm)
            self._k_diff = i / (i + di)

    def start(self) -> Measurement:
        m = self.inner.start()
        self.true_measurement = m
        if self.sensors is not None:
            m = self.sensors.start(m)
        self._out = m
        return m

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        cmd = self.command(tau_left_nm, tau_right_nm)
        return self.deliver(cmd[0], cmd[1], dt_s)

    def command(self, tau_left_nm: float, tau_right_nm: float) -> tuple[float, float]:
        """The torques that reach the drives at this tick: actuator and bus faults on the
        command sample (recorded as ``applied_torques``)."""
        if self._passthrough:
            cmd = (tau_left_nm, tau_right_nm)
            self.applied_torques = cmd
            return cmd
        t = self.t
        tau = [tau_left_nm, tau_right_nm]
        for a in self._act:
            i = a.idx[0]
            if not (a.a <= t < a.b):
                a.held = None
                continue
            k = a.kind
            if k == "loss_of_effectiveness":
                tau[i] *= 1.0 - a.mag(t)
            elif k == "bias":
                tau[i] += a.mag(t)
            elif k == "saturation":
                lim = abs(a.mag(t))
                tau[i] = min(lim, max(-lim, tau[i]))
            elif k == "stuck":  # at `value` if given, else at what it had at the onset
                if a.held is None:
                    a.held = a.spec.value if a.spec.value != 0.0 else self._delivered[i]
                tau[i] = a.held
            elif k == "dropout":  # the command does not arrive: the drive keeps the last one
                if a.lost():
                    tau[i] = self._delivered[i]
                    a.count += 1
        cmd = (tau[0], tau[1])
        for b in self._bus_out:
            if not (b.a <= t < b.b):
                continue
            if b.kind in ("loss", "burst_loss", "corruption") and b.lost():
                cmd = self._delivered
                self.counters[f"cmd_{b.kind}"] += 1
            elif b.kind == "delay":
                b.queue.append(cmd)
                cmd = b.queue.popleft() if len(b.queue) > b.n else self._delivered
        self._delivered = cmd
        self.applied_torques = cmd
        return cmd

    def deliver(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        """Send the (already faulted) torques (scaled when the mass or inertia is emulated);
        bus and sensor faults on the measurement."""
        if self._emulating:  # eq. 10 at the interface: see wmr_hil.seam.realise
            s = self._k_sum * (tau_left_nm + tau_right_nm)
            d = self._k_diff * (tau_left_nm - tau_right_nm)
            tau_left_nm = 0.5 * (s + d)
            tau_right_nm = 0.5 * (s - d)
        if self._passthrough:
            m = self.inner.exchange(tau_left_nm, tau_right_nm, dt_s)
            self.true_measurement = m
            return m
        cmd = (tau_left_nm, tau_right_nm)
        t = self.t
        m = self.inner.exchange(cmd[0], cmd[1], dt_s)
        self.true_measurement = m
        if self.sensors is not None:
            m = self.sensors.sense(m)
        t1 = t + dt_s
        # bus faults on the measurement sample
        prev = self._out
        for b in self._bus:
            if not (b.a <= t1 < b.b):
                b.burst_left, b.held = (0, None) if b.kind == "reorder" else (b.burst_left, b.held)
                continue
            k = b.kind
            if k in ("loss", "burst_loss", "corruption"):
                if b.lost():
                    m = prev
                    self.counters[f"meas_{k}"] += 1
            elif k == "delay":
                b.queue_in.append(m)
                m = b.queue_in.popleft() if len(b.queue_in) > b.n else prev
            elif k == "reorder":
                # sample k is overtaken by sample k+1 and arrives after it, one tick late:
                # tick k sees the old sample, k+1 the newer one, k+2 the older one again
                st = b.burst_left
                if st == 1:
                    b.burst_left = 2
                elif st == 2:
                    m, b.held, b.burst_left = b.held, None, 0
                    self.counters["meas_reordered"] += 1
                elif b.rng.random() < b.p:
                    b.held, m, b.burst_left = m, prev, 1
        # sensor faults
        if self._sens:
            m = self._sense(m, t1)
        self._out = m
        return m

    def _sense(self, m: Measurement, t: float) -> Measurement:
        vals = list(m)
        wheels_touched = False
        for s in self._sens:
            if not (s.a <= t < s.b):
                s.held = None
                s.queue.clear()
                continue
            k = s.kind
            idx = s.idx
            if k in ("bias", "drift"):
                mag = s.mag(t)
                for i in idx:
                    vals[i] += mag
            elif k == "noise":
                sigma = s.mag(t)
                for i in idx:
                    vals[i] += s.rng.gauss(0.0, sigma)
            elif k == "stuck":
                if s.held is None:
                    s.held = [vals[i] for i in idx]
                for j, i in enumerate(idx):
                    vals[i] = s.held[j]
            elif k == "nan":
                for i in idx:
                    vals[i] = math.nan
            elif k == "delay":
                s.queue.append([vals[i] for i in idx])
                old = s.queue.popleft() if len(s.queue) > s.n else s.queue[0]
                for j, i in enumerate(idx):
                    vals[i] = old[j]
            elif k == "dropout":
                if s.held is None:
                    s.held = [vals[i] for i in idx]
                if s.lost():
                    s.count += 1
                    for j, i in enumerate(idx):
                        vals[i] = s.held[j]
                else:
                    s.held = [vals[i] for i in idx]
            if any(i in (6, 7) for i in idx):
                wheels_touched = True
        if wheels_touched:  # the controller's v, omega come from the encoders
            vals[4], vals[5] = body_from_wheels(vals[6], vals[7], *self._geometry())
        return type(m)(*vals)  # a Measurement, or a sensor model's Sensed

    def _geometry(self) -> tuple[float, float]:
        return self.robot.wheel_radius_m, self.robot.half_track_m

    # -- seam -----------------------------------------------------------------------------

    def set_plant_input(self, channel: str, value: float) -> None:
        self.inner.set_plant_input(channel, value)

    def describe(self) -> dict[str, Any]:
        return self.inner.describe()

    def command_zero(self) -> None:
        self.inner.command_zero()

    def shutdown(self) -> None:
        self.inner.shutdown()

    def stats(self) -> dict[str, int]:
        out = dict(self.counters)
        out.update(self._frame_counts)
        for a in self._act + self._sens:
            if a.count:
                out[f"{a.spec.channel}_{a.kind}"] = a.count
        return out

    # -- the truth at this tick, for the oracle's handle only (control/oracle.py) ---------

    def actuator_truth(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((effectiveness left, right), (bias left, right) N m) of the active actuator
        faults at this tick (stuck, saturation and dropout are not invertible)."""
        t = self.t
        eff = [1.0, 1.0]
        bias = [0.0, 0.0]
        for a in self._act:
            if not (a.a <= t < a.b):
                continue
            i = ACTUATOR_CHANNELS.index(a.spec.channel)
            if a.kind == "loss_of_effectiveness":
                eff[i] *= 1.0 - a.mag(t)
            elif a.kind == "bias":
                bias[i] += a.mag(t)
        return (eff[0], eff[1]), (bias[0], bias[1])

    def sensor_truth(self) -> dict[str, float]:
        """Additive sensor faults (bias, drift) active at this tick, per measurement field."""
        t = self.t  # the sample the controller holds was faulted at this time
        out: dict[str, float] = {}
        for s in self._sens:
            if s.kind not in ("bias", "drift") or not (s.a <= t < s.b):
                continue
            ch = s.spec.channel
            for name in SENSOR_GROUPS.get(ch, (ch,)):
                out[name] = out.get(name, 0.0) + s.mag(t)
        return out
