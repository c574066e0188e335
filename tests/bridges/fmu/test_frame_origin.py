"""``[frame] origin = "scenario"``: a plant FMU without initial-pose parameters starts at its
own origin and its pose is carried into the scenario's frame at the seam; it moves as the
same FMU told the initial pose does (issue 19). Refusal stays the default."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

from conftest import ROOT
from wmr_hil.bridges.fmu import FmuLink
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.exceptions import BadInputError
from wmr_hil.seam.fmubuild import cached_fmu

pytestmark = pytest.mark.fmu

POSE = ("initPosX_mm", "initPosY_mm", "initHeading_deg")


@pytest.fixture(scope="module")
def acme():
    d = ROOT / "tests" / "fmu_thirdparty"
    doc = tomllib.loads((d / "thirdparty.toml").read_text())
    doc["fmu"]["path"] = str(cached_fmu(d, "3.0"))
    return doc


def at_origin(doc, origin="scenario"):
    out = copy.deepcopy(doc)
    for k in POSE:
        del out["parameters"][k]
    out["frame"] = {"origin": origin}
    return out


def run(mp, ini, n=1500):
    with FmuLink(RobotParams(), ini, plant_config=mp) as link:
        rows = [link.start()]
        rows += [link.exchange(1.0 + 0.4 * math.sin(0.004 * k), 0.6, 1e-3) for k in range(n)]
    return rows


@pytest.mark.parametrize("ini", [InitialState(x_m=1.0, y_m=-2.0, theta_rad=0.7),
                                 InitialState(x_m=-3.0, y_m=0.5, theta_rad=-2.9)], ids=["ne", "sw"])
def test_a_plant_at_its_origin_moves_as_one_told_the_initial_pose(acme, ini):
    told, carried = run(acme, ini), run(at_origin(acme), ini)
    assert carried[0].x_m == ini.x_m and carried[0].theta_rad == ini.theta_rad
    worst = max(abs(a - b) if i != 3 else abs(math.remainder(a - b, 2 * math.pi))
                for ra, rb in zip(told, carried) for i, (a, b) in enumerate(zip(ra, rb)))
    assert worst <= 1e-9, worst  # the plant's own RK4 in another frame: rounding (mm, deg)
    assert math.dist((told[-1].x_m, told[-1].y_m), (ini.x_m, ini.y_m)) > 0.5  # it went somewhere


def test_refusal_stays_the_default(acme):
    with pytest.raises(BadInputError, match=r"initial.x_m = 1.0 but FMU .* starts at x_m = 0.0"):
        FmuLink(RobotParams(), InitialState(x_m=1.0), plant_config=at_origin(acme, "plant")).start()


def test_origin_scenario_with_initial_pose_parameters_is_refused(acme):
    mp = copy.deepcopy(acme)
    mp["frame"] = {"origin": "scenario"}
    with pytest.raises(BadInputError, match=r"frame.origin = \"scenario\": .* parameters initHeading_deg, "
                                            r"initPosX_mm, initPosY_mm must not be set from the initial pose"):
        FmuLink(plant_config=mp)
    with pytest.raises(BadInputError, match=r"frame.origin: must be \"plant\" or \"scenario\", got 'world'"):
        FmuLink(plant_config=dict(acme, frame={"origin": "world"}))
