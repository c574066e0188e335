"""Campaign files: validation (every problem at once, exit 2), variants, seeds, run ids."""

import hashlib
import json
import os
import subprocess
import sys
import textwrap

import pytest

from conftest import CONFIGS, run_cli
from wmr_hil.campaign.paths import check_path, format_path, parse_path, set_path
from wmr_hil.campaign.variants import load_campaign, run_id
from wmr_hil.config.scenario import ScenarioModel
from wmr_hil.config.inputs import read_toml
from wmr_hil.exceptions import ConfigError

SMOKE = CONFIGS / "campaigns" / "smoke.toml"
SWEEP = CONFIGS / "campaigns" / "observer_sweep.toml"
BASE = CONFIGS / "campaigns" / "scenarios" / "smoke_base.toml"


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_paths_parse_check_and_set():
    raw = read_toml(BASE, "scenario")
    assert parse_path("faults[0].value") == ("faults", 0, "value")
    assert format_path(parse_path(" evaluation.start_s ")) == "evaluation.start_s"
    for bad in ("a..b", "[0]", "faults[0]value", "faults.[0]", "", "1x"):
        with pytest.raises(ValueError):
            parse_path(bad)
    assert check_path(ScenarioModel, raw, parse_path("faults[2].value")) is None
    assert check_path(ScenarioModel, raw, parse_path("seed")) is None  # a field, absent in the file
    assert check_path(ScenarioModel, raw, parse_path("isolation.hold_s")) is None  # table absent
    assert check_path(ScenarioModel, raw, parse_path("trajectory.radius_m")) is None  # free-form key
    assert "no faults[3]" in check_path(ScenarioModel, raw, parse_path("faults[3].value"))
    why = check_path(ScenarioModel, raw, parse_path("faults[0].valu"))
    assert "no field 'valu'" in why and "value" in why
    assert "no field 'x'" in check_path(ScenarioModel, raw, parse_path("duration_s.x"))
    assert "no field 'bogus'" in check_path(ScenarioModel, raw, parse_path("trajectory.bogus"))
    set_path(raw, parse_path("isolation.hold_s"), 0.5)
    set_path(raw, parse_path("faults[1].value"), 0.2)
    assert raw["isolation"] == {"hold_s": 0.5} and raw["faults"][1]["value"] == 0.2


def test_smoke_expands_to_20_seeded_variants_with_unique_stable_ids():
    a, b = load_campaign(SMOKE), load_campaign(SMOKE)
    assert len(a.variants) == 20 and a.duplicates == 0
    ids = [v["run_id"] for v in a.variants]
    assert len(set(ids)) == 20 and ids == [v["run_id"] for v in b.variants]
    assert [v["overrides"] for v in a.variants] == [v["overrides"] for v in b.variants]
    # sampled: 5 distinct values of the velocity loss in [0.05, 0.4], each with its seed
    vals = {v["overrides"]["faults[1].value"] for v in a.variants}
    assert len(vals) == 5 and all(0.05 <= x <= 0.4 for x in vals)
    # one grid axis sets three fields together
    assert all(len({v["overrides"][f"faults[{i}].start_s"] for i in range(3)}) == 1 for v in a.variants)
    assert a.columns[:5] == ["scenario", "controller", "plant", "seed", "repeat"]
    # the id is the hash of the parameters and the seed: nothing else
    v = a.variants[0]
    ident = {k: v[k] for k in ("scenario", "controller", "plant", "plant_options", "overrides",
                               "gains", "robot", "controllers_file")}
    assert v["run_id"] == hashlib.sha256(json.dumps(ident, sort_keys=True, separators=(",", ":"))
                                         .encode()).hexdigest()[:16]


