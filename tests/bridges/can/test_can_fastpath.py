"""The CAN link's per-tick fast paths change nothing on the wire or in the results: the
struct codecs write and read what cantools does, and the node served on the caller's thread
(virtual bus, lockstep) gives the same run as the node on its own thread."""

from __future__ import annotations

import random
import struct
import threading
import uuid

import pytest

can = pytest.importorskip("can")
cantools = pytest.importorskip("cantools")

from wmr_hil.bridges.can import CanLink  # noqa: E402
from wmr_hil.bridges.can.codec import CantoolsCodec, StructCodec, codec_for  # noqa: E402
from wmr_hil.bridges.can.settings import DEFAULT_DBC, load_settings  # noqa: E402
from wmr_hil.exceptions import ConfigError  # noqa: E402

pytestmark = pytest.mark.can
DB = cantools.database.load_file(str(DEFAULT_DBC))


def _value(sig, rng):
    if sig.is_float:
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-50.0, 50.0)))[0]
    lo = sig.minimum if sig.minimum is not None else 0
    hi = sig.maximum if sig.maximum is not None else (1 << sig.length) - 1
    return rng.randint(int(lo), int(hi))


@pytest.mark.parametrize("msg", DB.messages, ids=lambda m: m.name)
def test_every_wmr_message_has_a_struct_codec_equal_to_cantools(msg):
    codec = codec_for(msg)
    assert isinstance(codec, StructCodec), f"{msg.name} fell back to cantools"
    rng = random.Random(msg.frame_id)
    names = [s.name for s in msg.signals]
    for _ in range(200):
        vals = tuple(_value(s, rng) for s in msg.signals)
        data = msg.encode(dict(zip(names, vals)), strict=False)
        assert codec.encode(*vals) == data
        ref = msg.decode(data, decode_choices=False)
        got = codec.decode(bytearray(data))
        assert got == tuple(ref[n] for n in names)
        assert [type(x) for x in got] == [type(ref[n]) for n in names]
    raw = bytes(rng.getrandbits(8) for _ in range(msg.length))  # any bytes decode alike
    ref = msg.decode(raw, decode_choices=False)
    got = codec.decode(raw)
    assert [repr(x) for x in got] == [repr(ref[n]) for n in names]


def test_a_layout_struct_cannot_express_keeps_cantools():
    dbc = ('VERSION ""\nBU_: A\nBO_ 100 Odd: 8 A\n'
           ' SG_ scaled : 0|16@1+ (0.5,0) [0|100] "" A\n'
           ' SG_ nibble : 16|4@1+ (1,0) [0|15] "" A\n'
           'BO_ 101 Motorola: 8 A\n SG_ be : 7|16@0+ (1,0) [0|65535] "" A\n')
    db = cantools.database.load_string(dbc, database_format="dbc")
    for m in db.messages:
        codec = codec_for(m)
        assert type(codec) is CantoolsCodec
        vals = tuple(1 for _ in m.signals)
        data = codec.encode(*vals)
        assert data == m.encode(dict(zip(codec.names, vals)), strict=False)
        assert codec.decode(data) == tuple(m.decode(data)[n] for n in codec.names)


def test_out_of_range_values_are_encoded_as_cantools_does():
    codec = codec_for(DB.get_message_by_name("TorqueCmd"))
    msg = DB.get_message_by_name("TorqueCmd")
    for v in (1e39, -1e39, float("inf"), float("nan")):
        try:
            want = msg.encode({"tau_left_nm": v, "tau_right_nm": 0.0}, strict=False)
        except Exception as exc:  # noqa: BLE001 - then ours raises as well
            with pytest.raises(type(exc)):
                codec.encode(v, 0.0)
            continue
        assert codec.encode(v, 0.0) == want


def _run(inline: bool, case2, seconds: float = 2.0):
    from wmr_hil.control.controllers import Controller
    from wmr_hil.run.loop import run_lockstep
    from wmr_hil.run.runner import build_metrics
    sc = case2
    link = CanLink(sc.robot, sc.initial, sc.dt_s, plant="reference", inline_node=inline,
                   channel=f"wmr-fast-{uuid.uuid4().hex[:8]}")
    threads = {t.name for t in threading.enumerate()}
    assert (link._pump is not None) == inline
    assert ("can-drive-node" in threads) == (not inline)
    res = run_lockstep(link, Controller(sc.controller("ftc"), sc.trajectory, sc.dt_s),
                       sc.faults, sc.dt_s, seconds, build_metrics(sc))
    return res, link.stats()


def test_node_on_the_callers_thread_gives_the_same_run_as_its_own_thread(case2):
    a, sa = _run(True, case2)
    b, sb = _run(False, case2)
    assert a.completed and b.completed and a.ticks == b.ticks == 2000
    assert a.metrics == b.metrics and a.observer == b.observer
    # (rx and tx also count the heartbeats, which go by wall time)
    for k in ("measurements", "lost", "stale", "duplicate", "incomplete", "bad_payload",
              "unknown_id", "timeouts"):
        assert sa[k] == sb[k], k
    assert sa["node"]["steps"] == sb["node"]["steps"] == 2000


def test_inline_node_is_a_setting_checked_as_a_boolean(tmp_path):
    assert load_settings().inline_node is True  # the default (docs/can.md)
    assert load_settings(inline_node=False).inline_node is False
    with pytest.raises(ConfigError, match="link.inline_node: expected true or false, got 1"):
        load_settings(inline_node=1)
