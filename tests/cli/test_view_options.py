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
