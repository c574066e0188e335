"""The estimated pose (and its variances) in the recordings, CSV and MCAP, read back; the
columns existing readers know keep their places (the new ones are appended)."""

import math

import numpy as np
import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.run.recording import COLUMNS, load_recording

NEW = ("x_hat_m", "y_hat_m", "theta_hat_rad", "var_x_hat_m2", "var_y_hat_m2",
       "var_theta_hat_rad2")
#: the recording's columns before the estimate was added, in their order
BEFORE = (
    "t_s", "ref_x_m", "ref_y_m", "ref_theta_rad", "ref_v_mps", "ref_omega_radps",
    "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "wheel_left_radps", "wheel_right_radps",
    "v_cmd_mps", "omega_cmd_radps", "v_ref_mps", "omega_ref_radps",
    "tau_left_nm", "tau_right_nm", "tau_left_applied_nm", "tau_right_applied_nm",
    "dv_hat_mps", "domega_hat_radps", "dv_true_mps", "domega_true_radps",
    "F_hat_v_mps2", "F_hat_omega_radps2", "lyapunov",
    "x_true_m", "y_true_m", "theta_true_rad", "v_true_mps", "omega_true_radps",
    "delta_mass_kg", "delta_inertia_kgm2", "v_loss_frac", "omega_loss_frac",
)


def test_the_new_columns_are_appended():
    assert COLUMNS == BEFORE + NEW


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_lidar_recording_holds_the_estimate_in_csv_and_mcap(tmp_path):
    code, out, err = run_cli("run", str(SCENARIOS / "case2_lidar.toml"), "--plant", "reference",
                             "--controller", "ftc_obs", "--duration", "10",
                             "--record", str(tmp_path), "--format", "both")
    assert code == 0, err
    meta, c = load_recording(tmp_path / "case2_lidar_ftc_obs_reference.csv")
    assert meta["columns"] == list(COLUMNS)
    n = len(c["t_s"])
    assert n == 10001
    body = slice(1000, n - 1)  # after the first second, before the safe stop
    # the estimate, not the held 20 Hz samples: closer to the truth than what was received
    e_hat = np.hypot(c["x_hat_m"][body] - c["x_true_m"][body],
                     c["y_hat_m"][body] - c["y_true_m"][body])
    e_meas = np.hypot(c["x_m"][body] - c["x_true_m"][body], c["y_m"][body] - c["y_true_m"][body])
    assert np.sqrt(np.mean(e_hat ** 2)) < 0.5 * np.sqrt(np.mean(e_meas ** 2))
    assert np.count_nonzero(np.diff(c["x_hat_m"][body])) > 0.9 * (n - 1001)  # every tick
    # variances: positive, below the lidar's own (1 cm, 1 deg) before the fault (after it
    # is declared the filter turns agile and trusts its prediction less), growing between
    # poses and falling at each
    calm = slice(1000, 8000)
    for v, sigma in (("var_x_hat_m2", 0.01), ("var_y_hat_m2", 0.01),
                     ("var_theta_hat_rad2", math.radians(1.0))):
        assert np.all(c[v][body] > 0) and np.all(c[v][calm] < sigma ** 2), v
        d = np.diff(c[v][body])
        assert np.count_nonzero(d > 0) > 0 and np.count_nonzero(d < 0) > 0, v
    # the estimate's error against its own variance: about one per coordinate (a loose
    # check that each variance column goes with its coordinate)
    nx = (c["x_hat_m"][body] - c["x_true_m"][body]) ** 2 / c["var_x_hat_m2"][body]
    nth = _wrap(c["theta_hat_rad"][body] - c["theta_true_rad"][body]) ** 2 \
        / c["var_theta_hat_rad2"][body]
    assert 0.05 < np.mean(nx) < 20 and 0.05 < np.mean(nth) < 20
    # the MCAP's /estimates channel carries the same values, bit for bit
    pytest.importorskip("mcap")
    from wmr_hil.run.mcap_record import CHANNELS, read_mcap_rows
    assert set(NEW) <= set(CHANNELS["/estimates"])
    rows = read_mcap_rows(tmp_path / "case2_lidar_ftc_obs_reference.mcap")
    assert len(rows) == n
    for k in NEW:
        assert all(rows[i][k] == c[k][i] for i in range(n)), k


def test_without_an_estimator_the_columns_are_the_pose_the_controller_used(tmp_path):
    """Ideal sensing, the paper's ftc: the measured pose, variance 0; with pose dropouts
    the controller dead-reckons over a held sample and the columns follow it."""
    code, out, err = run_cli("run", "case2", "--plant", "reference", "--duration", "2",
                             "--record", str(tmp_path))
    assert code == 0, err
    _, c = load_recording(tmp_path / "case2_ftc_reference.csv")
    for a, b in (("x_hat_m", "x_m"), ("y_hat_m", "y_m"), ("theta_hat_rad", "theta_rad")):
        # (the safe stop's last row has the last measurement, the controller's last tick)
        assert np.array_equal(c[a][:-1], c[b][:-1]), a
    for v in NEW[3:]:
        assert not np.any(c[v])
    sc = load_scenario(SCENARIOS / "pose_dropouts.toml")
    code, out, err = run_cli("run", str(SCENARIOS / "pose_dropouts.toml"), "--plant",
                             "reference", "--duration", "10", "--record", str(tmp_path))
    assert code == 0, err
    _, c = load_recording(tmp_path / f"{sc.name}_ftc_reference.csv")
    held = (np.diff(c["x_m"]) == 0) & (np.diff(c["x_true_m"]) != 0)
    assert held.sum() > 100  # held samples happened
    idx = np.nonzero(held)[0] + 1
    assert np.all(c["x_hat_m"][idx] != c["x_m"][idx])  # dead-reckoned, not the held value
    assert np.max(np.abs(c["x_hat_m"][idx] - c["x_true_m"][idx])) < 1e-3


def test_pose_variances_are_the_propagated_covariance_diagonal(monkeypatch):
    """On every tick of a closed-loop lidar run (poses, gyro samples and the ticks between
    them): pose_variances() is the diagonal of the full propagated covariance."""
    from wmr_hil.sensing.estimator import PoseEstimator
    from wmr_hil.run.runner import run_scenario
    sc = load_scenario(SCENARIOS / "case2_lidar.toml")
    orig = PoseEstimator.step
    checked = []

    def step(self, *a, **kw):
        out = orig(self, *a, **kw)
        P = self.covariance()
        v = self.pose_variances()
        for i in range(3):
            assert v[i] == pytest.approx(P[i][i], rel=1e-12, abs=1e-30)
        checked.append(self._T)
        return out
    monkeypatch.setattr(PoseEstimator, "step", step)
    run_scenario(sc, "ftc_obs", "reference", duration_s=0.5)
    assert len(checked) >= 500 and sum(t > 0 for t in checked) > 100  # between fusions too
