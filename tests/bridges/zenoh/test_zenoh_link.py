"""The zenoh link and plant node over loopback: controller and node in two processes.

Every session here listens/connects on tcp/127.0.0.1:<free port> with multicast and gossip
scouting off (wmr_hil.bridges.zenoh.session_config forces it). Waits are bounded readiness
handshakes (deadline loops), never sleeps used as assertions.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from wmr_hil.bridges import zenoh as zb  # noqa: E402
from wmr_hil.control.controllers import Controller, ControllerSpec  # noqa: E402
from wmr_hil.exceptions import (LinkInitializationError, LinkTimeoutError,  # noqa: E402
                                UnsupportedChannelError)
from wmr_hil.run.loop import run_lockstep  # noqa: E402
from wmr_hil.control.metrics import MetricsAccumulator  # noqa: E402
from wmr_hil.control.params import InitialState, RobotParams  # noqa: E402
from wmr_hil.seam.reference import ReferencePlantLink  # noqa: E402
from wmr_hil.seam.schedule import Schedule  # noqa: E402
from wmr_hil.seam.schedule import ScheduledChannel as SC  # noqa: E402
from wmr_hil.run.telemetry import TelemetryPublisher  # noqa: E402
from wmr_hil.control.trajectories import Circle  # noqa: E402

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[3]

#: lockstep over zenoh vs in-process: float64 on the wire, same arithmetic -> equal;
#: the documented tolerance (docs/zenoh.md) leaves room for nothing but rounding.
TOL = 1e-12


def controller():
    g = dict(kp_v=150, ki_v=0.01, kd_v=0.001, kp_omega=50, ki_omega=0.1, kd_omega=0.001)
    spec = ControllerSpec("ftc", True, True, 5, 5, 0.2, g, v_max_mps=3, omega_max_radps=3)
    return Controller(spec, Circle(), 1e-3)


def schedule():
    return Schedule([SC("v_loss_frac", "sinusoid", start_s=3, amplitude=0.25, omega_radps=1.0),
                     SC("omega_loss_frac", "step", start_s=3, value=0.3)])


def run(link, duration_s=10.0, **kw):
    return run_lockstep(link, controller(), schedule(), 1e-3, duration_s,
                        MetricsAccumulator(1.0, duration_s, 3.0), **kw)


def side_session(connect: list[str]) -> zenoh.Session:
    """A third party (spy, attacker, watcher) on loopback."""
    cfg = zb.session_config(listen=[zb.loopback_endpoint(zb.free_port())], connect=connect,
                            connect_timeout_s=5.0)
    return zenoh.open(cfg)


def until(pred, timeout_s=5.0, what="condition"):
    """Bounded wait for a readiness condition (not a timing assertion)."""
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.002)


def assert_same(a: dict, b: dict, tol=TOL):
    assert a.keys() == b.keys()
    for k in a:
        if a[k] is None or b[k] is None or isinstance(a[k], (str, bool)):
            assert a[k] == b[k], k
        else:
            assert abs(a[k] - b[k]) <= tol * max(1.0, abs(b[k])), (k, a[k], b[k])


# ---------------------------------------------------------------------- equivalence

def test_lockstep_two_processes_matches_reference_plant():
    # 4 s: the fault (3 s) and a second of the reaction to it, as in the FMU test below
    ref = run(ReferencePlantLink(RobotParams(), InitialState()), duration_s=4.0)
    link = zb.ZenohLink(RobotParams(), InitialState(), 1e-3, node="process", plant="reference")
    pid = link.node_pid
    assert pid is not None and pid != os.getpid()
    res = run(link, duration_s=4.0)
    assert res.completed and res.ticks == 4000
    assert_same(res.metrics, ref.metrics)
    assert_same(res.observer, ref.observer)
    assert link.stats()["rx"] == 4001 and link.lost == 0 and link.malformed == 0
    # the node process was stopped by the link's shutdown
    assert link._proc.returncode is not None


@pytest.mark.fmu
def test_lockstep_over_zenoh_matches_fmu_link():
    fmu = pytest.importorskip("wmr_hil.bridges.fmu")
    try:
        direct = fmu.FmuLink(RobotParams(), InitialState())
    except Exception as exc:  # no compiler / FMU on this machine
        pytest.skip(f"FMU not available: {exc}")
    ref = run(direct, duration_s=4.0)
    res = run(zb.ZenohLink(RobotParams(), InitialState(), 1e-3, node="process", plant="fmu"),
              duration_s=4.0)
    assert res.completed
    assert_same(res.metrics, ref.metrics)
    assert_same(res.observer, ref.observer)


def test_thread_node_and_plant_inputs_ride_in_the_sync():
    with zb.ZenohLink(dt_s=1e-3, node="thread", plant="reference") as link:
        ref = ReferencePlantLink(RobotParams(), InitialState())
        assert link.start() == ref.start()
        for k in range(200):
            if k == 50:
                link.set_plant_input("v_loss_frac", 0.3)
                ref.set_plant_input("v_loss_frac", 0.3)
                link.set_plant_input("delta_mass_kg", 2.0)
                ref.set_plant_input("delta_mass_kg", 2.0)
            assert link.exchange(1.0, 0.4, 1e-3) == ref.exchange(1.0, 0.4, 1e-3)
        with pytest.raises(UnsupportedChannelError, match="no plant-side channel 'grip'"):
            link.set_plant_input("grip", 1.0)
    link.shutdown()  # idempotent


# ---------------------------------------------------------------------- telemetry

def test_telemetry_received_by_a_separate_session():
    tel = TelemetryPublisher(robot_id="wmr1", every_n_ticks=10)
    got: list[dict] = []
    done = threading.Event()

    def on(sample):
        got.append(json.loads(sample.payload.to_string()))
        if got[-1].get("final"):
            done.set()

    watcher = side_session([tel.endpoint])
    try:
        sub = watcher.declare_subscriber("wmr/*/telemetry", on)
        until(lambda: tel._pub._pub.matching_status.matching, what="telemetry subscriber")
        link = zb.ZenohLink(dt_s=1e-3, node="thread", plant="reference")
        res = run(link, duration_s=1.0, telemetry=tel)
        assert res.completed
        assert done.wait(5.0), "final telemetry message not received"
        ticks = [m for m in got if not m.get("final")]
        assert len(ticks) == 100 and [m["seq"] for m in ticks] == list(range(100))
        assert [m["tick"] for m in ticks] == list(range(0, 1000, 10))
        last = ticks[-1]
        assert set(last["pose"]) == {"x_m", "y_m", "theta_rad"}
        assert {"ex_m", "ey_m", "etheta_rad", "ep_m"} <= set(last["errors"])
        assert {"dv_hat_mps", "domega_hat_radps"} <= set(last["fault_estimates"])
        assert got[-1]["completed"] is True and got[-1]["metrics"] == json.loads(json.dumps(res.metrics))
        sub.undeclare()
    finally:
        watcher.close()
        tel.close()


def test_publish_with_plain_values_decimates_and_survives_nan():
    tel = TelemetryPublisher(every_n_ticks=3)
    got = []
    watcher = side_session([tel.endpoint])
    try:
        watcher.declare_subscriber(tel.key, lambda s: got.append(json.loads(s.payload.to_string())))
        until(lambda: tel._pub._pub.matching_status.matching, what="telemetry subscriber")
        sent = [tel.publish(k * 1e-3, (k, 0.0, float("nan")), {"ep_m": 0.1}, {"dv_hat_mps": 0.0},
                            {"late_us_p99": 12.5}) for k in range(9)]
        assert sent == [True, False, False] * 3
        until(lambda: len(got) == 3, what="3 telemetry messages")
        assert got[1]["pose"] == {"x_m": 3, "y_m": 0.0, "theta_rad": None}
        assert got[2]["timing"] == {"late_us_p99": 12.5}
    finally:
        watcher.close()
        tel.close()


# ---------------------------------------------------------------------- bad input

def test_malformed_payloads_are_counted_and_ignored_by_both_ends():
    link = zb.ZenohLink(dt_s=1e-3, node="process", plant="reference")
    evil = side_session(link.connect_endpoints + link.listen_endpoints)
    try:
        link.start()
        k = link.keys
        pubs = {key: evil.declare_publisher(key) for key in (k.sync, k.cmd, k.faults, k.state)}
        until(lambda: all(p.matching_status.matching for p in pubs.values()), what="evil publishers matched")
        junk = [b"", b"\x01", b"\x09\x02" + bytes(33), b"\x01\x02" + bytes(3),
                zb.encode_cmd(1, 0.0, 0.0)[:-2]]
        for key in (k.sync, k.cmd, k.faults):
            for j in junk:
                pubs[key].put(j)
        pubs[k.sync].put(zb.encode_cmd(1, 5.0, 5.0))     # right format, wrong key
        for j in junk:
            pubs[k.state].put(j)
        n_node = 3 * len(junk) + 1
        until(lambda: link.node_stats()["malformed"] == n_node, what="node malformed count")
        ref = ReferencePlantLink(RobotParams(), InitialState())
        ref.start()
        for _ in range(50):       # the link still works, unchanged by the junk
            assert link.exchange(0.5, 0.5, 1e-3) == ref.exchange(0.5, 0.5, 1e-3)
        until(lambda: link.malformed == len(junk), what="link malformed count")
        assert link.node_stats()["malformed"] == n_node
    finally:
        evil.close()
        link.shutdown()


def test_node_killed_mid_run_stops_with_timeout_and_zero_torque():
    link = zb.ZenohLink(dt_s=1e-3, node="process", plant="reference", exchange_timeout_s=2.0)
    zeros: list[tuple] = []
    got_zero = threading.Event()

    def on_cmd(sample):
        typ, seq, body = zb.decode(sample.payload.to_bytes())
        if typ == zb.T_CMD and body == (0.0, 0.0, []):
            zeros.append((seq, body))
            got_zero.set()

    spy = side_session(link.listen_endpoints)
    try:
        spy.declare_subscriber(link.keys.cmd, on_cmd)
        # handshake: the spy must see the link's zero command before the run
        until(lambda: (link.command_zero(), got_zero.wait(0.05))[1], what="spy sees commands")
        zeros.clear()
        got_zero.clear()
        pid = link.node_pid

        def kill_at(k, t):
            if k == 500:
                os.kill(pid, signal.SIGKILL)
                link._proc.wait(timeout=5)

        t0 = time.monotonic()
        with pytest.raises(LinkTimeoutError, match=r"no STATE for SYNC #501.*exited with code -9|"
                                                   r"no STATE for SYNC #501.*no longer connected") as ei:
            run(link, duration_s=2.0, on_tick=kill_at)
        assert time.monotonic() - t0 < 30
        assert "t = 0.500000" in str(ei.value)
        res = ei.value.result
        assert not res.completed and res.ticks == 500
        assert got_zero.wait(5.0), "zero torque was not commanded after the failure"
        assert link._is_shutdown and link.zero_commands >= 1
    finally:
        spy.close()


def test_unreachable_endpoint_is_a_clear_error_in_bounded_time():
    port = zb.free_port()       # nothing listens there
    t0 = time.monotonic()
    with pytest.raises(LinkInitializationError, match=rf"tcp/127.0.0.1:{port}"):
        zb.ZenohLink(dt_s=1e-3, node="external", endpoint=zb.loopback_endpoint(port),
                     connect_timeout_s=1.0)
    assert time.monotonic() - t0 < 10


def test_reachable_session_without_a_node_is_a_clear_error():
    port = zb.free_port()
    other = zenoh.open(zb.session_config(listen=[zb.loopback_endpoint(port)], connect=[]))
    try:
        t0 = time.monotonic()
        with pytest.raises(LinkInitializationError, match="no plant node answered on 'wmr/wmr1/plant/info'"):
            zb.ZenohLink(dt_s=1e-3, node="external", endpoint=zb.loopback_endpoint(port),
                         connect_timeout_s=1.0)
        assert time.monotonic() - t0 < 10
    finally:
        other.close()


def test_external_node_started_from_the_command_line():
    port = zb.free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_hil.bridges.zenoh", "node", "--plant", "reference",
         "--robot-id", "bot7", "--listen", zb.loopback_endpoint(port), "--ready-stdout"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=str(ROOT), env=env)
    try:
        line = proc.stdout.readline()  # bounded: the node prints READY or exits
        assert line.startswith(b"READY"), (line, proc.stderr.read() if proc.poll() is not None else "")
        for _ in range(2):   # an external node serves run after run
            link = zb.ZenohLink(dt_s=1e-3, node="external", robot_id="bot7",
                                endpoint=zb.loopback_endpoint(port), connect_timeout_s=5.0)
            assert link.node_info["plant"] == "reference" and link.node_pid is None
            res = run(link, duration_s=0.5)
            assert res.completed and res.ticks == 500
        assert proc.poll() is None
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_robot_mismatch_with_an_external_node_is_refused():
    port = zb.free_port()
    node = zb.ZenohPlantNode(RobotParams(mass_kg=20.0), InitialState(), plant="reference",
                             listen=[zb.loopback_endpoint(port)], connect=[])
    node.start_thread()
    try:
        with pytest.raises(LinkInitializationError, match=r"robot.mass_kg = 20.0.*expects 15.0"):
            zb.ZenohLink(RobotParams(), dt_s=1e-3, node="external",
                         endpoint=zb.loopback_endpoint(port), connect_timeout_s=5.0)
    finally:
        node.stop()


def test_wall_mode_short_run_fresh_samples_and_stale_after_node_death():
    link = zb.ZenohLink(dt_s=1e-3, mode="wall", node="process", plant="reference")
    try:
        assert link.time_mode == "wall"
        m0 = link.start()
        # the node's clock starts at START; start() returns the freshest STATE it has
        # read, which on a loaded machine may be a few 1-ms samples after the first
        assert 0.0 <= m0.t_s < 0.5, m0.t_s
        until(lambda: link.exchange(0.2, 0.2, 1e-3).t_s >= 0.2, what="200 ms of node clock")
        s = link.stats()
        assert s["rx"] >= 200 and s["lost"] == 0 and s["malformed"] == 0
        # node dies: once the session has seen it go, nothing fresh ever arrives
        os.kill(link.node_pid, signal.SIGKILL)
        link._proc.wait(timeout=5)
        until(lambda: not link._pub_cmd.matching_status.matching, what="node disconnect seen")
        link.exchange(0.0, 0.0, 1e-3)
        rx, rx_ns, t = link.rx_count, link.rx_monotonic_ns, link._meas.t_s
        for _ in range(20):
            m = link.exchange(0.0, 0.0, 1e-3)
        assert (link.rx_count, link.rx_monotonic_ns, m.t_s) == (rx, rx_ns, t)
    finally:
        link.shutdown()


def test_cli_run_publishes_telemetry_on_loopback():
    from conftest import SCENARIOS, run_cli
    code, out, err = run_cli("run", str(SCENARIOS / "case1.toml"), "--plant", "reference",
                             "--duration", "0.2", "--telemetry", "--telemetry-every", "5")
    assert code == 0, err
    assert "telemetry: zenoh key 'wmr/wmr1/telemetry' every 5 ticks; connect to tcp/127.0.0.1:" in err
