"""Bad input: every kind of malformed or inconsistent config exits non-zero naming the field."""

import shutil

import pytest

from conftest import CONFIGS, SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import ConfigError


@pytest.fixture
def tree(tmp_path):
    """A copy of configs/ to break."""
    dst = tmp_path / "configs"
    shutil.copytree(CONFIGS, dst)
    return dst


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


CASES = [
    # (file, old, new, expected fragments)
    ("scenarios/case2.toml", 'duration_s = 40.0', 'duration_s = 40.0\nspeed = 3',
     ["speed", "unknown key"]),
    ("scenarios/case2.toml", 'duration_s = 40.0', 'duration_s = "long"',
     ["duration_s", "'long'"]),
    ("robot.toml", "mass_kg = 15.0", "mass_kg = -15.0", ["mass_kg", "greater than 0", "-15.0"]),
    ("controllers.toml", "kp_v = 150.0", "kp_v = nan", ["controllers.pid.kp_v", "finite"]),
    ("controllers.toml", "k1 = 5.0", "k1 = inf", ["controllers.pid.k1", "finite"]),
    ("scenarios/case2.toml", "start_s = 5.0", "start_s = 50.0",
     ["evaluation.start_s", "duration_s", "50.0"]),
    ("scenarios/case2.toml", "start_s = 5.0", "start_s = 5.0\nend_s = 60.0",
     ["evaluation.end_s", "60.0"]),
    ("scenarios/case2.toml", 'channel = "v_loss_frac"', 'channel = "v_loss"',
     ["faults[0].channel", "v_loss"]),
    ("scenarios/case2.toml", "control_rate_hz = 1000.0", "control_rate_hz = 20000.0",
     ["control_rate_hz", "20000"]),
    ("scenarios/case2.toml", '[trajectory]\nkind = "circle"', '[trajectory]\nkind = "spiral"',
     ["trajectory.kind", "spiral"]),
    ("scenarios/case2.toml", "start_s = 8.0", "start_s = 8.0\nend_s = 7.0",
     ["faults[0].end_s", "7.0"]),
]


@pytest.mark.parametrize("fname,old,new,frags", CASES, ids=[c[3][0] for c in CASES])
def test_bad_config_exits_nonzero_naming_the_field(tree, fname, old, new, frags):
    _edit(tree / fname, old, new)
    code, out, err = run_cli("run", str(tree / "scenarios/case2.toml"), "--duration", "0.01")
    assert code == 2
    for f in frags:
        assert f in err, (f, err)


def test_every_problem_reported_at_once(tree):
    sc = tree / "scenarios/case2.toml"
    _edit(sc, "duration_s = 40.0", "duration_s = 40.0\nbogus = 1")
    _edit(sc, "start_s = 5.0", "start_s = -1.0")
    _edit(sc, 'channel = "v_loss_frac"', 'channel = "nope"')
    with pytest.raises(ConfigError) as ei:
        load_scenario(sc)
    probs = ei.value.problems
    assert len(probs) == 3, probs
    assert any("bogus" in p for p in probs)
    assert any("evaluation.start_s" in p and "-1.0" in p for p in probs)
    assert any("faults[0].channel" in p for p in probs)


def test_unknown_controller_lists_the_known_ones():
    code, out, err = run_cli("run", str(SCENARIOS / "case1.toml"), "--controller", "lqr")
    assert code == 2 and "lqr" in err and "pid, ipid, ftc" in err


def test_missing_and_unparsable_files(tmp_path):
    code, _, err = run_cli("run", str(tmp_path / "nope.toml"))
    assert code == 2 and "not found" in err
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    code, _, err = run_cli("run", str(bad))
    assert code == 2 and "not valid TOML" in err


def test_shipped_configs_validate():
    code, out, err = run_cli("validate", str(SCENARIOS / "case1.toml"), str(SCENARIOS / "case2.toml"))
    assert code == 0, err


def test_fault_profile_fields_are_declared_once():
    """The magnitude profile's fields are ScheduledChannel's; a fault (FaultSpec) and a
    scenario's [[faults]] entry (FaultEntry) carry exactly those names, with the same
    defaults where both have one."""
    import dataclasses

    from wmr_hil.config.models import FaultEntry
    from wmr_hil.seam.faults import FaultSpec
    from wmr_hil.seam.schedule import PROFILE_FIELDS, ScheduledChannel

    spec = {f.name: f.default for f in dataclasses.fields(FaultSpec)}
    sched = {f.name: f.default for f in dataclasses.fields(ScheduledChannel)}
    for name in PROFILE_FIELDS:
        assert name in spec and name in FaultEntry.model_fields, name
        if name not in ("end_s", "profile"):  # end_s None in a file is "never": math.inf
            assert spec[name] == sched[name] == FaultEntry.model_fields[name].default, name
    assert set(FaultEntry.model_fields) == set(spec) - {"where"}
    f = FaultSpec("v_loss_frac", start_s=1.0, profile="ramp", slope_per_s=0.5, value=0.2,
                  ramp_in_s=0.3)
    assert f.magnitude() == ScheduledChannel("v_loss_frac", "ramp", 1.0, value=0.2,
                                             slope_per_s=0.5, ramp_in_s=0.3)
