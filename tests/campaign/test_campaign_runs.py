"""One run per variant (in this process): rows, failures, FMU instance reuse, the results
folder (parquet and CSV, resume), and the report."""

import json

import pytest

import campaign_plants
from conftest import CONFIGS, run_cli
from wmr_hil.seam.registry import LINKS
from wmr_hil.campaign.store import ResultStore, read_manifest, read_rows
from wmr_hil.campaign.task import TIMING_COLUMNS, LinkPool, run_variant
from wmr_hil.campaign.variants import load_campaign
from wmr_hil.exceptions import ConfigError

SMOKE = CONFIGS / "campaigns" / "smoke.toml"


def same(a, b):
    return {k: v for k, v in a.items() if k not in TIMING_COLUMNS} == \
        {k: v for k, v in b.items() if k not in TIMING_COLUMNS}


@pytest.fixture(scope="module")
def smoke():
    return load_campaign(SMOKE)


@pytest.fixture(scope="module")
def smoke_rows(smoke):
    pool = LinkPool()
    return [run_variant(v, pool) for v in smoke.variants]


def test_rows_carry_parameters_metrics_status_and_timing(smoke, smoke_rows):
    r = smoke_rows[1]
    v = smoke.variants[1]
    assert r["run_id"] == v["run_id"] and r["status"] == "ok" and r["error"] is None
    assert r["controller"] == "ftc" and r["ticks"] == 3000 and r["completed"] is True
    assert r["faults[1].value"] == v["overrides"]["faults[1].value"] and r["seed"] == v["seed"]
    assert set(smoke.metrics) <= set(r) and r["detection_delay_s"] is not None
    assert r["wall_s"] > 0 and r["worker"].startswith("local:")
    # ftc detects and beats pid on every pair of the smoke campaign
    for pid, ftc in zip(smoke_rows[::2], smoke_rows[1::2]):
        assert ftc["rmse_position_after_fault_m"] < 0.1 * pid["rmse_position_after_fault_m"]
    # the seed matters (pose noise): two seeds, same fault -> different rows
    assert len({r["rmse_position_after_fault_m"] for r in smoke_rows[1::2]}) == 10


def test_a_run_that_raises_or_stops_is_a_row(smoke, monkeypatch):
    monkeypatch.setitem(LINKS.builtins, "test_raise", "campaign_plants:RaisingLink")
    v = dict(smoke.variants[0], plant="test_raise")
    r = run_variant(v, LinkPool())
    assert r["status"] == "error" and r["error"].startswith("RuntimeError: test plant raised at exchange")
    assert r["ticks"] == campaign_plants.FAIL_AT_TICK - 1 and r["completed"] is False
    bad = dict(smoke.variants[0], overrides={**smoke.variants[0]["overrides"], "duration_s": -1.0})
    r = run_variant(bad, LinkPool())
    assert r["status"] == "error" and "duration_s" in r["error"] and r["ticks"] is None
    # a scenario that stops itself (a non-finite measurement: the loop's safe stop)
    nan = dict(smoke.variants[0], overrides={**smoke.variants[0]["overrides"], "faults[2].kind": "nan"})
    r = run_variant(nan, LinkPool())
    assert r["status"] == "stopped" and "non-finite" in r["error"] and r["ticks"] == 1499


