"""``--format foxglove``: the MCAP of Foxglove's well-known schemas, read back with the mcap
reader and the protobuf schemas the file carries (mcap-protobuf-support): poses, transforms,
wheel states and the numeric channels equal the CSV rows of the same run; the scene holds
the robot and the paths; log times are the run's wall-clock start plus its time."""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict

import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_protobuf")

from conftest import run_cli  # noqa: E402

from wmr_hil.run.foxglove import FRAMES, PROFILE  # noqa: E402
from wmr_hil.run.mcap_record import CHANNELS  # noqa: E402
from wmr_hil.run.recording import load_recording  # noqa: E402


def read_foxglove(path):
    """(header, metadata by name, {topic: [(log_time, schema name, decoded)]})."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    out = defaultdict(list)
    with open(path, "rb") as f:
        r = make_reader(f)
        header = r.get_header()
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        decoders = {}
        for schema, channel, message in r.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                data = json.loads(message.data)
            else:
                dec = decoders.get(schema.id)
                if dec is None:
                    dec = decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                data = dec(message.data)
            out[channel.topic].append((message.log_time, schema.name, data))
    return header, meta, out


def yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def same_angle(a: float, b: float) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) < 1e-9


def check_recording(tmp_path, scenario: str, duration: str):
    before = time.time_ns()
    code, out, err = run_cli("run", scenario, "--plant", "reference", "--duration", duration,
                             "--record", str(tmp_path), "--format", "foxglove")
    after = time.time_ns()
    assert code == 0, err
    stem = f"{scenario}_ftc_reference"
    meta_doc, cols = load_recording(tmp_path / f"{stem}.csv")
    assert meta_doc["files"] == [f"{stem}.csv", f"{stem}.foxglove.mcap"]
    header, meta, topics = read_foxglove(tmp_path / f"{stem}.foxglove.mcap")
    assert header.profile == PROFILE
    start = int(meta["wmr-hil"]["start_wall_ns"])
    assert before <= start <= after
    n = len(cols["t_s"])
    t = cols["t_s"]
    # the numeric channels: every row, every column, exactly (t_s first)
    for topic, names in CHANNELS.items():
        msgs = topics[topic]
        assert len(msgs) == n, topic
        for k, (lt, _, d) in enumerate(msgs):
            assert d["t_s"] == t[k] and lt == start + round(t[k] * 1e9)
            for name in names:
                v = d[name]
                assert (math.isnan(cols[name][k]) if v is None else v == cols[name][k]), (topic, k, name)
    # poses: PoseInFrame in world, the CSV's x, y and theta (as a z rotation)
    sources = {"true": ("x_true_m", "y_true_m", "theta_true_rad"),
               "measured": ("x_m", "y_m", "theta_rad"),
               "estimated": ("x_hat_m", "y_hat_m", "theta_hat_rad")}
    for src, (cx, cy, cth) in sources.items():
        msgs = topics[f"/pose/{src}_frame"]
        assert len(msgs) == n and {s for _, s, _ in msgs} == {"foxglove.PoseInFrame"}
        for k, (lt, _, p) in enumerate(msgs):
            assert p.frame_id == "world"
            assert p.timestamp.seconds * 10**9 + p.timestamp.nanos == lt == start + round(t[k] * 1e9)
            assert p.pose.position.x == cols[cx][k] and p.pose.position.y == cols[cy][k]
            assert same_angle(yaw(p.pose.orientation), cols[cth][k])
    # transforms: world -> a frame per source, the same poses
    tfs = topics["/tf"]
    assert len(tfs) == n and tfs[0][1] == "foxglove.FrameTransforms"
    for k, (_, _, m) in enumerate(tfs):
        by = {tr.child_frame_id: tr for tr in m.transforms}
        assert set(by) == set(FRAMES.values())
        for src, (cx, cy, cth) in sources.items():
            tr = by[FRAMES[src]]
            assert tr.parent_frame_id == "world"
            assert (tr.translation.x, tr.translation.y) == (cols[cx][k], cols[cy][k])
            assert same_angle(yaw(tr.rotation), cols[cth][k])
    # wheels: measured speed and applied torque
    js = topics["/joint_states"]
    assert len(js) == n
    for k, (_, _, m) in enumerate(js):
        left, right = m.joints
        assert (left.name, right.name) == ("wheel_left", "wheel_right")
        assert (left.velocity, right.velocity) == (cols["wheel_left_radps"][k], cols["wheel_right_radps"][k])
        assert (left.effort, right.effort) == (cols["tau_left_applied_nm"][k], cols["tau_right_applied_nm"][k])
    # the scene: the robot frame-locked to base_link, the reference path on the reference
    scene = topics["/scene"]
    last = {e.id: e for e in scene[-1][2].entities}
    assert last["robot"].frame_id == FRAMES["true"] and last["robot"].frame_locked
    assert len(last["robot"].cylinders) == 2 and len(last["robot"].cubes) == 1
    ref = last["reference_path"].lines[0].points
    assert (ref[0].x, ref[0].y) == (cols["ref_x_m"][0], cols["ref_y_m"][0])
    assert len(ref) >= int(t[-1] * 20) - 1
    return cols, topics


def test_foxglove_recording_equals_the_csv(tmp_path):
    cols, topics = check_recording(tmp_path, "case1", "0.3")
    ends = [lg.message for _, _, lg in topics["/events"]]
    assert ends[-1].startswith("run completed")


@pytest.mark.slow
def test_case2_foxglove_recording_with_fault_events(tmp_path):
    cols, topics = check_recording(tmp_path, "case2", "8.2")
    texts = [lg.message for _, _, lg in topics["/events"]]
    assert any(s.startswith("fault omega_loss_frac on at t = 8.000") for s in texts), texts
    det = [s for s in texts if s.startswith("fault detected")]
    assert len(det) == 1 and "ms after onset" in det[0], texts


def test_the_foxglove_layout_shows_only_recorded_channels(tmp_path):
    """configs/foxglove/wmr_hil_layout.json: a 3D panel following base_link, plots and the
    event log, every topic it names one the recording has (a renamed channel fails here)."""
    from wmr_hil.resources import configs_dir

    layout = json.loads((configs_dir() / "foxglove" / "wmr_hil_layout.json").read_text(encoding="utf-8"))
    code, _, err = run_cli("run", "case1", "--plant", "reference", "--duration", "0.05",
                           "--record", str(tmp_path), "--format", "foxglove")
    assert code == 0, err
    _, _, topics = read_foxglove(tmp_path / "case1_ftc_reference.foxglove.mcap")
    panels = layout["configById"]
    kinds = {k.split("!")[0] for k in panels}
    assert {"3D", "Plot", "Log"} <= kinds
    named = set()
    for pid, cfg in panels.items():
        named |= set(cfg.get("topics", {}))
        named |= {p["value"].split(".")[0] for p in cfg.get("paths", [])}
        if "topicToRender" in cfg:
            named.add(cfg["topicToRender"])
    assert named and named <= set(topics), named - set(topics)
    assert panels["3D!robot"]["followTf"] == FRAMES["true"]
    first = {lt for lt, _, _ in topics["/errors"]}
    assert len(first) == len(topics["/errors"])  # one error sample per row
