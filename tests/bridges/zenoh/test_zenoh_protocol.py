"""The zenoh wire protocol and session configs, without opening any session."""

from __future__ import annotations

import json
import math
import struct
import tomllib
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from wmr_hil.bridges import zenoh as zb  # noqa: E402
from wmr_hil.bridges.zenoh import wire  # noqa: E402
from wmr_hil.exceptions import ConfigError, LinkConfigError, LinkInitializationError  # noqa: E402
from wmr_hil.control.signals import PLANT_CHANNELS, Measurement  # noqa: E402

pytestmark = pytest.mark.zenoh
CFG = Path(__file__).resolve().parents[3] / "configs" / "zenoh"


def test_keys_match_keys_toml_and_wire_table():
    doc = tomllib.loads((CFG / "keys.toml").read_text())
    assert doc["keys"] == zb.KEY_TEMPLATES
    assert doc["wire"]["version"] == zb.PROTOCOL_VERSION
    assert doc["wire"]["types"] == {v: k for k, v in zb.TYPE_NAMES.items()}
    assert doc["wire"]["channels"] == zb.CHANNEL_IDS
    assert set(zb.CHANNEL_IDS) == set(PLANT_CHANNELS)
    k = zb.Keys("r2")
    assert (k.cmd, k.state, k.sync) == ("wmr/r2/wheels/cmd", "wmr/r2/state", "wmr/r2/sync")


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "x$", "a b", 3])
def test_bad_robot_id_names_the_field(bad):
    with pytest.raises(ConfigError, match="robot_id"):
        zb.Keys(bad)


def test_roundtrips_are_bit_exact():
    m = Measurement(0.001, 1 / 3, -2e-300, math.pi, 1e300, -0.0, 5e-324, 7.25)
    typ, seq, body = zb.decode(zb.encode_state(2**40 + 7, m))
    assert (typ, seq) == (zb.T_STATE, 2**40 + 7)
    assert [struct.pack("<d", a) for a in body] == [struct.pack("<d", b) for b in m]
    faults = [("v_loss_frac", 0.25), ("delta_mass_kg", -1.5)]
    assert zb.decode(zb.encode_sync(3, 1e-3, 1.5, -2.5, faults)) == (zb.T_SYNC, 3, (1e-3, 1.5, -2.5, faults))
    assert zb.decode(zb.encode_sync(4, 1e-3, 0.0, 0.0)) == (zb.T_SYNC, 4, (1e-3, 0.0, 0.0, []))
    assert zb.decode(zb.encode_cmd(5, 1.0, 2.0)) == (zb.T_CMD, 5, (1.0, 2.0, []))
    assert zb.decode(zb.encode_cmd(5, 1.0, 2.0, faults)) == (zb.T_CMD, 5, (1.0, 2.0, faults))
    assert zb.decode(zb.encode_faults(6, faults)) == (zb.T_FAULTS, 6, faults)
    assert zb.decode(zb.encode_start(0, "wall", 1e-3)) == (zb.T_START, 0, ("wall", 1e-3))
    assert zb.decode(zb.encode_stop(9)) == (zb.T_STOP, 9, None)
    assert zb.decode(zb.encode_error(9, "boom")) == (zb.T_ERROR, 9, "boom")
    # sizes documented in docs/zenoh.md (an 18-byte header: version, type, seq, session)
    assert len(zb.encode_state(0, m)) == 82
    assert len(zb.encode_cmd(0, 0, 0)) == 34
    assert len(zb.encode_cmd(0, 0, 0, faults)) == 35 + 2 * 9
    assert len(zb.encode_sync(0, 1e-3, 0, 0)) == 43
    assert len(zb.encode_sync(0, 1e-3, 0, 0, faults)) == 43 + 2 * 9


