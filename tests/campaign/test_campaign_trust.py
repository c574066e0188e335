"""What makes a campaign trustworthy left alone (issue 22), in this process:

- the results folder reads as one table with the declared types (pyarrow's read_table and
  dataset, pandas; Dask in the slow tier), on a folder whose part files mix ok, error,
  crashed and timeout rows (so columns are all null in some parts);
- validation by arithmetic: a 10^9-run grid is refused with its count, without expanding
  it; values out of the scenario field's own bounds, strings for numbers, missing files;
- a run over its wall-time limit stops itself at zero torque and its row says timeout;
- --dry-run's count, --limit and --only.
"""

import json
import math
import textwrap

import pytest

import campaign_plants
from conftest import CONFIGS, run_cli
from wmr_hil.campaign.schema import EXTRA
from wmr_hil.campaign.store import ResultStore, read_manifest, read_rows
from wmr_hil.campaign.task import (STATUS_CRASHED, STATUS_TIMEOUT, TIMING_COLUMNS, LinkPool, failed_row,
                                   run_variant)
from wmr_hil.campaign.variants import load_campaign
from wmr_hil.exceptions import ConfigError
from wmr_hil.seam.registry import LINKS

SMOKE = CONFIGS / "campaigns" / "smoke.toml"
BASE = CONFIGS / "campaigns" / "scenarios" / "smoke_base.toml"
ARROW = {"string": "string", "int64": "int64", "float64": "double", "bool": "bool"}


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def head(extra="", grid="", name="t"):
    return f"""
        [campaign]
        name = "{name}"
        scenarios = ["{BASE}"]
        controllers = ["pid", "ftc"]
        {extra}
        [set]
        duration_s = 2.0
        {grid}
        """


@pytest.fixture(scope="module")
def smoke():
    return load_campaign(SMOKE)


@pytest.fixture(scope="module")
def mixed_folder(tmp_path_factory, smoke):
    """A parquet results folder of 4 ok rows, then a part of failures only (error from a
    raising plant, crashed, timeout: every metric null there), then ok rows again."""
    out = tmp_path_factory.mktemp("mixed") / "out"
    pool = LinkPool()
    short = {"duration_s": 0.6, "evaluation.start_s": 0.1, **{f"faults[{i}].start_s": 0.3 for i in range(3)}}
    ok = [run_variant(dict(v, overrides={**v["overrides"], **short}), pool) for v in smoke.variants[:6]]
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(LINKS.builtins, "test_raise", "campaign_plants:RaisingLink")
        raised = run_variant(dict(smoke.variants[6], plant="test_raise"), LinkPool())
    failed = [raised, failed_row(smoke.variants[7], STATUS_CRASHED, "KilledWorker: its worker process died"),
              failed_row(smoke.variants[8], STATUS_TIMEOUT, "wall-time limit")]
    st = ResultStore(out, smoke, "parquet", flush_s=1e9)
    for part in (ok[:4], failed, ok[4:]):
        for r in part:
            st.append(r)
        st.flush()  # one part file each
    st.close()
    return out, ok[:4] + failed + ok[4:]


def test_a_mixed_results_folder_reads_as_one_table_with_the_declared_types(mixed_folder, smoke):
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    out, rows = mixed_folder
    parts = sorted((out / "rows").glob("part-*.parquet"))
    assert len(parts) == 3
    declared = read_manifest(out)["types"]
    assert declared == smoke.types and list(declared) == read_manifest(out)["columns"]
    # the failures' part has every metric null, and still the declared types
    only_failed = pq.read_table(parts[1])
    assert only_failed.column("detection_delay_s").null_count == 3
    for t in (pq.read_table(out / "rows"), ds.dataset(out / "rows", format="parquet").to_table(),
              only_failed):
        assert {f.name: str(f.type) for f in t.schema} == {c: ARROW[k] for c, k in declared.items()}
    t = pq.read_table(out / "rows")
    assert t.num_rows == 9
    assert t.column("status").to_pylist() == [r["status"] for r in rows]
    assert declared["detection_delay_s"] == declared["fault_detection_time_s"] == "float64"
    assert declared["isolation_channel"] == "string" and declared["ticks"] == "int64"
    assert declared["seed"] == "int64" and declared["faults[1].value"] == "float64"
    pd = pytest.importorskip("pandas")
    df = pd.read_parquet(out / "rows")
    assert len(df) == 9 and str(df["detection_delay_s"].dtype) == "float64"
    assert df["status"].tolist() == [r["status"] for r in rows]
    # ftc detects: its delay is a number where the run was ok, NaN where it failed
    ftc_ok = df[(df.controller == "ftc") & (df.status == "ok")]
    assert len(ftc_ok) == 3 and ftc_ok["detection_delay_s"].notna().all()
    assert df[df.status != "ok"]["detection_delay_s"].isna().all()
    try:
        import duckdb
    except ImportError:
        duckdb = None
    if duckdb is not None:
        n = duckdb.sql(f"select count(*) from read_parquet('{out / 'rows'}/*.parquet')").fetchone()[0]
        assert n == 9
    # the project's own reader gives back the rows as the runs returned them
    back = read_rows(out)
    strip = set(TIMING_COLUMNS) | {EXTRA}
    assert [{k: v for k, v in r.items() if k not in strip} for r in back] == \
        [{k: v for k, v in r.items() if k not in strip} for r in rows]


