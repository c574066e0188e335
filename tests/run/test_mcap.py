"""MCAP recordings: read back with the mcap reader, the same rows as the CSV of the same run."""

from __future__ import annotations

import json
import math
import shutil

import pytest

from conftest import run_cli
from wmr_hil.run.recording import COLUMNS, load_recording

mcap = pytest.importorskip("mcap")
from mcap.reader import make_reader  # noqa: E402

from wmr_hil.run.mcap_record import CHANNELS, TIMING, McapSink, read_mcap_rows  # noqa: E402


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_mcap_holds_the_same_rows_as_the_csv_of_the_same_run(tmp_path):
    code, out, err = run_cli("run", "case2", "--plant", "reference", "--duration", "9",
                             "--record", str(tmp_path), "--format", "both")
    assert code == 0, err
    meta, cols = load_recording(tmp_path / "case2_ftc_reference.csv")
    rows = read_mcap_rows(tmp_path / "case2_ftc_reference.mcap")
    n = len(cols["t_s"])
    assert n == len(rows) == 9001  # every tick, and the safe stop's zero-torque row last
    assert rows[-1]["tau_left_nm"] == rows[-1]["tau_right_nm"] == 0.0
    for c in COLUMNS:  # every column, bit for bit (repr in the CSV, repr in the JSON)
        assert all(_same(cols[c][i], rows[i][c]) for i in range(n)), c
    # the fault went in at 8 s, and both formats say so
    assert rows[8500]["omega_loss_frac"] == 0.3 and rows[8500]["dv_hat_mps"] != 0.0
    assert meta["files"] == ["case2_ftc_reference.csv", "case2_ftc_reference.mcap"]


def test_channels_have_json_schemas_and_the_run_is_described(tmp_path):
    code, _, err = run_cli("run", "case1", "--plant", "reference", "--duration", "0.2",
                           "--record", str(tmp_path), "--format", "mcap")
    assert code == 0, err
    assert not (tmp_path / "case1_ftc_reference.csv").exists()
    with open(tmp_path / "case1_ftc_reference.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        assert set(topics) == set(CHANNELS) | {TIMING}
        for ch in topics.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json" and schema.encoding == "jsonschema"
            props = json.loads(schema.data)["properties"]
            assert "t_s" in props and all(p == {"type": "number"} for p in props.values())
        counts = summary.statistics.channel_message_counts
        assert set(counts.values()) == {201}  # 200 ticks + the safe stop, on every channel
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    run = json.loads(meta["wmr-hil"]["meta"])
    assert run["scenario"]["name"] == "case1" and run["realisation"]["delta_mass_kg"]["how"] == "native"
    result = json.loads(meta["result"]["result"])
    assert result["completed"] is True and result["ticks"] == 200
    # every message's fields are its schema's
    with open(tmp_path / "case1_ftc_reference.mcap", "rb") as f:
        reader = make_reader(f)
        schemas = {s.id: json.loads(s.data) for s in reader.get_summary().schemas.values()}
        for schema, channel, message in reader.iter_messages():
            assert set(json.loads(message.data)) == set(schemas[schema.id]["required"])


def test_non_finite_values_are_null_and_a_killed_runs_file_keeps_its_chunks(tmp_path):
    sink = McapSink(tmp_path / "x.mcap", COLUMNS, {"scenario": "demo"})
    row = [0.0] * len(COLUMNS)
    for k in range(25):
        row[0] = k * 1e-3
        row[COLUMNS.index("x_m")] = math.nan if k == 3 else float(k)
        sink.write(tuple(row))
        if k % 10 == 9:
            sink.flush()  # as the Recorder does with its CSV rows
    shutil.copy(tmp_path / "x.mcap", tmp_path / "killed.mcap")  # as a SIGKILL leaves it
    sink.close({"completed": True})
    rows = read_mcap_rows(tmp_path / "x.mcap")
    assert len(rows) == 25 and math.isnan(rows[3]["x_m"]) and rows[4]["x_m"] == 4.0
    assert len(read_mcap_rows(tmp_path / "killed.mcap")) == 20  # the flushed chunks


@pytest.mark.parametrize("args, frag", [
    (("--format", "mcap"), "there is no --record DIR"),
    (("--format", "csv"), "there is no --record DIR"),
])
def test_format_without_record_is_bad_input(args, frag):
    code, _, err = run_cli("run", "case1", "--plant", "reference", "--duration", "0.1", *args)
    assert code == 2 and frag in err


def test_format_mcap_with_plot_is_bad_input(tmp_path):
    code, _, err = run_cli("compare", "case1", "--plant", "reference", "--plot", str(tmp_path),
                           "--format", "mcap")
    assert code == 2 and "use --format both" in err
