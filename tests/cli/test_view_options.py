"""Bad input for the view options is refused before anything runs (exit 2, naming the flag):
--live-port / --live-wait without --live, --format mcap with --report (it draws from the
CSV), a --report folder that cannot be made, --report on a campaign run."""

from __future__ import annotations

import pytest

from conftest import run_cli


@pytest.mark.parametrize("args, frag", [
    (("--live-port", "0"), "--live-port: has effect only with --live"),
    (("--live-wait", "1"), "--live-wait: has effect only with --live"),
    (("--live", "--live-port", "70000"), "--live-port"),
    (("--record", "{tmp}/r", "--format", "mcap", "--report", "{tmp}/rep"), "--format mcap: --report"),
    (("--report", "{tmp}/missing/deeper"), "--report"),
])
def test_run_refuses(tmp_path, args, frag):
    args = [a.format(tmp=tmp_path) for a in args]
    code, out, err = run_cli("run", "case1", "--plant", "reference", "--duration", "0.01", *args)
    assert code == 2 and frag in err, (code, err)
    assert not (tmp_path / "r").exists()


def test_campaign_run_refuses_report(tmp_path):
    code, out, err = run_cli("campaign", "smoke", "--report", str(tmp_path))
    assert code == 2 and "--report: an option of 'campaign report DIR'" in err, err


def test_compare_records_without_a_controllers_list(tmp_path):
    """`compare SCENARIO --record DIR` with the default controllers (was: TypeError, the
    recording names checked over a None list); --plot went the same way."""
    import re as _re

    from conftest import SCENARIOS
    text = (SCENARIOS / "case2.toml").read_text(encoding="utf-8")
    text = _re.sub(r"(?m)^duration_s\s*=.*$", "duration_s = 0.02", text)
    text = _re.sub(r"(?m)^start_s = 5\.0$", "start_s = 0.0", text)
    text = _re.sub(r"(?m)^start_s = 8\.0$", "start_s = 0.01", text)
    sc = tmp_path / "scenarios" / "tiny.toml"
    sc.parent.mkdir()
    sc.write_text(text, encoding="utf-8")
    for f in ("robot.toml", "controllers.toml"):
        (tmp_path / f).write_text((SCENARIOS.parent / f).read_text(encoding="utf-8"), encoding="utf-8")
    code, out, err = run_cli("compare", str(sc), "--plant", "reference", "--record", str(tmp_path / "r"))
    assert code == 0, err
    from wmr_hil.run.sensing import default_controllers
    from wmr_hil.config.scenario import load_scenario
    names = default_controllers(load_scenario(sc))
    assert sorted(p.name for p in (tmp_path / "r").glob("*.csv")) == \
        sorted(f"case2_{n}_reference.csv" for n in names)