def test_run_ids_do_not_depend_on_the_process_or_key_order(tmp_path):
    code = ("from wmr_hil.campaign.variants import load_campaign;"
            f"print(' '.join(v['run_id'] for v in load_campaign({str(SMOKE)!r}).variants))")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout.strip()
            for seed in ("1", "2")}
    assert len(outs) == 1 and outs.pop().split() == [v["run_id"] for v in load_campaign(SMOKE).variants]
    g1 = write(tmp_path, f"""
        [campaign]
        name = "g"
        scenarios = ["{BASE}"]
        controllers = ["pid"]
        [grid]
        "faults[1].value" = [0.1, 0.2]
        seed = [1, 2]
        """, "g1.toml")
    g2 = write(tmp_path, f"""
        [campaign]
        name = "g"
        scenarios = ["{BASE}"]
        controllers = ["pid"]
        [grid]
        seed = [1, 2]
        "faults[1].value" = [0.1, 0.2]
        """, "g2.toml")
    ids1 = {v["run_id"] for v in load_campaign(g1).variants}
    assert ids1 == {v["run_id"] for v in load_campaign(g2).variants} and len(ids1) == 4


def test_sample_seed_repeats_and_duplicates(tmp_path):
    def camp(seed, repeats=1, extra=""):
        return load_campaign(write(tmp_path, f"""
            [campaign]
            name = "s"
            scenarios = ["{BASE}"]
            controllers = ["pid"]
            repeats = {repeats}
            {extra}
            [sample]
            n = 4
            seed = {seed}
            [sample.params]
            "faults[1].value" = {{ uniform = [0.1, 0.2] }}
            "faults[0].amplitude" = {{ loguniform = [0.01, 1.0] }}
            "faults[2].value" = {{ choice = [0.0001, 0.0002] }}
            "gains.k_fo" = {{ integers = [100, 300] }}
            """, f"s{seed}{repeats}.toml"))
    a, b, c = camp(3), camp(3), camp(4)
    assert [v["overrides"] for v in a.variants] == [v["overrides"] for v in b.variants]
    assert [v["overrides"] for v in a.variants] != [v["overrides"] for v in c.variants]
    assert all(100 <= v["gains"]["k_fo"] <= 300 and isinstance(v["gains"]["k_fo"], int) for v in a.variants)
    r = camp(3, repeats=3)
    assert len(r.variants) == 12 and sorted({v["seed"] for v in r.variants}) == [1, 2, 3]
    # a seed grid that overlaps the repeats' seeds: equal runs run once
    d = camp(3, repeats=2, extra="[grid]\nseed = [1, 2]")
    assert d.duplicates == 4 and len(d.variants) == 12


def test_every_problem_at_once_with_field_value_and_expectation(tmp_path):
    p = write(tmp_path, f"""
        [campaign]
        name = "bad"
        scenarios = ["{BASE}", "no_such_scenario"]
        controllers = ["pid", "nope"]
        plants = ["reference", "warp"]
        metrics = ["rmse_position_m", "rmse_speed"]
        [set]
        "faults[0].valu" = 1.0
        "faults[9].value" = 1.0
        "gains.kp_vv" = 1.0
        [grid]
        "faults[1].value" = [0.1, "big"]
        "gains.k_fo" = [-5.0]
        "evaluation.start_s" = [0.5, 99.0]
        [sample]
        n = 2
        seed = 1
        [sample.params]
        "faults[2].value" = {{ uniform = [2.0, 1.0] }}
        [report]
        fault_size = "faults[0].start_s"
        """)
    code, out, err = run_cli("campaign", str(p))
    assert code == 2, err
    for needle in ("faults[0].valu", "no field 'valu'",
                   "faults[9].value", "no faults[9]",
                   "gains.kp_vv", "controllers have no field 'kp_vv'",
                   "no_such_scenario", "packaged scenarios are",
                   "sample.params.faults[2].value", "lo <= hi"):
        assert needle in err, (needle, err)
    # the file is fixed one layer at a time: the shape first, then the names, then values
    p = write(tmp_path, f"""
        [campaign]
        name = "bad"
        scenarios = ["{BASE}"]
        controllers = ["pid", "nope"]
        plants = ["reference", "warp"]
        """, "c2.toml")
    err = run_cli("campaign", str(p))[2]
    assert "'nope' is not in" in err and "defines: pid" in err and "unknown link 'warp'" in err
    p = write(tmp_path, f"""
        [campaign]
        name = "bad"
        scenarios = ["{BASE}"]
        controllers = ["pid"]
        metrics = ["rmse_position_m", "rmse_speed"]
        [grid]
        "faults[1].value" = [0.1, "big"]
        "gains.k_fo" = [-5.0]
        "evaluation.start_s" = [0.5, 99.0]
        [report]
        fault_size = "faults[0].start_s"
        """, "c3.toml")
    code, _, err = run_cli("campaign", str(p))
    assert code == 2
    for needle in ("faults[1].value = 'big'", "must be a valid number",
                   "evaluation.start_s = 99.0", "must be < duration_s",
                   "gains.k_fo: must be greater than 0, got -5.0",
                   "campaign.metrics[1]: unknown metric 'rmse_speed'",
                   "report.fault_size: 'faults[0].start_s' is not a swept field"):
        assert needle in err, (needle, err)


