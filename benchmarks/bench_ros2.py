"""ROS 2 (rclpy, Fast DDS on the loopback-only profile): the ros2 link's lockstep tick and a
10 s wall-clock run, beside a raw rclpy ping-pong between two processes, in the same run.

    .venv/bin/python benchmarks/bench_ros2.py [--ticks 1000] [--rounds 3] [--wall-s 10]
                                              [--wall-dt 0.001]

Each round, in turn:
  1. raw ping-pong: this process publishes a 2-float ``std_msgs/Float64MultiArray`` on
     ``/wmr_hil_bench/ping``; a plain rclpy process (no project code) echoes it on
     ``/wmr_hil_bench/pong``; one round trip = publish -> the echo's callback here, both
     ends spinning a SingleThreadedExecutor (what the link and the robot do);
  2. lockstep: ``Ros2Link`` against the simulated robot process (FMU plant): one tick =
     command + /clock out, joint states + odometry stamped at the new time back.
Then once: a wall-clock run of case 2 at the interface (ftc) for ``--wall-s`` at
``--wall-dt`` over the same link (``run_scenario(..., realtime=True)``): the loop's timing
statistics and the link's counters (lost joint-state cycles, stale ticks).
Figures: p50 / p99 of each round, and the ratio lockstep tick / raw round trip within a
round (best and median over rounds).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchutil import machine_state, median, pct  # noqa: E402

from wmr_hil.bridges.ros2 import env as ros_env  # noqa: E402
from wmr_hil.bridges.ros2.link import Ros2Link  # noqa: E402
from wmr_hil.bridges.ros2.node import RosNode  # noqa: E402
from wmr_hil.bridges.ros2.config import QosSpec  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402

CFG = ROOT / "configs" / "ros2" / "ros2.toml"
PONG = r"""
import sys, rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray
rclpy.init()
n = rclpy.create_node("bench_pong")
pub = n.create_publisher(Float64MultiArray, "/wmr_hil_bench/pong", 10)
n.create_subscription(Float64MultiArray, "/wmr_hil_bench/ping", lambda m: pub.publish(m), 10)
ex = SingleThreadedExecutor(); ex.add_node(n)
print("READY", flush=True)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except BaseException:  # SIGTERM at the end
    pass
"""


def ping_pong(rn: RosNode, pub, got: list, n: int) -> list[float]:
    from std_msgs.msg import Float64MultiArray
    msg = Float64MultiArray(data=[0.0, 0.0])
    out = []
    for i in range(n):
        k = len(got)
        msg.data = [float(i), 1.0]
        t0 = time.perf_counter_ns()
        pub.publish(msg)
        while len(got) == k:
            rn.spin_once(1.0)
        out.append((got[-1] - t0) / 1e3)
    return out


def lockstep(link: Ros2Link, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        link.exchange(0.1, 0.1, link.dt_s)
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--wall-s", type=float, default=10.0)
    ap.add_argument("--wall-dt", type=float, default=1e-3)
    a = ap.parse_args()
    print(machine_state("start: "))
    domain = ros_env.free_domain()
    env = ros_env.ros_environment(domain)
    pong = subprocess.Popen([sys.executable, "-c", PONG], env=env, stdout=subprocess.PIPE, text=True,
                            stderr=subprocess.DEVNULL)
    try:
        assert pong.stdout.readline().startswith("READY")
        from std_msgs.msg import Float64MultiArray
        rn = RosNode("bench_ping", domain, env)
        got: list[int] = []
        pub = rn.publisher(Float64MultiArray, "/wmr_hil_bench/ping", QosSpec())
        rn.subscription(Float64MultiArray, "/wmr_hil_bench/pong",
                        lambda m: got.append(time.perf_counter_ns()), QosSpec())
        end = time.monotonic() + 30
        while pub.get_subscription_count() == 0 or not rn.node.get_publishers_info_by_topic("/wmr_hil_bench/pong"):
            rn.spin_once(0.05)
            assert time.monotonic() < end, "pong not matched"
        ping_pong(rn, pub, got, 50)  # warm-up (and the pong's writer matched to us)
        link = Ros2Link(dt_s=1e-3, link_config=CFG, domain_id=domain)
        link.start()
        rows = []
        for r in range(a.rounds):
            raw = ping_pong(rn, pub, got, a.ticks)
            tick = lockstep(link, a.ticks)
            rows.append((pct(raw, 0.5), pct(raw, 0.99), pct(tick, 0.5), pct(tick, 0.99)))
            print(f"round {r}: raw rclpy round trip p50 {rows[-1][0]:.0f} us p99 {rows[-1][1]:.0f} us; "
                  f"lockstep tick p50 {rows[-1][2]:.0f} us p99 {rows[-1][3]:.0f} us; "
                  f"ratio p50 {rows[-1][2] / rows[-1][0]:.2f}")
        link.shutdown()
        rn.close()
    finally:
        pong.terminate()
        pong.wait(5)
    ratios = [t / r for r, _, t, _ in rows]
    print(f"raw p50 best/median {min(x[0] for x in rows):.0f} / {median(x[0] for x in rows):.0f} us; "
          f"tick p50 best/median {min(x[2] for x in rows):.0f} / {median(x[2] for x in rows):.0f} us; "
          f"tick/raw best/median {min(ratios):.2f} / {median(ratios):.2f}")
    print(machine_state("lockstep done: "))
    sc = load_scenario(ROOT / "configs" / "scenarios" / "case2_interface.toml")
    sc.dt_s = a.wall_dt
    links = []

    def factory(name, **kw):
        links.append(Ros2Link(**kw))
        return links[-1]
    from wmr_hil.exceptions import WmrHilError
    try:
        res = run_scenario(sc, "ftc", "ros2", {"link_config": CFG, "domain_id": ros_env.free_domain()},
                           duration_s=a.wall_s, realtime=True, link_factory=factory)
    except WmrHilError as exc:  # e.g. the loop's refusal of a host too slow for the period
        res = getattr(exc, "result", None)
        print(f"wall run stopped: {exc}")
        if res is None:
            return 1
    d = res.as_dict()
    print(f"wall {a.wall_s} s at {1 / a.wall_dt:.0f} Hz: completed {res.completed} ticks {res.ticks} "
          f"stop {res.stop_reason}; link {links[0].stats()}; robot {links[0].robot_stats}")
    print("timing:", d.get("timing"))
    print(machine_state("end: "))
    return 0


if __name__ == "__main__":
    sys.exit(main())
