"""The FMU a bus node serves is named like the FMU link's own (issue 10): path, model name,
FMI version, GUID or instantiation token, in the table header, the JSON and the recording,
for ``--plant can`` (every drive profile) and ``--plant zenoh``; a node the link did not start
says so ("external node"), a zenoh node reports its own FMU on its info queryable."""

from __future__ import annotations

import json
import uuid

import pytest

from conftest import run_cli
from wmr_hil.bridges.can import CanLink
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR, load_settings
from wmr_hil.bridges.fmu import describe_plant_config
from wmr_hil.resources import config_path

from drives_helpers import DT, INITIAL, ROBOT, link_config  # noqa: E402

FMI3 = str(config_path("plants") / "wmr_plant_fmi3.toml")


def header_line(fmu: dict) -> str:
    tok = ("guid", fmu["guid"]) if "guid" in fmu else ("instantiationToken", fmu["instantiation_token"])
    return f"FMU: {fmu['model_name']} (FMI {fmu['fmi_version']}, {tok[0]} {tok[1]}), {fmu['path']}"


def run_and_read(tmp_path, *args):
    out, rec = tmp_path / "out.json", tmp_path / "rec"
    code, stdout, err = run_cli("run", "case1", "--duration", "0.05", "--json", str(out),
                                "--record", str(rec), *args)
    assert code == 0, err
    doc = json.loads(out.read_text())
    meta = json.loads(next(rec.glob("*.meta.json")).read_text())
    return stdout, doc["plant_info"], meta["plant"]


@pytest.mark.fmu
@pytest.mark.can
@pytest.mark.parametrize("profile, plant_config", [("can", None), ("cia402", None), ("odrive", FMI3)])
def test_can_names_the_fmu_its_node_serves_in_header_json_and_recording(tmp_path, profile, plant_config):
    args = ["--plant", "can", "--link-config", str(CAN_CONFIG_DIR / f"{profile}.toml")]
    if plant_config:
        args += ["--plant-config", plant_config]
    stdout, info, meta = run_and_read(tmp_path, *args)
    want = describe_plant_config(plant_config)
    assert info["served_plant"] == "fmu" and info["fmu"] == want["fmu"]
    assert info["mapping"] == want["mapping"]
    assert info["fmu"]["fmi_version"] == ("3.0" if plant_config else "2.0")
    assert info["fmu"]["guid" if plant_config is None else "instantiation_token"]
    assert header_line(info["fmu"]) in stdout
    assert meta["fmu"] == info["fmu"] and meta["link"] == "can" and meta["served_plant"] == "fmu"


@pytest.mark.fmu
@pytest.mark.can
@pytest.mark.parametrize("profile", ("can", "cia402", "odrive"))
def test_can_reports_the_fmu_the_thread_node_instantiated(tmp_path, profile):
    cfg = CAN_CONFIG_DIR / f"{profile}.toml"
    link = CanLink(ROBOT, INITIAL, DT, link_config=cfg, plant_config=FMI3,
                   channel=f"sp-{uuid.uuid4().hex[:8]}")
    try:
        served = link._node.plant.describe()  # the FmuLink the simulated side really runs
        assert served["link"] == "fmu"
        d = link.describe()
        assert d["fmu"] == served["fmu"] and d["mapping"] == served["mapping"]
    finally:
        link.shutdown()


@pytest.mark.can
def test_can_reference_plant_and_external_node_are_stated(tmp_path):
    from wmr_hil.bridges.can.registry import make_sim
    from wmr_hil.seam.reference import ReferencePlantLink
    link = CanLink(ROBOT, INITIAL, DT, link_config=CAN_CONFIG_DIR / "odrive.toml", plant="reference",
                   channel=f"sp-{uuid.uuid4().hex[:8]}")
    try:
        d = link.describe()
        assert d["served_plant"] == "reference" and "fmu" not in d
    finally:
        link.shutdown()
    # drives already on the bus (started by someone else): the link cannot know the FMU
    cfg = link_config(tmp_path, "cia402", link={"node": "external"})
    ch = f"sp-{uuid.uuid4().hex[:8]}"
    sim = make_sim(load_settings(cfg, channel=ch), lambda: ReferencePlantLink(ROBOT, INITIAL, 1e-3))
    sim.start_thread()
    try:
        link = CanLink(ROBOT, INITIAL, DT, link_config=cfg, channel=ch)
        try:
            d = link.describe()
            assert d["served_plant"] == "external node" and "fmu" not in d
            assert "cannot know the plant (or FMU)" in d["plant_note"]
        finally:
            link.shutdown()
        cli = link_config(tmp_path, "cia402", link={"node": "external"}, bus={"channel": ch})
        stdout, info, meta = run_and_read(tmp_path, "--plant", "can", "--link-config", str(cli))
        assert "plant behind the can link: external node (external node: not started by this link" in stdout
        assert "FMU:" not in stdout
        assert info["served_plant"] == meta["served_plant"] == "external node"
    finally:
        sim.stop()


@pytest.mark.fmu
@pytest.mark.zenoh
def test_zenoh_names_the_fmu_its_node_serves_in_header_json_and_recording(tmp_path):
    stdout, info, meta = run_and_read(tmp_path, "--plant", "zenoh", "--plant-config", FMI3)
    want = describe_plant_config(FMI3)
    assert info["served_plant"] == "fmu" and info["fmu"] == want["fmu"]
    assert info["fmu"]["fmi_version"] == "3.0" and info["fmu"]["instantiation_token"]
    assert header_line(info["fmu"]) in stdout
    assert meta["fmu"] == info["fmu"] and meta["link"] == "zenoh"


@pytest.mark.fmu
@pytest.mark.zenoh
def test_an_external_zenoh_node_reports_its_own_fmu_on_its_info_queryable():
    from wmr_hil.bridges import zenoh as zb
    port = zb.free_port()
    node = zb.ZenohPlantNode(ROBOT, INITIAL, plant="fmu", plant_config=FMI3, robot_id="bot9",
                             listen=[zb.loopback_endpoint(port)], connect=[])
    node.start_thread()
    try:
        link = zb.ZenohLink(ROBOT, INITIAL, dt_s=1e-3, node="external", robot_id="bot9",
                            endpoint=zb.loopback_endpoint(port), connect_timeout_s=5.0)
        try:
            d = link.describe()
            assert d["fmu"] == describe_plant_config(FMI3)["fmu"] and d["served_plant"] == "fmu"
            assert d["node"] == "external" and "external node reports it" in d["plant_note"]
        finally:
            link.shutdown()
    finally:
        node.stop()
    ref = zb.ZenohPlantNode(ROBOT, INITIAL, plant="reference", listen=[zb.loopback_endpoint(zb.free_port())],
                            connect=[])
    assert ref.info()["plant"] == "reference" and "fmu" not in ref.info()