@pytest.mark.parametrize("text, needle", [
    ("[campaign]\nname = 'x'\nscenarios = []\ncontrollers = ['pid']", "campaign.scenarios"),
    ("[campaign]\nname = '../x'\nscenarios = ['case1']\ncontrollers = ['pid']", "names the results folder"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\nrepeats = 0", "campaign.repeats"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\nbogus = 1", "campaign.bogus: unknown key"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\n[grid]\ncontroller = ['ftc']",
     "listed in [campaign] controllers"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\n[grid]\nseed = []", "grid.seed"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\n[set]\nseed = 1\n[grid]\nseed = [2]",
     "sets seed, which set.seed sets already"),
    ("[campaign]\nname = 'x'\nscenarios = ['case1']\ncontrollers = ['pid']\n[plant_options.fmu]\nplant_config = 'a'",
     "plant_options.fmu: not one of campaign.plants"),
    ("[campaign\n", "not valid TOML"),
])
def test_bad_campaign_files_exit_2(tmp_path, text, needle):
    code, _, err = run_cli("campaign", str(write(tmp_path, text)))
    assert code == 2 and needle in err and "Traceback" not in err, err


def test_unknown_campaign_and_bad_flags_exit_2(tmp_path):
    code, _, err = run_cli("campaign", "no_such_campaign")
    assert code == 2 and "packaged campaigns are: observer_sweep, smoke" in err
    assert run_cli("campaign", str(SMOKE), "--workers", "0")[0] == 2
    assert run_cli("campaign", str(SMOKE), "--scheduler", "tcp://127.0.0.1:99999")[0] == 2
    code, _, err = run_cli("campaign", str(SMOKE), "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786")
    assert code == 2 and "--workers" in err
    code, _, err = run_cli("campaign", "report", str(tmp_path))
    assert code == 2 and "not a campaign results folder" in err
    with pytest.raises(ConfigError):
        load_campaign(tmp_path)


def test_sensor_presets_are_a_field_like_any_other(tmp_path):
    text = f"""
        [campaign]
        name = "s"
        scenarios = ["{BASE}"]
        controllers = ["ftc"]
        [grid]
        "sensors.preset" = [%s]
        """
    c = load_campaign(write(tmp_path, text % '"ideal", "mocap", "lidar"'))
    assert [v["overrides"]["sensors.preset"] for v in c.variants] == ["ideal", "mocap", "lidar"]
    assert "false_alarms_per_hour" in c.metrics  # what the runs report, picked up by name
    code, _, err = run_cli("campaign", str(write(tmp_path, text % '"mocap", "sonar"', "bad.toml")))
    assert code == 2 and "sensors.preset = 'sonar'" in err, err


def test_dry_run_lists_the_runs_and_runs_nothing(tmp_path):
    code, out, err = run_cli("campaign", "smoke", "--dry-run", "--out", str(tmp_path / "o"))
    assert code == 0, err
    assert "campaign smoke: valid; 20 run(s)" in out and "faults[1].value" in out
    assert len([line for line in out.splitlines() if line.startswith("  ")]) == 10
    assert not (tmp_path / "o").exists()


def test_shipped_campaigns_are_valid():
    smoke, sweep = load_campaign(SMOKE), load_campaign(SWEEP)
    assert len(smoke.variants) == 20
    assert 200 <= len(sweep.variants) <= 500
    assert {v["controller"] for v in sweep.variants} == {"pid", "ipid", "ftc"}
    assert {"seed"} < set(sweep.swept) and sweep.spec.report.fault_size in sweep.swept
    assert run_id(sweep.variants[0]) == sweep.variants[0]["run_id"]
