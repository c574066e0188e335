"""Names from configs used in file names are made safe; nothing is written outside the
chosen folder; output paths are checked before the run (a finished run keeps its results)."""

import json
import shutil

import pytest

from conftest import CONFIGS, run_cli
from wmr_hil.exceptions import BadInputError
from wmr_hil.config.inputs import MAX_NAME_CHARS, path_inside, safe_name
from wmr_hil.run.recording import Recorder, recording_name


@pytest.mark.parametrize("name, expected", [
    ("case2", "case2"), ("../../etc/passwd", "_etc_passwd"), ("a/b\\c", "a_b_c"),
    ("..", None), ("name with spaces", "name_with_spaces"), ("x" * 200, "x" * MAX_NAME_CHARS),
    ("\u00e9t\u00e9", "_t_"), (".hidden", "hidden"), ("a\x00b", "a_b")])
def test_safe_name(name, expected):
    if expected is None:
        with pytest.raises(BadInputError, match="nothing usable"):
            safe_name(name)
    else:
        assert safe_name(name) == expected
        assert "/" not in safe_name(name) and not safe_name(name).startswith(".")


def test_path_inside_refuses_escapes(tmp_path):
    assert path_inside(tmp_path, "a.csv") == tmp_path.resolve() / "a.csv"
    for bad in ("../a.csv", "sub/../../a.csv", "/etc/passwd"):
        with pytest.raises(BadInputError, match="outside"):
            path_inside(tmp_path, bad)


def test_recorder_never_writes_outside_its_folder(tmp_path):
    rec = Recorder(tmp_path / "runs", "../../escape/x", {})
    rec.close()
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["_escape_x.csv", "_escape_x.meta.json"]
    assert not (tmp_path / "escape").exists()
    assert recording_name("../a", "b/c", "fmu") == "_a_b_c_fmu"


def test_hostile_scenario_and_controller_names_stay_in_the_record_folder(tmp_path):
    tree = tmp_path / "configs"
    shutil.copytree(CONFIGS, tree, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    sc = tree / "scenarios" / "case1.toml"
    # the names are the point, not the run: 6 s (the evaluation starts at 5 s) instead of 40 s
    sc.write_text(sc.read_text().replace('name = "case1"', 'name = "../../../escaped/case1"', 1)
                  .replace("duration_s = 40.0", "duration_s = 6.0", 1))
    ctl = tree / "controllers.toml"
    ctl.write_text(ctl.read_text().replace("[controllers.pid]", '[controllers."../pid"]', 1))
    rec = tmp_path / "rec"
    code, out, err = run_cli("compare", str(sc), "--plant", "reference", "--controllers-list",
                             "../pid", "--record", str(rec), "--plot", str(tmp_path / "figs"),
                             "--json", str(tmp_path / "c.json"))
    assert code == 0, err
    written = sorted(p.name for p in rec.iterdir())
    assert written == ["_escaped_case1_pid_reference.csv", "_escaped_case1_pid_reference.meta.json"], written
    assert all(p.parent == tmp_path / "figs" for p in (tmp_path / "figs").rglob("*.png"))
    assert not (tmp_path.parent / "escaped").exists() and not (tmp_path / "escaped").exists()
    assert json.loads((tmp_path / "c.json").read_text())["scenario"] == "../../../escaped/case1"


def test_a_bad_output_path_is_refused_before_anything_runs(tmp_path):
    """The run would take seconds; the refusal comes first, and nothing is recorded."""
    code, out, err = run_cli("run", "case2", "--plant", "reference", "--record",
                             str(tmp_path / "rec"), "--json", str(tmp_path / "no" / "x.json"))
    assert code == 2 and "--json" in err and "rmse" not in out
    assert not (tmp_path / "rec").exists()