@pytest.mark.slow  # importing dask.dataframe takes seconds
def test_dask_reads_the_mixed_results_folder_as_one_table(mixed_folder):
    dd = pytest.importorskip("dask.dataframe")
    out, rows = mixed_folder
    df = dd.read_parquet(str(out / "rows")).compute()
    assert len(df) == 9 and sorted(df["run_id"]) == sorted(r["run_id"] for r in rows)
    # numpy-backed pandas holds an integer column with nulls as float64 (pandas' own rule) ...
    assert str(df["detection_delay_s"].dtype) == "float64"
    ticks = {r["run_id"]: r["ticks"] for r in rows}
    assert all((ticks[i] is None and t != t) or t == ticks[i] for i, t in zip(df["run_id"], df["ticks"]))
    # ... and with Arrow-backed columns every declared type comes through as it is
    typed = dd.read_parquet(str(out / "rows"), dtype_backend="pyarrow")
    assert str(typed.dtypes["ticks"]) == "int64[pyarrow]" and str(typed.dtypes["completed"]) == "bool[pyarrow]"
    assert str(typed.dtypes["detection_delay_s"]) == "double[pyarrow]"
    assert df["isolation_channel"].isna().sum() == sum(r.get("isolation_channel") is None for r in rows)
    assert sorted(df["status"]) == sorted(r["status"] for r in rows)


def test_a_value_that_does_not_fit_its_column_is_kept_aside_not_lost(tmp_path, smoke):
    from wmr_hil.campaign.schema import conform

    row = failed_row(smoke.variants[0], STATUS_CRASHED, "x")
    row.update(detection_delay_s="late", new_metric=3)
    c = conform(row, smoke.types)
    assert c["detection_delay_s"] is None and list(c) == list(smoke.types)
    assert json.loads(c[EXTRA]) == {"detection_delay_s": "late", "new_metric": 3}
    st = ResultStore(tmp_path / "o", smoke, "csv")
    st.append(row)
    st.close()
    back = read_rows(tmp_path / "o")[0]
    assert back["detection_delay_s"] == "late" and back["new_metric"] == 3 and back["seed"] == row["seed"]


@pytest.mark.timeout(60)  # enumerating 10^9 variants would take hours
def test_a_billion_run_grid_is_counted_and_refused_without_expanding_it(tmp_path):
    def axis(field, n, scale):
        return f'"{field}" = [{", ".join(str(j * scale) for j in range(n))}]'

    grid = "\n".join(["[grid]", axis("faults[1].value", 1000, 1e-3), axis("faults[2].value", 1000, 1e-6),
                      axis("gains.kp_v", 500, 0.01)])
    p = write(tmp_path, head(grid=grid))
    code, _, err = run_cli("campaign", str(p), "--dry-run")
    assert code == 2 and "1,000,000,000 runs" in err and "exceed campaign.max_runs = 100,000" in err, err
    assert "1000 grid 'faults[2].value' x 500 grid 'gains.kp_v'" in err and "2 controllers" in err
    # the limit is the campaign's: a 20-run campaign above max_runs = 10
    code, _, err = run_cli("campaign", str(write(tmp_path, head("max_runs = 10", "[grid]\nseed = " +
                                                                str(list(range(10)))), "m.toml")))
    assert code == 2 and "20 runs (1 scenarios x 10 grid 'seed'" in err and "max_runs = 10;" in err


