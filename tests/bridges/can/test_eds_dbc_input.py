"""Drive description files are input (issue 20): a malformed EDS or DBC is exit 2 from
``validate``, ``run`` and ``drives check`` naming the file and the object or what the reader
said, never a traceback; an EDS lacking an object the cia402 profile uses, or with another
type or access, names the object. The EDS and DBC readers fuzzed with hypothesis
(bounded): they return a problem or a result, they never raise."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS, run_cli
from drives_helpers import CAN_CONFIG_DIR, link_config
from wmr_hil.bridges.can.cia402.eds import eds_problems, read_eds
from wmr_hil.bridges.can.logdecode import dbc_problem

pytestmark = pytest.mark.can

EDS = CAN_CONFIG_DIR / "drives" / "cia402_generic.eds"
TEXT = EDS.read_text(encoding="utf-8")


def _without_section(text: str, sec: str) -> str:
    return re.sub(rf"^\[{sec}\]\n(?:[^\[].*\n|\n)*", "", text, flags=re.M)


def _set_in_section(text: str, sec: str, key: str, value: str) -> str:
    head, _, rest = text.partition(f"[{sec}]\n")
    body, sep, tail = rest.partition("\n[")
    body = re.sub(rf"^{key}=.*$", f"{key}={value}", body, flags=re.M)
    return head + f"[{sec}]\n" + body + sep + tail


#: (case, bytes of the file, what the message names besides the file)
EDS_CASES = [
    ("empty", b"", "is empty"),
    ("binary", bytes(range(256)) * 8, "is binary"),
    ("truncated", TEXT[: len(TEXT) // 3].rsplit("\n", 3)[0].encode() + b"\nParameterNa", "not a readable EDS"),
    ("no_section_header", b"garbage before any section\n" + TEXT.encode(), "MissingSectionHeaderError"),
    ("not_utf8", TEXT.encode().replace(b"Statusword", b"Status\xe9\xffword"), "is not UTF-8 text"),
    ("lacks_6071", _without_section(TEXT, "6071").encode(), "lacks object 0x6071 (target torque)"),
    ("wrong_type", _set_in_section(TEXT, "6071", "DataType", "0x0007").encode(),
     "object 0x6071 (target torque) has data type UNSIGNED32, the profile needs INTEGER16"),
    ("read_only_controlword", _set_in_section(TEXT, "6040", "AccessType", "ro").encode(),
     "object 0x6040 (controlword) has access 'ro', the profile needs it writable"),
]


@pytest.mark.parametrize("case, data, names", EDS_CASES, ids=[c[0] for c in EDS_CASES])
def test_a_malformed_eds_is_a_problem_naming_the_file_and_the_object(tmp_path, case, data, names):
    eds = tmp_path / f"{case}.eds"
    eds.write_bytes(data)
    probs = eds_problems(eds)
    assert probs and all(str(eds) in p for p in probs) and any(names in p for p in probs), probs


@pytest.mark.slow
@pytest.mark.parametrize("case, data, names", EDS_CASES, ids=[c[0] for c in EDS_CASES])
def test_a_malformed_eds_is_exit_2_from_validate_drives_check_and_run(tmp_path, case, data, names):
    eds = tmp_path / f"{case}.eds"
    eds.write_bytes(data)
    cfg = link_config(tmp_path, "cia402", cia402={"eds": str(eds)})
    for cmd in (("validate", str(cfg)), ("drives", "check", "--link-config", str(cfg)),
                ("run", str(SCENARIOS / "case1.toml"), "--plant", "can", "--link-config", str(cfg),
                 "--duration", "0.01")):
        code, out, err = run_cli(*cmd)
        assert code == 2, (cmd, code, err)
        assert "Traceback" not in err and str(eds) in err and names in err, (cmd, err)


@pytest.mark.parametrize("profile", ["cia402", "odrive", "wmr"])
@pytest.mark.parametrize("case, data", [
    ("garbage", b"this is not a DBC\nBO_ x y z\n"),
    pytest.param("binary", bytes(range(256)) * 4, marks=pytest.mark.slow),
    pytest.param("empty", b"", marks=pytest.mark.slow)])
def test_a_garbage_bus_dbc_is_exit_2_on_every_profile(tmp_path, profile, case, data):
    dbc = tmp_path / f"{case}.dbc"
    dbc.write_bytes(data)
    if profile == "wmr":
        cfg = tmp_path / "wmr.toml"
        cfg.write_text((CAN_CONFIG_DIR / "can.toml").read_text() + "")
        text = cfg.read_text()
        cfg.write_text(re.sub(r"^\[bus\]\n", f"[bus]\ndbc = \"{dbc}\"\n", text, count=1, flags=re.M)
                       if "dbc =" not in text else re.sub(r"^dbc = .*$", f"dbc = \"{dbc}\"", text, flags=re.M))
    else:
        cfg = link_config(tmp_path, profile, bus={"dbc": str(dbc)})
    code, out, err = run_cli("validate", str(cfg))
    assert code == 2 and "bus.dbc: " in err and str(dbc) in err and "Traceback" not in err, err


# -- the readers fuzzed (bounded: 60 examples each, slow tier) ----------------------------------

_LINES = st.lists(st.one_of(
    st.sampled_from(TEXT.splitlines()[:200]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=40),
    st.sampled_from(["[6071]", "[1000]", "DataType=0x0003", "AccessType=rw", "ObjectType=0x9",
                     "SubNumber=3", "DefaultValue=$NODEID+0x180", "DefaultValue=0xZZ", "[1A00sub1]"])),
    max_size=60)


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=_LINES, cut=st.integers(0, 400))
def test_the_eds_reader_never_raises(tmp_path, lines, cut):
    eds = tmp_path / "f.eds"
    eds.write_text("\n".join(lines)[cut:] + "\n", encoding="utf-8")
    od, why = read_eds(eds)
    assert (od is None) != (why is None)
    probs = eds_problems(eds)
    assert all(p.startswith(f"cia402.eds: {eds}") for p in probs)


_DBC_TEXT = (CAN_CONFIG_DIR / "cia402_cst.dbc").read_text()


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=64), at=st.integers(0, len(_DBC_TEXT)), drop=st.integers(0, 200))
def test_the_dbc_reader_never_raises(tmp_path, data, at, drop):
    dbc = tmp_path / "f.dbc"
    text = _DBC_TEXT.encode()
    dbc.write_bytes(text[:at] + data + text[at + drop:])
    why = dbc_problem(dbc)
    assert why is None or isinstance(why, str)


def test_the_shipped_eds_and_dbcs_read_clean():
    assert eds_problems(EDS, position=True, sync_counter=True) == []
    assert [dbc_problem(p) for p in sorted(Path(CAN_CONFIG_DIR).glob("*.dbc"))] == [None] * 5