@pytest.mark.fmu
def test_fmu_instance_is_reset_between_runs_and_gives_the_fresh_rows(smoke, smoke_rows):
    """One instance per worker serves runs of other initial poses, plant channels and
    controllers, each equal to a freshly instantiated FMU (and to the reference plant)."""
    base = smoke.variants[:4]
    other = dict(base[1], overrides={**base[1]["overrides"], "initial.x_m": 4.0,
                                     "faults[1].start_s": 0.6})
    seq = [dict(v, plant="fmu") for v in (base[0], other, base[1], base[2], other, base[3])]
    fresh, kept = LinkPool(reuse=False), LinkPool(reuse=True)
    a = [run_variant(v, fresh) for v in seq]
    b = [run_variant(v, kept) for v in seq]
    kept.close()
    assert [r["link_reused"] for r in b] == [False, True, True, True, True, True]
    assert not any(r["link_reused"] for r in a) and fresh.made == 6 and kept.made == 1
    assert all(r["status"] == "ok" for r in a + b)
    for x, y in zip(a, b):
        assert same(x, y)
    for i, j in ((0, 0), (2, 1), (3, 2), (5, 3)):  # the FMU equals the reference plant
        assert a[i]["rmse_position_after_fault_m"] == pytest.approx(
            smoke_rows[j]["rmse_position_after_fault_m"], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_store_appends_rows_and_resume_skips_done_ones(tmp_path, smoke, smoke_rows, fmt):
    out = tmp_path / "out"
    st = ResultStore(out, smoke, fmt, flush_s=0.0)
    for r in smoke_rows[:7]:
        st.append(r)
    assert len(read_rows(out)) == 7  # on disk as they come
    st.close(counts={"ok": 7})
    back = read_rows(out)
    assert len(back) == 7 and all(same(a, b) for a, b in zip(back, smoke_rows[:7]))
    assert (out / "campaign.toml").read_text() == SMOKE.read_text()
    versions = json.loads((out / "versions.json").read_text())["client"]
    assert versions["wmr-hil"] and versions["distributed"] and versions["pyarrow"]
    with pytest.raises(ConfigError, match="--resume"):
        ResultStore(out, smoke, fmt)
    st = ResultStore(out, smoke, None, resume=True)
    assert st.done_ids() == {r["run_id"] for r in smoke_rows[:7]}
    for r in smoke_rows[7:]:
        st.append(r)
    st.close()
    m = read_manifest(out)
    assert len(m["sessions"]) == 2 and m["format"] == fmt and m["runs"] == 20
    assert [r["run_id"] for r in read_rows(out)] == [r["run_id"] for r in smoke_rows]


def test_a_row_cut_short_by_a_hard_kill_is_no_row(tmp_path, smoke, smoke_rows):
    out = tmp_path / "csv"
    st = ResultStore(out, smoke, "csv")
    for r in smoke_rows[:3]:
        st.append(r)
    st.close()
    with open(out / "runs.csv", "a") as f:
        f.write(smoke_rows[3]["run_id"] + ",scenarios/smoke_base.toml,pid,refer")  # SIGKILL here
    assert [r["run_id"] for r in read_rows(out)] == [r["run_id"] for r in smoke_rows[:3]]
    st = ResultStore(out, smoke, None, resume=True)
    st.append(smoke_rows[3])
    st.close()
    assert [r["run_id"] for r in read_rows(out)] == [r["run_id"] for r in smoke_rows[:4]]
    out = tmp_path / "pq"
    ResultStore(out, smoke).close()
    (out / "rows" / "part-000-00009.parquet.tmp").write_bytes(b"PAR1 half")
    ResultStore(out, smoke, resume=True).close()
    assert not list((out / "rows").glob("*.tmp")) and read_rows(out) == []


def test_resume_refuses_another_campaign_file(tmp_path, smoke, smoke_rows):
    out = tmp_path / "out"
    ResultStore(out, smoke).close()
    edited = tmp_path / "smoke.toml"
    edited.write_text(SMOKE.read_text().replace("n = 5", "n = 6").replace(
        '"scenarios/smoke_base.toml"', f'"{SMOKE.parent / "scenarios" / "smoke_base.toml"}"'))
    with pytest.raises(ConfigError, match="another campaign file"):
        ResultStore(out, load_campaign(edited), resume=True)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.txt").write_text("x")
    with pytest.raises(ConfigError, match="other files"):
        ResultStore(tmp_path / "junk", smoke)


def test_report_table_and_plots(tmp_path, smoke, smoke_rows):
    out = tmp_path / "out"
    st = ResultStore(out, smoke)
    for r in smoke_rows:
        st.append(r)
    st.append(dict(smoke_rows[0], run_id="x1", status="crashed", rmse_position_after_fault_m=None))
    st.close()
    code, text, err = run_cli("campaign", "report", str(out), "--json", str(tmp_path / "s.json"))
    assert code == 0, err
    assert "ftc" in text and "pid" in text and "delay med [ms]" in text
    doc = json.loads((tmp_path / "s.json").read_text())
    pid, ftc = doc["controllers"]["pid"], doc["controllers"]["ftc"]
    assert pid["runs"] == 11 and pid["failed"] == 1 and ftc["runs"] == 10 and ftc["failed"] == 0
    assert ftc["detected"] == 10 and pid["detected"] == 0
    assert ftc["rms_after_fault_median_m"] < pid["rms_after_fault_median_m"]
    assert ftc["detection_delay_median_s"] <= ftc["detection_delay_p95_s"] < 0.05
    names = sorted(p.name for p in (out / "report").iterdir())
    assert names == ["detection_delay_vs_fault_size.png", "rms_after_fault_by_controller.png",
                     "success_map.png"]
    for n in names:
        data = (out / "report" / n).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_each_worker_thread_has_its_own_pool(smoke):
    import threading

    from wmr_hil.campaign.task import close_process_pools, process_pool

    pools = {}
    both = threading.Barrier(2)

    def grab(name):
        pools[name] = process_pool()
        both.wait(timeout=10)  # both threads alive at once, as a worker's threads are

    threads = [threading.Thread(target=grab, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert pools[0] is not pools[1] and process_pool() is process_pool()
    assert process_pool(reuse=False) is not process_pool()
    close_process_pools()


def test_report_splits_controllers_by_plant_when_there_are_several(smoke_rows):
    from wmr_hil.campaign.report import summarise

    rows = smoke_rows[:4] + [dict(r, plant="fmu", run_id=r["run_id"] + "f") for r in smoke_rows[:4]]
    assert list(summarise(rows)) == ["pid @ reference", "ftc @ reference", "pid @ fmu", "ftc @ fmu"]
    assert list(summarise(smoke_rows)) == ["pid", "ftc"]


def test_workers_that_cannot_import_the_package_stop_the_campaign_at_once():
    import io

    from wmr_hil import __version__
    from wmr_hil.campaign.execute import CampaignError, _check_workers, worker_version

    class Client:
        def __init__(self, found):
            self.found = found

        def run(self, fn, on_error):
            assert fn is worker_version and on_error == "return"
            return self.found

    assert worker_version() == __version__
    with pytest.raises(CampaignError, match="tcp://h:1: ModuleNotFoundError: No module named 'wmr_hil'"):
        _check_workers(Client({"tcp://h:1": ModuleNotFoundError("No module named 'wmr_hil'"),
                               "tcp://h:2": __version__}), io.StringIO())
    out = io.StringIO()
    _check_workers(Client({"tcp://h:2": "0.0.1"}), out)
    assert "another wmr-hil" in out.getvalue() and "tcp://h:2 0.0.1" in out.getvalue()
