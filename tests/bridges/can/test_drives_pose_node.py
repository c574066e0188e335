"""A localisation node of another make (issue 20): liveness by a CANopen heartbeat or by its
pose frames alone (``pose.heartbeat``), a PoseTheta counter that starts anywhere; lockstep
runs pair each cycle with the node's counter from its start. A node that sends no
heartbeat, met with the default ``pose.heartbeat = "wmr"``, is refused with the setting
that admits it; a node that stops sending poses mid-run is a safe stop at zero torque."""

from __future__ import annotations

import pytest

from wmr_hil.exceptions import LinkInitializationError, LinkTimeoutError

from drives_helpers import Listener, make_link  # noqa: E402
from test_drives_link import bus_of, run  # noqa: E402
from test_drives_senders import zero_torque_last  # noqa: E402

pytestmark = pytest.mark.can


@pytest.mark.parametrize("profile, heartbeat, start", [
    ("cia402", "none", 200), pytest.param("odrive", "none", 200, marks=pytest.mark.slow),
    pytest.param("cia402", "canopen", 77, marks=pytest.mark.slow),
    pytest.param("odrive", "canopen", 77, marks=pytest.mark.slow)])
def test_a_pose_node_of_another_make_runs(tmp_path, profile, heartbeat, start):
    link = make_link(tmp_path, profile, sections={
        "pose": {"heartbeat": heartbeat},
        "sim": {"localisation_heartbeat": heartbeat, "pose_counter_start": start}})
    res = run(link, 0.3, faults=[])  # no plant channel to fault on such a node
    st = link.stats()
    assert res.completed and res.ticks == 300
    # every cycle's pose was this cycle's (the counter from its start + k, wrapping at 256)
    assert st["stale"] == 0 and st["lost"] == 0 and st["measurements"] == res.ticks + 1
    assert link.plant_channels == frozenset()  # only the project's own heartbeat announces them


def test_a_node_without_heartbeat_is_refused_naming_the_setting(tmp_path):
    with pytest.raises(LinkInitializationError) as ei:  # at attach, as the link is made
        make_link(tmp_path, "cia402", sections={"link": {"start_timeout_s": 0.3},
                                                "sim": {"localisation_heartbeat": "none"}})
    assert str(ei.value) == (
        "cia402: no heartbeat from the localisation node 3 (frame id 0x703, pose.heartbeat = "
        "\"wmr\"; a node that sends only its pose frames: pose.heartbeat = \"none\") within 0.3 s")


@pytest.mark.parametrize("profile", ["cia402", pytest.param("odrive", marks=pytest.mark.slow)])
def test_a_pose_node_that_stops_is_a_safe_stop(tmp_path, profile):
    link = make_link(tmp_path, profile, sections={
        "link": {"response_timeout_s": 0.2}, "pose": {"heartbeat": "none"},
        "sim": {"localisation_heartbeat": "none"}})
    lis = Listener(bus_of(link))
    bench = link._node.bench

    def on_tick(k, t):
        if k == 150:
            bench.loc_node_id = None  # the node goes silent (send_pose sends nothing)
    with pytest.raises(LinkTimeoutError) as ei:
        run(link, 0.5, faults=[], on_tick=on_tick)
    frames = lis.drain()
    res = ei.value.result
    assert "had left wheel, right wheel" in str(ei.value) and "PoseTheta" not in str(ei.value).split("had")[1]
    assert res.ticks == 150 and not res.completed
    assert zero_torque_last(profile, frames)
