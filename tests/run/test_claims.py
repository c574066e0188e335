"""The paper's claims, by ``wmr-hil compare`` on the two scenarios (reference plant)."""

import json

import numpy as np
import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.run.recording import load_recording


@pytest.fixture(scope="module")
def compare_docs(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    docs = {}
    for case in ("case1", "case2"):
        out = d / f"{case}.json"
        code, stdout, err = run_cli("compare", str(SCENARIOS / f"{case}.toml"), "--plant", "reference",
                                     "--json", str(out))
        assert code == 0, err
        assert "ftc" in stdout and "rmse pos" in stdout
        docs[case] = json.loads(out.read_text())
    return docs


def test_json_shape(compare_docs):
    for case, doc in compare_docs.items():
        assert doc["scenario"] == case
        assert set(doc["controllers"]) == {"pid", "ipid", "ftc", "oracle"}
        for m in doc["controllers"].values():
            for key in ("rmse_x_m", "rmse_y_m", "rmse_theta_rad", "rmse_position_m",
                        "max_position_error_m", "rmse_position_after_fault_m"):
                assert key in m
        for key in ("fault_onset_s", "fault_detection_time_s", "rmse_dv_estimate_mps",
                    "rmse_domega_estimate_radps"):
            assert key in doc["observer"]
    assert compare_docs["case1"]["controllers"]["ftc"]["rmse_position_after_fault_m"] is None
    assert compare_docs["case1"]["observer"]["fault_onset_s"] is None


def test_case2_ftc_halves_the_error_after_the_fault(compare_docs):
    c = compare_docs["case2"]["controllers"]
    ftc = c["ftc"]["rmse_position_after_fault_m"]
    assert ftc <= 0.5 * c["pid"]["rmse_position_after_fault_m"]
    assert ftc <= 0.5 * c["ipid"]["rmse_position_after_fault_m"]


def test_case2_detection_within_20ms(compare_docs):
    obs = compare_docs["case2"]["observer"]
    assert obs["fault_onset_s"] == 8.0
    assert 8.0 <= obs["fault_detection_time_s"] <= 8.020


def test_case1_ftc_at_least_as_good(compare_docs):
    """In case 1 (no fault) ftc is the ipid plus an observer that sees nothing: allow 1 %."""
    c = compare_docs["case1"]["controllers"]
    ftc = c["ftc"]["rmse_position_m"]
    assert ftc <= c["pid"]["rmse_position_m"] * 1.01
    assert ftc <= c["ipid"]["rmse_position_m"] * 1.01


def test_lyapunov_does_not_grow_after_the_transient(case2_runs):
    """L_V of eq. (25) for ftc in case 2: after the start-up transient (2 s) and after the
    fault's own transient (onset + 0.1 s), it never rises above where it stood then."""
    rec = case2_runs["ftc"].extra["record_dir"]
    _, c = load_recording(rec / "case2_ftc_reference.csv")
    t, L = c["t_s"], c["lyapunov"]
    for a, b in ((2.0, 8.0), (8.1, 40.0)):
        i0 = np.searchsorted(t, a)
        span = L[i0:np.searchsorted(t, b)]
        assert span.max() <= 1.05 * L[i0], (a, b, span.max(), L[i0])
    # the transient itself was much larger: the test is not vacuous
    assert L[:500].max() > 100 * L[np.searchsorted(t, 2.0)]


@pytest.mark.fmu
def test_paper_gains_are_available_as_a_named_alternative(tmp_path):
    code, out, err = run_cli("run", str(SCENARIOS / "case1.toml"), "--controller", "ftc_paper",
                             "--json", str(tmp_path / "p.json"))
    assert code == 0, err
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["controllers"]["ftc_paper"]["rmse_position_m"] > 0