def test_every_message_carries_its_session():
    sid = 0xDEADBEEF12345678
    m = Measurement(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    for buf in (zb.encode_state(1, m, sid), zb.encode_sync(2, 1e-3, 0, 0, (), sid),
                zb.encode_sync(2, 1e-3, 0, 0, [("v_loss_frac", 0.1)], sid),
                zb.encode_cmd(3, 1, 2, (), sid), zb.encode_faults(4, [("delta_mass_kg", 1.0)], sid),
                zb.encode_start(0, "lockstep", 1e-3, sid), zb.encode_stop(5, sid),
                zb.encode_error(6, "x", sid)):
        zb.decode(buf)  # well formed
        assert wire.session_of(buf) == sid and buf[wire.SESSION_SLICE] == wire.session_bytes(sid)
    state = zb.encode_state(9, m, sid)
    assert wire.state_seq(state, wire.session_bytes(sid)) == 9
    assert wire.state_seq(state, wire.session_bytes(sid + 1)) == -1  # another session's
    assert wire.new_session() != wire.new_session() and wire.new_session() != 0


@pytest.mark.parametrize("buf, why", [
    (b"", "shorter than"),
    (b"\x02\x04" + bytes(8), "shorter than the 18-byte header"),
    (b"\x02\x04" + bytes(16), "STATE must be 82"),
    (b"\x01\x04" + bytes(72), "version 1"),
    (b"\x02\x63" + bytes(16), "unknown message type 99"),
    (zb.encode_cmd(1, 0, 0)[:-1], "CMD must be 34"),
    (zb.encode_cmd(1, 0, 0, [("v_loss_frac", 1.0)])[:-3], "need 44 bytes"),
    (zb.encode_sync(1, 1e-3, 0, 0, [("v_loss_frac", 1.0)])[:-1], "need"),
    (zb.encode_sync(1, 1e-3, 0, 0)[:-1], "SYNC must be"),
    (zb._SYNC.pack(2, zb.T_SYNC, 1, 5, 1e-3, 0, 0, 1) + zb._ITEM.pack(42, 0.0), "channel id 42"),
    (zb._START.pack(2, zb.T_START, 0, 5, 7, 1e-3), "mode id 7"),
])
def test_malformed_payloads_raise_malformed(buf, why):
    with pytest.raises(zb.MalformedPayload, match=why):
        zb.decode(buf)


def test_unknown_channel_cannot_be_encoded():
    with pytest.raises(LinkInitializationError, match="no wire id"):
        zb.encode_faults(1, [("v_loss", 0.1)])


def test_default_session_config_is_loopback_without_scouting():
    raw = (CFG / "session.json5").read_text()
    assert "0.0.0.0" not in raw and "[::]" not in raw
    cfg = zb.session_config(listen=["tcp/127.0.0.1:0"], connect=[], connect_timeout_s=1.5)
    assert cfg.get_json("mode") == '"peer"'
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("scouting/gossip/enabled") == "false"
    assert zb._endpoints(cfg, "listen") == ["tcp/127.0.0.1:0"]
    assert cfg.get_json("connect/exit_on_failure") == "true"
    assert cfg.get_json("connect/timeout_ms") == "1500"
    file_cfg = zb.session_config()
    assert zb._endpoints(file_cfg, "listen") == ["tcp/127.0.0.1:7447"]
    assert zb._endpoints(file_cfg, "connect") == ["tcp/127.0.0.1:7447"]


def test_default_transport_is_low_latency_without_qos():
    uni = json.loads(zb.session_config().get_json("transport/unicast"))
    assert uni["lowlatency"] is True and uni["qos"]["enabled"] is False


def test_low_latency_with_qos_is_refused_naming_both_fields(tmp_path):
    p = tmp_path / "s.json5"
    p.write_text('{mode: "peer", transport: {unicast: {lowlatency: true, qos: {enabled: true}}}}')
    with pytest.raises(LinkConfigError) as ei:
        zb.session_config(p, listen=["tcp/127.0.0.1:0"], connect=[])
    msg = str(ei.value)
    assert str(p) in msg and "transport.unicast.lowlatency" in msg and "qos.enabled" in msg


@pytest.mark.parametrize("k", [0, 1, 2, 3, 4])
def test_sync_with_k_plant_inputs_roundtrips_and_equals_item_by_item(k):
    faults = [(n, 0.1 * (i + 1)) for i, n in enumerate(zb.CHANNEL_IDS)][:k]
    buf = zb.encode_sync(11, 1e-3, 0.5, -0.5, faults)
    by_item = zb._SYNC.pack(2, zb.T_SYNC, 11, 0, 1e-3, 0.5, -0.5, k) + b"".join(
        zb._ITEM.pack(zb.CHANNEL_IDS[n], v) for n, v in faults)
    assert buf == by_item
    assert zb.decode(buf) == (zb.T_SYNC, 11, (1e-3, 0.5, -0.5, faults))


def test_state_fast_path_agrees_with_decode():
    m = Measurement(0.002, 1.0, -2.0, 0.5, 0.25, -0.125, 3.0, 4.0)
    buf = zb.encode_state(2**33 + 1, m)
    assert wire.state_seq(buf) == 2**33 + 1 and wire.state_measurement(buf) == m
    assert zb.decode(buf) == (zb.T_STATE, 2**33 + 1, m)
    for other in (zb.encode_sync(1, 1e-3, 0, 0), zb.encode_error(1, "x"), buf[:-1],
                  b"\x01" + buf[1:], zb.encode_stop(3)):
        assert wire.state_seq(other) == -1


def test_scouting_is_forced_off_and_default_refuses_non_loopback(tmp_path):
    p = tmp_path / "s.json5"
    p.write_text('{mode: "peer", listen: {endpoints: ["tcp/127.0.0.1:0"]},'
                 ' scouting: {multicast: {enabled: true}, gossip: {enabled: true}}}')
    cfg = zb.session_config(p)
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("scouting/gossip/enabled") == "false"
    with pytest.raises(LinkInitializationError, match="not loopback"):
        zb.session_config(listen=["tcp/0.0.0.0:7447"])
    with pytest.raises(LinkInitializationError, match="no such file"):
        zb.session_config(tmp_path / "missing.json5")


def test_router_example_parses_and_names_its_endpoints():
    cfg = zenoh.Config.from_file(str(CFG / "router-deployment.example.json5"))
    assert cfg.get_json("mode") == '"client"'
    assert cfg.get_json("scouting/multicast/enabled") == "false"


def test_link_arguments_are_validated_all_at_once():
    with pytest.raises(ConfigError) as ei:
        zb.ZenohLink(mode="fast", node="cloud", plant="sim", dt_s=0.0)
    msg = str(ei.value)
    for field in ("mode", "node", "plant", "dt_s"):
        assert f"{field}:" in msg