@pytest.mark.parametrize("extra, grid, needles", [
    ("", '[sample]\nn = 3\nseed = 1\n[sample.params]\n"faults[1].value" = { uniform = [2.0, 3.0] }',
     ['sample.params."faults[1].value": uniform = [2.0, 3.0] draws 2.0',
      "faults[1].value: a loss fraction of omega_loss_frac must be in [0, 1), got 2.0"]),
    ("", '[grid]\n"faults[1].value" = [0.1, 1.5]',
     ["with faults[1].value = 1.5", "must be in [0, 1), got 1.5"]),
    ("", '[grid]\n"faults[0].amplitude" = [0.5, -1.2]', ["|offset| + |amplitude| < 1"]),
    ('repeats = "3"', "", ["campaign.repeats: must be a valid integer, got '3'"]),
    ("repeats = 3.0", "", ["campaign.repeats: must be a valid integer, got 3.0"]),
    ("", '[sample]\nn = "5"\nseed = 1\n[sample.params]\nseed = { integers = [1, 9] }',
     ["sample.n: must be a valid integer, got '5'"]),
    ("", '[grid]\n"faults[1].value" = [0.1, "0.3"]',
     ["with faults[1].value = '0.3'", "faults[1].value: must be a valid number, got '0.3'"]),
    ("", "[grid]\nseed = [1, 2.0]", ["with seed = 2.0: seed: must be a valid integer, got 2.0"]),
    ("", '[grid]\n"gains.k_fo" = [100, "200"]', ["controller 'ftc' with gains.k_fo: must be a valid number"]),
    ('plants = ["fmu"]', '[plant_options.fmu]\nplant_config = "no_such_mapping.toml"',
     ["plant_options.fmu.plant_config: file not found: 'no_such_mapping.toml'"]),
    ('plants = ["fmu"]', '[plant_options.fmu]\nplant_confg = "wmr_plant_fmi3"',
     ["plant_options.fmu.plant_confg: link 'fmu' takes no option 'plant_confg'"]),
])
def test_values_are_checked_against_the_scenario_schema_strictly(tmp_path, extra, grid, needles):
    code, _, err = run_cli("campaign", str(write(tmp_path, head(extra, grid))), "--dry-run")
    assert code == 2, err
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err


def test_a_range_inside_the_bounds_and_a_packaged_mapping_pass(tmp_path):
    # uniform draws lie in [lo, hi): a loss fraction drawn from [0.5, 1.0) is valid
    p = write(tmp_path, head('plants = ["reference", "fmu"]', '[sample]\nn = 3\nseed = 1\n[sample.params]\n'
                             '"faults[1].value" = { uniform = [0.5, 1.0] }\n'
                             '[plant_options.fmu]\nplant_config = "wmr_plant_fmi3"'))
    c = load_campaign(p)
    assert len(c.variants) == 12 and all(0.5 <= v["overrides"]["faults[1].value"] < 1.0 for v in c.variants)
    assert c.count == 12 and all(v["timeout_s"] == 10.0 * 2.0 + 60.0 for v in c.variants)


def test_a_scenario_file_with_a_loss_fraction_out_of_range_is_refused(tmp_path):
    text = BASE.read_text().replace("value = 0.3", "value = 2.23")
    assert text != BASE.read_text()
    p = tmp_path / "bad_loss.toml"
    p.write_text(text)
    code, _, err = run_cli("validate", str(p))
    assert code == 2 and "faults[1].value: a loss fraction of omega_loss_frac must be in [0, 1), got 2.23" in err


def test_a_run_over_its_wall_time_limit_stops_itself_and_is_a_timeout_row(smoke, monkeypatch):
    monkeypatch.setitem(LINKS.builtins, "test_slow", "campaign_plants:SlowLink")
    limit = 0.3
    v = dict(smoke.variants[0], plant="test_slow", timeout_s=limit)
    r = run_variant(v, LinkPool())
    ticks_max = round(3.0 * 1000)
    assert r["status"] == STATUS_TIMEOUT and "wall-time limit" in r["error"], r
    assert r["completed"] is False and 0 < r["ticks"] < ticks_max
    assert r["ticks"] <= math.ceil(limit / campaign_plants.SLOW_S) + 1  # each exchange sleeps SLOW_S
    assert r["stop_reason"].startswith("wall-time limit: the run took more than 0.3 s")
    assert r["wall_s"] >= limit
    # within its limit the same plant completes: ok
    quick = {"duration_s": 0.1, "evaluation.start_s": 0.02,
             **{f"faults[{i}].start_s": 0.05 for i in range(3)}}
    short = dict(v, overrides={**v["overrides"], **quick}, timeout_s=30.0)
    assert run_variant(short, LinkPool())["status"] == "ok"


def test_dry_run_prints_the_count_and_limit_and_only_choose_runs(tmp_path, smoke):
    code, out, err = run_cli("campaign", "smoke", "--dry-run", "--limit", "3")
    assert code == 0, err
    assert "20 run(s) (1 scenarios x 2 grid" in out and "x 2 controllers = 20" in out
    assert "this session: 3 of them" in out
    listed = [line.split()[0] for line in out.splitlines() if line.startswith("  ")]
    assert listed == [v["run_id"] for v in smoke.variants[:3]]
    rid = smoke.variants[5]["run_id"]
    code, out, _ = run_cli("campaign", "smoke", "--dry-run", "--only", rid)
    assert code == 0 and [line.split()[0] for line in out.splitlines() if line.startswith("  ")] == [rid]
    code, _, err = run_cli("campaign", "smoke", "--dry-run", "--only", "0123456789abcdef")
    assert code == 2 and "--only: no run of campaign 'smoke' has the id '0123456789abcdef'" in err
    assert run_cli("campaign", "smoke", "--dry-run", "--limit", "0")[0] == 2
    with pytest.raises(ConfigError):
        load_campaign(write(tmp_path, head("idle_timeout_s = 0")))
