"""What the real-drive profiles (``cia402``, ``odrive``) share: the pose source (the
localisation node's frames, or wheel odometry on the project's state estimator,
:class:`.pose.EstimatorOdometry`), the simulated localisation node's
heartbeat and plant-fault frames, a heartbeat consumer per drive, and the receive thread
used only while a bring-up step blocks (SDO, waiting for a state).

Per tick a subclass stores both wheels' speeds (``_wl``/``_wr``, rad/s in the paper's
convention) and, where odometry runs on the wheel positions, both positions (``_q``, rad,
unwrapped), and calls :meth:`_try_complete` on the frame that may complete the cycle.
"""

from __future__ import annotations

import contextlib
import importlib
from array import array
import threading
import time
from typing import Any, Callable, Iterator

import can

from wmr_hil.control.signals import Measurement
from wmr_hil.exceptions import LinkInitializationError

from .drives_config import WHEELS
from .pose import EstimatorOdometry, LocalisationClient, localisation_ids
from .profile import DriveProfile
from .senders import FeedbackBudget

#: cycles whose send times are kept for the plant-lag supervision (older: the lag is at
#: least the span of the ring)
_TX_RING = 4096

class RealDriveProfile(LocalisationClient, DriveProfile):
    """Base of the profiles that talk to one drive (node) per wheel. A subclass's config has
    ``wheels``, ``pose``, ``sim`` (:mod:`.drives_config`), ``heartbeat_period_ms`` and
    ``heartbeat_timeout_s``; its own section and its packaged link config are named as the
    profile (``[NAME]``, ``configs/can/NAME.toml``)."""

    SECTIONS = ("wheels", "pose", "sim")
    supervise_every_tick = True
    #: on the wall clock the drives send on their own clock (ODrive), not one answer per
    #: cycle sent: the plant's time is then when the latest complete feedback arrived
    own_clock_feedback = False
    #: the simulated side, ``"module:Class"`` (imported when asked for), made as
    #: ``Class(plant_factory, config, interface=, channel=, bitrate=, mode=, bus=, dt_s=)``
    SIM = ""

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        cls.SECTIONS = (cls.name, *RealDriveProfile.SECTIONS)
        cls.DEFAULT_LINK_CONFIG = f"{cls.name}.toml"

    # -- class side ------------------------------------------------------------------------
    @classmethod
    def make_sim(cls, settings: Any, plant_factory: Callable[[], Any], *,
                 bus: can.BusABC | None = None, dt_s: float = 1e-3) -> Any:
        module, _, name = cls.SIM.partition(":")
        s = settings
        return getattr(importlib.import_module(module), name)(plant_factory, s.profile_config, interface=s.interface,
                               channel=s.channel, bitrate=s.bitrate, mode=s.mode, bus=bus, dt_s=dt_s)

    @classmethod
    def describe_config(cls, settings: Any) -> list[str]:
        """The wheels and the pose source."""
        from .check import settings_head
        cfg = settings.profile_config
        wheels = ", ".join(f"{w.name} node {w.node_id} (direction {w.direction:+d}, gear {w.gear_ratio:g})"
                           for w in cfg.wheels.values())
        if cfg.pose.source == "can":
            pose = f"pose from localisation node {cfg.pose.localisation_node_id}"
        else:
            inp = cls.resolve_odometry_input(cfg)
            plural = {"position": "positions", "velocity": "velocities"}[inp]
            pose = (f"pose from odometry on the state estimator, from the drives' {plural} "
                    f"(pose.odometry_input = {cfg.pose.odometry_input})")
        return [f"{settings_head(settings)}, {wheels}; {pose}"]

    # -- instance side ---------------------------------------------------------------------
    def __init__(self, link: Any, config: Any):
        if config is None:
            raise LinkInitializationError(
                f"link.profile {self.name}: no [{self.name}] configuration was loaded")
        super().__init__(link, config)
        heartbeat_timeout_s = config.heartbeat_timeout_s
        heartbeat_period_s = config.heartbeat_period_ms / 1e3
        self.wheels = [config.wheels[w] for w in WHEELS]
        self.use_pose = config.pose.source == "can"
        self._lockstep = link.settings.mode == "lockstep"
        self._loc_kind: dict[int, int] = {}
        if self.use_pose:
            loc = localisation_ids(config.pose.localisation_node_id)
            self._pose_xy_id, self._pose_th_id, self._loc_hb_id = loc["PoseXY"], loc["PoseTheta"], loc["Heartbeat"]
            self._pf_ids = {"PlantFaultMass": loc["PlantFaultMass"], "PlantFaultLoss": loc["PlantFaultLoss"]}
        else:
            self._pose_xy_id = self._pose_th_id = self._loc_hb_id = -1
        #: odometry from the wheel positions (where the drives report them), else velocities
        self.odo_from_position = self.resolve_odometry_input(config) == "position"
        self._odo: EstimatorOdometry | None = None
        #: the feedback frames this host's cycles explain (two senders: senders.py); a subclass sets it
        self._budget: FeedbackBudget | None = None
        #: this cycle's wheel positions (rad, the paper's sense, unwrapped), when used
        self._q: list[float | None] = [None, None]
        self._wl: float | None = None
        self._wr: float | None = None
        self._pxy: tuple | None = None
        self._pth: tuple | None = None
        self._cycle = 0
        self._last_c: int | None = None
        self._c0 = 0
        self._expect: int | None = None
        self._tx_wall = 0.0
        #: wall clock: the cycles answered since the cyclic start (by the pose counter where
        #: there is one, else the completions) and the send time of each recent cycle
        self._answered = 0
        self._tx_ring = array("q", bytes(8 * _TX_RING))
        self._cyclic_ns = 0
        self._last_tx_ns = 0
        self._prev_tx_ns = 0
        self._cyclic = False
        self.loc_state: dict[str, int] | None = None
        self._hb_last = [0, 0]
        self._hb_active = [0.0, 0.0]
        self._hb_cap_s = heartbeat_period_s
        self._last_rx_ts = 0.0
        self._hb_deadline = float("inf")
        self._hb_timeout_s = heartbeat_timeout_s
        self._hb_timeout_ns = int(heartbeat_timeout_s * 1e9)

    @staticmethod
    def reports_position(config: Any) -> bool:
        """Whether the drives report their position every cycle (a subclass says)."""
        return False

    @classmethod
    def resolve_odometry_input(cls, config: Any) -> str | None:
        """What ``pose.source = "odometry"`` integrates with this config: ``position`` or
        ``velocity`` (``auto``: the positions where every cycle reports them); None with the
        pose from the bus."""
        if config.pose.source != "odometry":
            return None
        inp = config.pose.odometry_input
        if inp == "auto":
            return "position" if cls.reports_position(config) else "velocity"
        return inp

    @property
    def odometry_input(self) -> str | None:
        """What ``pose.source = "odometry"`` integrates: ``position`` or ``velocity``."""
        return None if self.use_pose else ("position" if self.odo_from_position else "velocity")

    def _who(self, k: int) -> str:
        w = self.wheels[k]
        return f"{self.name} drive {w.name} (node {w.node_id})"

    # -- bring-up ---------------------------------------------------------------------------
    def attach(self) -> None:
        """Find the drives (:meth:`_find_drives`, a receive thread running) and, with
        ``pose.source = "can"``, the localisation node's heartbeat."""
        deadline = time.monotonic() + self.link.settings.start_timeout_s
        with self.pumping():
            self._find_drives(deadline)
            self._wait_localisation(deadline)
        self.link.clear_failure()

    def start(self) -> Measurement:
        """The profile's bring-up (:meth:`_bring_up`, a receive thread running), the first
        pose; then the cyclic phase."""
        self._cyclic = False
        self._hb_deadline = float("inf")
        self._new_start()
        self._pxy = self._pth = None
        with self.pumping():
            wl, wr = self._bring_up()
            x, y, th = self._initial_pose(self.config.state_timeout_s)
        return self._begin_cyclic(x, y, th, wl, wr)

    def _find_drives(self, deadline: float) -> None:
        """Attach: every drive answers (by ``deadline``, monotonic)."""
        raise NotImplementedError

    def _new_start(self) -> None:
        """Start: the subclass's state of a new bring-up."""

    def _bring_up(self) -> tuple[float, float]:
        """Start: bring the drives to where they take torque; the first wheel speeds."""
        raise NotImplementedError

    # -- bring-up helpers ------------------------------------------------------------------
    @contextlib.contextmanager
    def pumping(self) -> Iterator[None]:
        """A receive thread while a blocking bring-up step runs; the cyclic phase receives
        on the caller's thread only."""
        stop = threading.Event()
        lk = self.link

        def run() -> None:
            while not stop.is_set():
                lk.receive(0.005)

        th = threading.Thread(target=run, name=f"{self.name}-bringup", daemon=True)
        th.start()
        try:
            yield
        finally:
            stop.set()
            th.join()

    def _wait(self, cond: Callable[[], bool], timeout_s: float, what: Callable[[], str]) -> None:
        end = time.monotonic() + timeout_s
        while not cond():
            self.link.raise_failure()
            if time.monotonic() > end:
                raise LinkInitializationError(f"{what()} within {timeout_s} s")
            time.sleep(0.001)

    def _attach_until(self, done: Callable[[], bool], deadline: float, what: Callable[[], str]) -> None:
        """Set-up (a receive thread running): poll ``done`` until ``deadline`` (monotonic),
        watching a node process the link started; then the error ``what()``."""
        while not done():
            self.link.check_process()
            if time.monotonic() > deadline:
                raise LinkInitializationError(what())
            time.sleep(0.002)

    def _begin_cyclic(self, x: float, y: float, th: float, wl: float, wr: float) -> Any:
        lk = self.link
        if not self.use_pose:  # the estimator's wheel odometry, from this first reading
            q = self._q if self.odo_from_position else (None, None)
            if self.odo_from_position and None in q:
                raise LinkInitializationError(f"{self.name}: no wheel position at the start "
                                              "(pose.odometry_input needs it)")
            self._odo = EstimatorOdometry(lk.robot, lk.dt_s, x, y, th, wl, wr, q[0], q[1])
        self._q = [None, None]
        if self._budget is not None:
            self._budget.reset()
        # the last pose seen (a simulated bench on its own clock may have stepped already);
        # in lockstep cycle k's pose carries the start's counter + k, wherever a node of
        # another make starts it
        self._last_c = self._c0 = self._pth[1] if self._pth is not None else 0
        self._wl = self._wr = None
        self._pxy = self._pth = None
        self._expect = None
        self._cycle = 0
        self._last_tx_ns = time.monotonic_ns()
        self._cyclic_ns = self._tx_ring[0] = self._last_tx_ns
        self._answered = 0
        now = time.monotonic_ns()
        self._hb_last = [now, now]
        self._hb_active = [0.0, 0.0]
        self._last_rx_ts = time.time()
        self._hb_deadline = now + self._hb_timeout_ns
        self._cyclic = True
        return self.link.complete(x, y, th, wl, wr, 0.0, 0.0, True)

    def on_frame(self, f: can.Message) -> bool:
        """A frame of the profile's own table (``self._kind``) goes to :meth:`_on_own`, any
        other to :meth:`_off_table` (the localisation node's, else unlisted); a bad payload
        is counted. True when it completed the cycle."""
        fid = f.arbitration_id
        k = None if (f.is_extended_id or f.is_remote_frame) else self._kind.get(fid)
        data = f.data
        try:
            if k is None:
                if not self._off_table(f, fid, data):
                    return False
            elif not self._on_own(f, fid, k, data):
                return False
        except ValueError:
            self.link.count("bad_payload")
            return False
        return self._try_complete(f)

    def _on_own(self, f: can.Message, fid: int, k: Any, data: bytes) -> bool:
        """Decode and supervise one frame of the profile's table (``k``: its entry there);
        False when it cannot complete the cycle. A bad payload raises ValueError."""
        raise NotImplementedError

    def _try_complete(self, f: can.Message) -> bool:
        """The cycle is complete when both wheels (and, from the bus, the pose of this cycle)
        are in: hand the measurement to the link."""
        if not self._cyclic or self._wl is None or self._wr is None:
            return False
        lk = self.link
        wl, wr = self._wl, self._wr
        if self.use_pose:
            pth, pxy = self._pth, self._pxy
            if pth is None or pxy is None:
                return False
            c = pth[1]
            if self._expect is not None:
                if c != self._expect:
                    lk.count("stale")
                    self._pth = None
                    return False
            elif self._last_c is not None and (c - self._last_c) & 0xFF != 1:
                step = (c - self._last_c) & 0xFF  # wall: cycles of the drives' own we never saw
                if step == 0 or step >= 128:
                    lk.count("stale" if step else "duplicate")
                    self._pth = None
                    return False
                lk.lost(step - 1)
                self._answered += step - 1
            self._answered += 1
            self._last_c = c
            x, y, th = pxy[0], pxy[1], pth[0]
        else:
            dt = lk.dt_s if self._lockstep else (self._last_tx_ns - self._prev_tx_ns) * 1e-9
            if self.odo_from_position:
                q = self._q
                ql, qr = q
                if ql is None or qr is None:
                    return False
                x, y, th = self._odo.update(wl, wr, dt, ql, qr)
                q[0] = q[1] = None
            else:
                x, y, th = self._odo.update(wl, wr, dt)
            self._answered += 1
        self._wl = self._wr = self._pxy = self._pth = None
        if self._lockstep:  # the drives' active time since their heartbeats (see supervise)
            d = f.timestamp - self._last_rx_ts
            if d > 0.0:
                d = min(d, self._hb_cap_s)
                a = self._hb_active
                a[0] += d
                a[1] += d
        self._last_rx_ts = f.timestamp
        lk.complete(x, y, th, wl, wr, f.timestamp, self._tx_wall, self._expect is not None)
        return True

    def _mark_tx(self) -> None:
        """Called by ``send_cycle`` as the cycle's last frame goes out."""
        self._cycle = c = self._cycle + 1
        if self._lockstep:
            self._expect = (self._c0 + c) & 0xFF
        self._tx_wall = time.time()
        now = time.monotonic_ns()
        self._prev_tx_ns, self._last_tx_ns = self._last_tx_ns, now
        self._tx_ring[c % _TX_RING] = now

    def plant_time_ns(self) -> int | None:
        """Wall clock: when (``time.monotonic_ns``) the plant was in the state of the latest
        measurement: the send time of the cycle it answers (each answer counted, or its pose
        counter), or, for drives on their own clock (a real plant's time is real time; what
        can fall behind is their reports), when that feedback arrived. None in lockstep or
        before the cyclic phase. Without a counter a lost answer counts as a late one."""
        if self._lockstep or not self._cyclic:
            return None
        if self.own_clock_feedback:
            return max(self.link.rx_monotonic_ns, self._cyclic_ns)
        n = self._answered
        c = self._cycle
        if n > c:
            n = c
        if c - n >= _TX_RING:  # older than the ring: at least its span behind
            n = c - _TX_RING + 1
        return self._tx_ring[n % _TX_RING]

    # -- heartbeat consumer ----------------------------------------------------------------
    def _heartbeat_seen(self, k: int, frame_ts: float) -> None:
        self._hb_last[k] = time.monotonic_ns()
        self._hb_active[k] = 0.0
        self._hb_deadline = min(self._hb_last) + self._hb_timeout_ns if self._cyclic else float("inf")

    def supervise(self, now_ns: int) -> None:
        """The heartbeat consumer. On the wall clock: a drive silent for the timeout. In
        lockstep, on the drives' own timeline: the time over which a drive kept answering
        (the answers' timestamps, each gap counted at most one heartbeat period) while its
        heartbeat did not come. A stall of this host, the simulated drives with it, is so
        not taken for a dead drive; a drive dead altogether is the response timeout."""
        if not self._cyclic:
            return
        if self._lockstep:
            a = self._hb_active
            k = 0 if a[0] >= a[1] else 1
            gap_s = a[k]
            if gap_s <= self._hb_timeout_s:
                return
        elif now_ns > self._hb_deadline:
            k = 0 if self._hb_last[0] <= self._hb_last[1] else 1
            gap_s = (now_ns - self._hb_last[k]) * 1e-9
        else:
            return
        self.link.fail(
            f"{self._who(k)}: no heartbeat for {gap_s * 1e3:.0f} ms (consumer timeout "
            f"{self.name}.heartbeat_timeout_s = {self._hb_timeout_s} s); stopping the run")
        self._hb_deadline = float("inf")
        self._cyclic = False

    def timeout_message(self, timeout_s: float, t_s: float) -> str:
        got = [n for n, v in (("left wheel", self._wl), ("right wheel", self._wr),
                              ("left position", self._q[0]), ("right position", self._q[1]),
                              ("PoseXY", self._pxy), ("PoseTheta", self._pth)) if v is not None]
        ids = ", ".join(str(w.node_id) for w in self.wheels)
        return (f"can: no feedback for cycle {self._cycle} from the {self.name} drives (nodes {ids}) "
                f"within link.response_timeout_s = {timeout_s} s (at t = {t_s:.6f} s; had "
                f"{', '.join(got) or 'no frame'})")
