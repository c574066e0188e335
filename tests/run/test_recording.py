"""Recording as the run goes; a stopped run keeps what it had; the figure set."""

import json

import pytest

from conftest import run_cli, SCENARIOS
from wmr_hil.control.controllers import Controller
from wmr_hil.exceptions import PlantError, RunStopped
from wmr_hil.run.loop import run_lockstep
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.run.recording import COLUMNS, Recorder, load_recording
from wmr_hil.run.runner import build_metrics


class SpyLink(ReferencePlantLink):
    """The reference plant, remembering every command it was given."""

    def __init__(self, *a, nan_at=None, **k):
        super().__init__(*a, **k)
        self.commands = []
        self.shutdowns = 0
        self.nan_at = nan_at

    def exchange(self, tl, tr, dt):
        self.commands.append((tl, tr))
        m = super().exchange(tl, tr, dt)
        if self.nan_at is not None and m.t_s >= self.nan_at:
            m = m._replace(x_m=float("nan"))
        return m

    def command_zero(self):
        self.commands.append((0.0, 0.0))

    def _shutdown(self):
        self.shutdowns += 1


def _setup(case, tmp_path, **kw):
    link = SpyLink(case.robot, case.initial, **kw)
    ctrl = Controller(case.controller("ftc"), case.trajectory, case.dt_s)
    rec = Recorder(tmp_path, "r", {"scenario": case.name}, flush_every=50)
    return link, ctrl, rec


def test_stopped_run_keeps_its_recording_and_zeroes_torque(case2, tmp_path):
    link, ctrl, rec = _setup(case2, tmp_path)

    def stop(k, t):
        if k == 1234:
            raise RunStopped("test stop")

    with pytest.raises(RunStopped) as ei:
        run_lockstep(link, ctrl, case2.faults, case2.dt_s, 5.0, build_metrics(case2), rec, on_tick=stop)
    res = ei.value.result
    assert not res.completed and res.ticks == 1234 and res.stop_reason == "test stop"
    assert link.commands[-1] == (0.0, 0.0) and link.shutdowns == 1
    meta, cols = load_recording(tmp_path / "r.csv")
    assert len(cols["t_s"]) == 1235  # 1234 ticks, then the safe stop
    assert cols["t_s"][-2] == pytest.approx(1233 * case2.dt_s)
    assert cols["t_s"][-1] == pytest.approx(1234 * case2.dt_s)  # the last measurement's time
    for c in ("tau_left_nm", "tau_right_nm", "tau_left_applied_nm", "tau_right_applied_nm"):
        assert cols[c][-1] == 0.0 and cols[c][-2] != 0.0
    assert meta["result"]["stop_reason"] == "test stop" and meta["rows"] == 1235
    assert meta["status"] == "stopped" and "test stop" in meta["last_row"]
    assert list(cols) == list(COLUMNS)


def test_recording_is_on_disk_while_the_run_goes(case2, tmp_path):
    link, ctrl, rec = _setup(case2, tmp_path)
    seen = {}

    def peek(k, t):
        if k == 500:
            seen["lines"] = (tmp_path / "r.csv").read_text().count("\n")

    run_lockstep(link, ctrl, case2.faults, case2.dt_s, 1.0, build_metrics(case2), rec, on_tick=peek)
    assert seen["lines"] >= 451  # header + all flushed rows before tick 500
    assert json.loads((tmp_path / "r.meta.json").read_text())["scenario"] == "case2"


def test_non_finite_measurement_stops_cleanly(case2, tmp_path):
    link, ctrl, rec = _setup(case2, tmp_path, nan_at=0.5)
    with pytest.raises(PlantError, match="non-finite") as ei:
        run_lockstep(link, ctrl, case2.faults, case2.dt_s, 2.0, build_metrics(case2), rec)
    assert ei.value.t_s == pytest.approx(0.5)
    assert link.commands[-1] == (0.0, 0.0)
    _, cols = load_recording(tmp_path / "r.csv")
    assert len(cols["t_s"]) == 501  # 500 ticks, then the safe stop with zero torque
    assert cols["tau_left_nm"][-1] == cols["tau_right_nm"][-1] == 0.0
    assert "non-finite" in json.loads((tmp_path / "r.meta.json").read_text())["result"]["stop_reason"]


def test_run_record_and_plot_cli(tmp_path):
    code, out, err = run_cli("run", str(SCENARIOS / "case2.toml"), "--duration", "10",
                             "--plant", "reference", "--record", str(tmp_path))
    assert code == 0, err
    csv = tmp_path / "case2_ftc_reference.csv"
    meta, cols = load_recording(csv)
    assert len(cols["t_s"]) == 10001  # 10000 ticks, then the end: zero torque at t = 10 s
    assert cols["t_s"][-1] == pytest.approx(10.0) and cols["tau_left_nm"][-1] == 0.0
    assert meta["status"] == "completed"
    assert meta["controller"]["name"] == "ftc" and meta["scenario"]["name"] == "case2"
    assert max(abs(cols["dv_true_mps"])) > 0.1  # the injected fault is recorded beside its estimate
    code, out, err = run_cli("plot", str(csv), "--out", str(tmp_path / "fig"))
    assert code == 0, err
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == ["case2_commands.png", "case2_errors.png", "case2_fault_estimates.png",
                    "case2_torques.png", "case2_trajectory.png"]
    for p in (tmp_path / "fig").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10000
