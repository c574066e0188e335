"""The figure set: every --plot set has the position-error panel from the evaluation start,
on a log scale, where the after-fault differences between controllers show."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_cli
from wmr_hil.cli.plot import _eval_start, _onset, plot_recordings, position_error_panel
from wmr_hil.run.recording import load_recording


def _runs(case2_runs):
    rec = case2_runs["ftc"].extra["record_dir"]
    out = []
    for n in ("pid", "ipid", "ftc"):
        meta, cols = load_recording(rec / f"case2_{n}_reference.csv")
        out.append((n, meta, cols))
    return out


def test_position_error_panel_starts_at_the_evaluation_and_is_log_scaled(case2_runs):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = _runs(case2_runs)
    start, onset = _eval_start(runs[0][1]), _onset(runs[0][1])
    assert (start, onset) == (5.0, 8.0)
    fig, ax = plt.subplots()
    position_error_panel(ax, runs, start, onset)
    assert ax.get_yscale() == "log" and ax.get_xlim()[0] == 5.0
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert {"pid", "ipid", "ftc", "fault onset 8 s"} <= set(lines)
    t = lines["pid"].get_xdata()
    assert t[0] >= 5.0 and t[0] < 5.0 + 2e-3  # not the 5 m initial transient
    after = t > 9.0
    pid, ftc = (np.median(lines[n].get_ydata()[after]) for n in ("pid", "ftc"))
    assert pid > 10 * ftc > 0  # the after-fault difference, plain to see on a log axis
    plt.close(fig)


@pytest.mark.slow  # two whole figure sets of 40 s runs; the default tier plots in test_recording
def test_every_figure_set_has_it(case2_runs, tmp_path):
    rec = case2_runs["ftc"].extra["record_dir"]
    paths = [rec / f"case2_{n}_reference.csv" for n in ("pid", "ftc")]
    written = plot_recordings(paths, tmp_path / "a")
    assert (tmp_path / "a" / "case2_errors.png") in written
    code, out, err = run_cli("plot", *map(str, paths), "--out", str(tmp_path / "b"))
    assert code == 0 and "case2_errors.png" in out, err
