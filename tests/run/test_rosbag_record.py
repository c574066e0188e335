"""``--format rosbag2``: the ROS 2 bag read back with rosbags (its own reader, which goes by
metadata.yaml as ROS 2 tools do): topics, types and message counts, and the poses,
transforms, wheel states and reference equal the CSV rows of the same run."""

from __future__ import annotations

import math
from collections import defaultdict

import pytest

pytest.importorskip("rosbags")

from conftest import run_cli  # noqa: E402

from wmr_hil.run.foxglove import FRAMES  # noqa: E402
from wmr_hil.run.recording import load_recording  # noqa: E402
from wmr_hil.run.rosbag import TOPICS  # noqa: E402


def read_bag(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = defaultdict(list)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        counts = {c.topic: c.msgcount for c in r.connections}
        profile = None
        for conn, ts, raw in r.messages():
            out[conn.topic].append((ts, r.deserialize(raw, conn.msgtype)))
    return types, counts, out, profile


def yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def same_angle(a: float, b: float) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) < 1e-9


def check_bag(tmp_path, scenario: str, duration: str):
    code, out, err = run_cli("run", scenario, "--plant", "reference", "--duration", duration,
                             "--record", str(tmp_path), "--format", "rosbag2")
    assert code == 0, err
    stem = f"{scenario}_ftc_reference"
    meta, cols = load_recording(tmp_path / f"{stem}.csv")
    bag = tmp_path / f"{stem}.rosbag2"
    assert (bag / "metadata.yaml").is_file() and meta["files"][-1] == bag.name
    types, counts, msgs, _ = read_bag(bag)
    assert types == TOPICS
    n = len(cols["t_s"])
    for topic in TOPICS:
        if topic != "/diagnostics":
            assert counts[topic] == n == len(msgs[topic]), topic
    t = cols["t_s"]
    stamps = [ts for ts, _ in msgs["/tf"]]
    start = stamps[0] - round(t[0] * 1e9)
    assert stamps == [start + round(x * 1e9) for x in t]
    src_cols = {"true": ("x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps"),
                "measured": ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps"),
                "estimated": ("x_hat_m", "y_hat_m", "theta_hat_rad", "v_mps", "omega_radps")}
    for k in range(n):
        tf = {tr.child_frame_id: tr for tr in msgs["/tf"][k][1].transforms}
        assert set(tf) == set(FRAMES.values())
        for src, (cx, cy, cth, cv, cw) in src_cols.items():
            tr = tf[FRAMES[src]]
            assert tr.header.frame_id == "world"
            assert (tr.transform.translation.x, tr.transform.translation.y) == (cols[cx][k], cols[cy][k])
            assert same_angle(yaw(tr.transform.rotation), cols[cth][k])
            od = msgs[f"/odom/{src}"][k][1]
            assert od.child_frame_id == FRAMES[src]
            assert od.header.stamp.sec * 10**9 + od.header.stamp.nanosec == stamps[k]
            assert (od.pose.pose.position.x, od.pose.pose.position.y) == (cols[cx][k], cols[cy][k])
            assert (od.twist.twist.linear.x, od.twist.twist.angular.z) == (cols[cv][k], cols[cw][k])
        est = msgs["/odom/estimated"][k][1].pose.covariance
        assert (est[0], est[7], est[35]) == (cols["var_x_hat_m2"][k], cols["var_y_hat_m2"][k],
                                             cols["var_theta_hat_rad2"][k])
        js = msgs["/joint_states"][k][1]
        assert list(js.name) == ["wheel_left", "wheel_right"]
        assert list(js.velocity) == [cols["wheel_left_radps"][k], cols["wheel_right_radps"][k]]
        assert list(js.effort) == [cols["tau_left_applied_nm"][k], cols["tau_right_applied_nm"][k]]
        ref = msgs["/reference"][k][1]
        assert (ref.pose.position.x, ref.pose.position.y) == (cols["ref_x_m"][k], cols["ref_y_m"][k])
    diags = [s.message for _, d in msgs["/diagnostics"] for s in d.status]
    assert diags[0] == "run started" and diags[-1].startswith("run completed")
    return diags


def test_rosbag2_recording_equals_the_csv(tmp_path):
    check_bag(tmp_path, "case1", "0.2")


@pytest.mark.slow
def test_case2_rosbag2_with_detection_diagnostics(tmp_path):
    diags = check_bag(tmp_path, "case2", "8.2")
    assert any(d.startswith("fault omega_loss_frac on at t = 8.000") for d in diags), diags
    assert sum(d.startswith("fault detected at t = 8.0") for d in diags) == 1, diags
