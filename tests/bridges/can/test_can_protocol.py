"""CAN protocol, settings and bus load: pure, no bus."""

from __future__ import annotations

import math
import warnings

import cantools
import pytest

from wmr_hil.bridges.can import (
    DEFAULT_DBC,
    CanLink,
    Protocol,
    channel_mask,
    channels_of,
    frame_bits_worst_case,
    load_settings,
    schedule_load,
)
from wmr_hil.exceptions import ConfigError, LinkInitializationError
from wmr_hil.control.signals import PLANT_CHANNELS

pytestmark = pytest.mark.can


def test_dbc_loads_and_uses_float32_where_precision_matters():
    db = cantools.database.load_file(str(DEFAULT_DBC))
    floats = {s.name for m in db.messages for s in m.signals if s.is_float}
    assert floats == {"tau_left_nm", "tau_right_nm", "wheel_left_radps", "wheel_right_radps",
                      "x_m", "y_m", "theta_rad", *PLANT_CHANNELS}
    assert all(s.length == 32 for m in db.messages for s in m.signals if s.is_float)
    assert all(m.length <= 8 and not m.is_extended_frame for m in db.messages)


@pytest.mark.parametrize("name, data", [
    ("TorqueCmd", {"tau_left_nm": 1.25, "tau_right_nm": -3.5}),
    ("WheelFbLeft", {"wheel_left_radps": 12.5, "encoder_left_counts": -123, "counter_left": 255}),
    ("PoseTheta", {"theta_rad": -0.75, "pose_counter": 7}),
    ("SYNC", {"sync_counter": 42}),
    ("PlantFaultLoss", {"v_loss_frac": 0.25, "omega_loss_frac": 0.5}),
])
def test_round_trip_through_cantools(name, data):
    p = Protocol()
    f = p.frame(name, data)
    assert len(f.data) == p.length(name)
    got_name, got = p.decode(f.arbitration_id, f.data)
    assert got_name == name and got == data  # values exactly representable in float32


def test_float32_resolution_on_the_wire():
    p = Protocol()
    x = 3.14159265358979
    f = p.frame("PoseXY", {"x_m": x, "y_m": -x})
    _, d = p.decode(f.arbitration_id, f.data)
    assert d["x_m"] != x and abs(d["x_m"] - x) <= abs(x) * 2 ** -24


def test_node_ids_are_settings():
    p = Protocol(DEFAULT_DBC, drive_node_id=5, localisation_node_id=9)
    assert p.frame_id["TorqueCmd"] == 0x205 and p.frame_id["WheelFbLeft"] == 0x185
    assert p.frame_id["PoseXY"] == 0x189 and p.frame_id["HeartbeatDrive"] == 0x705
    assert p.frame_id["SYNC"] == 0x080
    with pytest.raises(ConfigError, match="nodes.localisation: must differ"):
        load_settings(drive_node_id=3, localisation_node_id=3)


def test_channel_mask_round_trip():
    for chans in (frozenset(), frozenset(PLANT_CHANNELS), frozenset({"v_loss_frac"})):
        assert channels_of(channel_mask(chans)) == chans


def test_settings_defaults_and_every_problem_at_once(tmp_path):
    s = load_settings()
    assert (s.interface, s.channel, s.bitrate, s.mode) == ("virtual", "vcan0", 1_000_000, "lockstep")
    bad = tmp_path / "can.toml"
    bad.write_text('[bus]\ninterface = "udp_multicast"\nbitrate = 5\nfoo = 1\n'
                   '[link]\nmode = "fast"\nresponse_timeout_s = -1\n', encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_settings(bad)
    msg = str(ei.value)
    for needle in ("bus.foo: unknown key", "bus.interface: python-can's udp_multicast is not allowed",
                   "bus.bitrate: must be 10000..1000000", "link.mode: must be one of lockstep, wall",
                   "link.response_timeout_s: must be > 0, got -1.0"):
        assert needle in msg
    with pytest.raises(ConfigError, match="udp_multicast"):
        CanLink(interface="udp_multicast")


# -- bus load --------------------------------------------------------------------------------

def test_frame_bits_hand_checked():
    # 8 bytes: 47 + 64 = 111 frame bits, floor((34 + 64 - 1) / 4) = 24 stuff bits
    assert frame_bits_worst_case(8) == 135
    assert frame_bits_worst_case(0) == 55   # 47 + floor(33/4) = 47 + 8
    assert frame_bits_worst_case(1) == 65
    assert frame_bits_worst_case(5) == 105
    assert frame_bits_worst_case(7) == 125
    with pytest.raises(ValueError, match="dlc"):
        frame_bits_worst_case(9)


def test_default_schedule_under_70_percent_at_1_mbit():
    d = schedule_load(Protocol(), 1000.0, 1_000_000, heartbeat_hz=10.0)
    # TorqueCmd 8 B + SYNC 1 B + 2 x WheelFb 7 B + PoseXY 8 B + PoseTheta 5 B
    assert d["bits_per_tick"] == 135 + 65 + 125 + 125 + 135 + 105 == 690
    assert d["bits_per_s"] == 690 * 1000 + 105 * 10
    assert d["load"] == pytest.approx(0.69105)
    assert d["status"] == "ok"
    assert d["load_with_plant_faults"] == pytest.approx(0.69105 + 0.270)


def test_refuse_above_100_percent_names_the_figures():
    # 5 kHz at 125 kbit/s: 690 * 5000 + 1050 = 3 451 050 bit/s, 2760.8 %
    d = schedule_load(Protocol(), 5000.0, 125_000)
    assert d["status"] == "refuse" and d["load_percent"] == pytest.approx(2760.84)
    with pytest.raises(LinkInitializationError) as ei:
        CanLink(dt_s=2e-4, bitrate=125_000, plant="reference", channel="never-opened")
    msg = str(ei.value)
    assert "690 bit/tick x 5000 Hz" in msg and "125000 bit/s" in msg and "2760.8 %" in msg


def test_warn_above_70_percent():
    d = schedule_load(Protocol(), 1000.0, 900_000)
    assert d["status"] == "warn" and d["load_percent"] == pytest.approx(76.78, abs=0.01)
    with pytest.warns(RuntimeWarning, match=r"bus load above 70 %.*76\.8 %"):
        link = CanLink(dt_s=1e-3, bitrate=900_000, plant="reference", channel="can-warn-test")
    try:
        assert link.bus_load()["status"] == "warn"
    finally:
        link.shutdown()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        link = CanLink(dt_s=1e-3, plant="reference", channel="can-nowarn-test")
        link.shutdown()
    assert math.isclose(link.bus_load()["load"], 0.69105)
