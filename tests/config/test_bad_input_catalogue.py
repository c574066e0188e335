"""The bad-input catalogue: every case exits 2, with no traceback, naming the flag, field
or file. Categories (issue 13): numbers on the command line, config values, files,
output paths, flags that do nothing, bus settings. In-process (conftest.run_cli), a few
as real processes at the end to prove no traceback reaches stderr."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import CONFIGS, run_cli
import wmr_hil.config.inputs as inputs

CASES: list[tuple[str, list[str], list[str]]] = []  # (id, argv with {T} = the tree, fragments)
EDITS: dict[str, tuple[str, str, str, str]] = {}     # id -> (source file, old, new, written as)
PREP: dict[str, str] = {}                           # id -> name of a file maker below


def case(cid: str, argv: list[str], *frags: str) -> None:
    assert cid not in {c[0] for c in CASES}, cid
    CASES.append((cid, argv, list(frags)))


RUN = ["run", "{T}/scenarios/case1.toml", "--plant", "reference"]

# -- 1. numbers on the command line (checked as they are parsed) ---------------------------
NUMBERS = {
    "--duration": (["nan", "inf", "-inf", "-1", "0", "1e300", "abc", "", "1e999"], []),
    "--rt-priority": (["0", "100", "-1", "1.5", "nan", "abc", "1000000000000"], ["--realtime"]),
    "--cpu": (["-1", "1.5", "nan", "abc", "70000"], ["--realtime"]),
    "--spin-margin-us": (["nan", "inf", "-1", "1e9", "abc"], ["--realtime"]),
    "--watchdog-ms": (["nan", "inf", "0", "-5", "1e12", "abc"], ["--realtime"]),
    "--telemetry-every": (["0", "-1", "1.5", "nan", "1000000000"], ["--telemetry"]),
}
for flag, (values, extra) in NUMBERS.items():
    for v in values:
        case(f"num{flag}={v or 'empty'}", RUN + extra + [flag, v], flag)
case("num--duration-below-one-period", RUN + ["--duration", "0.0005"], "--duration", "control period")
case("num--duration-not-whole-periods", RUN + ["--duration", "0.0015"], "--duration", "whole number")
case("num--watchdog-below-one-period", RUN + ["--realtime", "--duration", "0.01", "--watchdog-ms", "0.5"],
     "--watchdog-ms", "control period")
case("num--cpu-not-allowed", RUN + ["--realtime", "--duration", "0.01", "--cpu", "4000"], "--cpu", "4000")
for flag, vals in {"--bitrate": ["abc", "5", "1000000000", "nan"],
                   "--drive-node-id": ["0", "128", "x"], "--localisation-node-id": ["-1"],
                   "--heartbeat-hz": ["nan", "0", "-1"], "--counts-per-rev": ["0", "40000"],
                   "--max-wall-step-s": ["inf", "0"], "--rk4-step-s": ["0", "nan", "5"],
                   "--duration": ["-1", "nan"]}.items():
    for v in vals:
        case(f"bridge-can{flag}={v}", ["bridge", "can", flag, v], flag)
for flag, vals in {"--rk4-step": ["0", "nan", "-1", "inf"], "--parent-pid": ["0", "-1", "x"]}.items():
    for v in vals:
        case(f"bridge-zenoh{flag}={v}", ["bridge", "zenoh", flag, v], flag)
for node in ("can", "zenoh"):
    for cid, flag, v, frag in (("json", "--robot-json", "not json", "JSON"),
                               ("bool", "--robot-json", '{"mass_kg": true}', "mass_kg"),
                               ("list", "--robot-json", "[1, 2]", "JSON object"),
                               ("str", "--initial-json", '{"x_m": "0"}', "x_m"),
                               ("neg", "--robot-json", '{"wheel_radius_m": -0.1}', "wheel_radius_m")):
        case(f"bridge-{node}-{cid}", ["bridge", node, flag, v], flag, frag)

# -- 2. config values: booleans, strings, NaN, inf, negative and zero where numbers are wanted
BAD_POS = ["true", '"15"', "nan", "inf", "-1.0", "0.0"]


def edit(cid: str, src: str, old: str, new: str, written: str, argv: list[str], *frags: str) -> None:
    EDITS[cid] = (src, old, new, written)
    case(cid, [a.replace("{F}", "{T}/" + written) for a in argv], *frags)


for field, orig in (("mass_kg", "15.0"), ("inertia_kgm2", "2.5"), ("wheel_radius_m", "0.1"),
                    ("half_track_m", "0.5"), ("tau_max_nm", "20.0")):
    for i, bad in enumerate(BAD_POS):
        edit(f"robot.{field}={bad}", "robot.toml", f"{field} = {orig}", f"{field} = {bad}",
             f"bad/robot_{field}_{i}.toml", RUN + ["--robot", "{F}"], field)
for field, orig, bads in (("k1", "5.0", ["true", '"5"', "nan", "-1.0", "0.0"]),
                          ("lookahead_m", "0.2", ["true", '"0.2"', "inf", "-0.2", "0"]),
                          ("kp_v", "150.0", ["true", '"1"', "nan", "-1.0", "inf"]),
                          ("observer", "false", ["0", '"no"']),
                          ("inner", '"pid"', ['"lqr"', "3"])):
    for i, bad in enumerate(bads):
        edit(f"controllers.{field}={bad}", "controllers.toml",  # in [controllers.pid]
             f"[controllers.pid]\n{field} = {orig}" if field == "inner" else f"\n{field} = {orig}",
             f"[controllers.pid]\n{field} = {bad}" if field == "inner" else f"\n{field} = {bad}",
             f"bad/controllers_{field}_{i}.toml",
             RUN + ["--controllers", "{F}"], f"controllers.pid.{field}")
SCEN = [  # (field as named in the message, old line, bad values)
    ("duration_s", "duration_s = 40.0", ["true", '"40"', "nan", "inf", "-1.0", "0.0", "1e300"]),
    ("control_rate_hz", "control_rate_hz = 1000.0", ["true", "nan", "0", "10.0", "1e9"]),
    ("rk4_step_s", "rk4_step_s = 0.001", ["true", "nan", "-1.0", "0"]),
    ("trajectory.radius_m", "radius_m = 5.0", ["true", '"5"', "nan", "inf", "-5.0", "0.0"]),
    ("trajectory.rate_radps", "rate_radps = 0.3", ["true", "nan", "0", '"0.3"']),
    ("initial.x_m", "x_m = 0.0", ["true", "nan", "inf", '"0"']),
    ("evaluation.start_s", "start_s = 5.0", ["true", "nan", "-1.0"]),
    ("evaluation.detect_dv_mps", "detect_dv_mps = 0.05", ["0", "-1.0", "true"]),
    ("faults[0].start_s", "start_s = 8.0", ["true", "nan", "-1.0"]),
    ("faults[1].value", "value = 0.3", ["true", "nan", '"0.3"']),
    ("model_error[0].amplitude", "amplitude = 3.0", ["true", "inf"]),
]
for field, old, bads in SCEN:
    key = old.split(" = ")[0]
    for i, bad in enumerate(bads):
        edit(f"scenario.{field}={bad}", "scenarios/case2.toml", old, f"{key} = {bad}",
             f"scenarios/bad_{field.replace('.', '_').replace('[', '').replace(']', '')}_{i}.toml",
             ["run", "{F}", "--plant", "reference"], field)
for cid, old, new, frag in (
        ("trajectory-free-key", "rate_radps = 0.3", "rate_radps = 0.3\nspeed = 2.0", "trajectory.speed"),
        ("trajectory-kind-number", 'kind = "circle"', "kind = 3", "trajectory.kind"),
        ("trajectory-kind-unknown", 'kind = "circle"', 'kind = "spiral"', "trajectory.kind"),
        ("figure-eight-size-zero", 'kind = "circle"\nradius_m = 5.0',
         'kind = "figure_eight"\nsize_m = 0.0', "trajectory.size_m"),
        ("figure-eight-size-negative", 'kind = "circle"\nradius_m = 5.0',
         'kind = "figure_eight"\nsize_m = -4.0', "trajectory.size_m"),
        ("line-speed-zero", 'kind = "circle"\nradius_m = 5.0\nrate_radps = 0.3',
         'kind = "line"\nspeed_mps = 0.0', "trajectory.speed_mps"),
        ("seed-boolean", "rk4_step_s = 0.001", "rk4_step_s = 0.001\nseed = true", "seed"),
        ("expect-stop-number", "start_s = 5.0", "start_s = 5.0\nexpect_stop = 1", "evaluation.expect_stop"),
        ("name-number", 'name = "case2"', "name = 2", "name"),
        ("robot-key-missing-file", "rk4_step_s = 0.001", 'rk4_step_s = 0.001\nrobot = "nowhere.toml"',
         "nowhere.toml")):
    edit(f"scenario.{cid}", "scenarios/case2.toml", old, new, f"scenarios/x_{cid}.toml",
         ["run", "{F}", "--plant", "reference"], frag)
edit("scenario.name-unusable-in-a-file-name", "scenarios/case2.toml", 'name = "case2"', 'name = "..."',
     "scenarios/x_name_dots.toml", ["run", "{F}", "--plant", "reference", "--record", "{T}/out"],
     "scenario name", "'...'")
CAN = [  # (field, old line, bad values)
    ("bus.bitrate", "bitrate = 1000000", ["true", '"1000000"', "1.5", "0", "5000000"]),
    ("nodes.drive", "drive = 1 ", ["0", "200", "true"]),
    ("link.response_timeout_s", "response_timeout_s = 1.0", ["nan", "-1.0", "true", "0"]),
    ("node.counts_per_rev", "counts_per_rev = 4096", ["0", "40000"]),
    ("node.heartbeat_hz", "heartbeat_hz = 10.0", ["0", "inf"]),
    ("bus.interface", 'interface = "virtual"', ['"udp_multicast"']),
    ("link.mode", 'mode = "lockstep"', ['"fast"']),
    ("link.node", 'node = "thread"', ['"cloud"']),
    ("link.bogus", 'node = "thread"', ['"thread"\nbogus = 1']),
]
for field, old, bads in CAN:
    key = old.split(" = ")[0].strip()
    for i, bad in enumerate(bads):
        edit(f"can.{field}={bad}", "can/can.toml", old, f"{key} = {bad}" + (" " if old.endswith(" ") else ""),
             f"can/bad_{key}_{i}.toml", RUN[:2] + ["--plant", "can", "--link-config", "{F}"], field)

# -- 6. bus settings a run cannot use ---------------------------------------------------------
for rate in ("10000", "125000", "500000"):
    edit(f"bus.bitrate-cannot-carry-the-schedule-{rate}", "can/can.toml", "bitrate = 1000000",
         f"bitrate = {rate}", f"can/slow_{rate}.toml",
         RUN[:2] + ["--plant", "can", "--link-config", "{F}"], "does not fit the bus", "bitrate")
for cid, old, new in (("reference", 'plant = "fmu"', 'plant = "reference"'),
                      ("external", 'node = "thread"', 'node = "external"')):
    edit(f"bus.plant-config-with-{cid}-node", "can/can.toml", old, new, f"can/pc_{cid}.toml",
         RUN[:2] + ["--plant", "can", "--link-config", "{F}", "--plant-config", "wmr_plant_fmi3"],
         "plant_config", "would do nothing")
edit("bus.process-node-on-virtual", "can/can.toml", 'node = "thread"', 'node = "process"',
     "can/process_virtual.toml", RUN[:2] + ["--plant", "can", "--link-config", "{F}"], "link.node")
for cid, dbc, frag in (("foreign", "foreign.dbc", "lacks message"), ("binary", "binary.dbc", "bus.dbc"),
                       ("missing", "missing.dbc", "missing.dbc"), ("folder", "folder.dbc", "folder.dbc"),
                       ("empty", "empty.dbc", "empty.dbc")):
    edit(f"bus.dbc-{cid}", "can/can.toml", 'dbc = "wmr.dbc"', f'dbc = "{dbc}"', f"can/dbc_{cid}.toml",
         RUN[:2] + ["--plant", "can", "--link-config", "{F}"], frag)

FMU_KINDS = {  # broken FMU -> a fragment of the refusal
    "folder": "not found", "text": "not a ZIP", "empty": "not a ZIP", "truncated": "not a ZIP",
    "no-model-description": "modelDescription", "fmi1": "FMI 1.0", "model-exchange-only": "Model Exchange",
    "wrong-platform": "no binary for this platform", "bad-binary": "cannot load"}
for kind, frag in FMU_KINDS.items():
    edit(f"fmu.{kind}", "plants/wmr_plant_fmi2.toml", 'path = "builtin:wmr_plant"',
         f'path = "../fmus_bad/{kind}.fmu"', f"plants/bad_{kind}.toml",
         RUN[:2] + ["--plant", "fmu", "--plant-config", "{F}"], "fmu.path", f"bad_{kind}.toml", frag)

# -- 3. files: a folder, binary, non-UTF-8, empty, blank, invalid TOML, unreadable, missing ---
FILE_KINDS = ("missing", "folder", "binary", "latin1", "empty", "blank", "badtoml", "unreadable")
FILE_FLAGS = {  # target -> argv with {X} the broken file
    "scenario": ["run", "{X}", "--plant", "reference"],
    "robot": RUN + ["--robot", "{X}"],
    "controllers": RUN + ["--controllers", "{X}"],
    "can-settings": RUN[:2] + ["--plant", "can", "--link-config", "{X}"],
    "plant-mapping": RUN[:2] + ["--plant", "fmu", "--plant-config", "{X}"],
    "validate": ["validate", "{X}"],
}
for target, argv in FILE_FLAGS.items():
    for kind in FILE_KINDS:
        name = f"files/{target}_{kind}.toml"
        PREP[f"file.{target}.{kind}"] = kind
        case(f"file.{target}.{kind}", [a.replace("{X}", "{T}/" + name) for a in argv],
             f"{target}_{kind}.toml")
for kind in ("missing", "folder"):
    case(f"file.telemetry-config.{kind}", RUN + ["--telemetry", "--telemetry-config",
                                                 "{T}/files/" + f"tele_{kind}.json5"], f"tele_{kind}.json5")
    PREP[f"file.telemetry-config.{kind}"] = kind
for kind in ("missing", "folder", "binary", "latin1", "empty", "badheader", "ragged", "words"):
    case(f"file.recording.{kind}", ["plot", "{T}/files/" + f"rec_{kind}.csv", "--out", "{T}/out"],
         f"rec_{kind}.csv")
    PREP[f"file.recording.{kind}"] = kind

# -- 4. output paths, checked before the run -------------------------------------------------
for cid, argv, frag in (
        ("json-parent-missing", RUN + ["--json", "{T}/nowhere/out.json"], "--json"),
        ("json-is-a-folder", RUN + ["--json", "{T}/out"], "--json"),
        ("json-empty", RUN + ["--json", ""], "--json"),
        ("record-is-a-file", RUN + ["--record", "{T}/robot.toml"], "--record"),
        ("record-parent-missing", RUN + ["--record", "{T}/nowhere/deeper"], "--record"),
        ("plot-is-a-file", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference", "--plot",
                            "{T}/robot.toml"], "--plot"),
        ("plot-parent-missing", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference",
                                 "--plot", "{T}/nowhere/figs"], "--plot"),
        ("compare-json-parent-missing", ["compare", "{T}/scenarios/case1.toml", "--plant",
                                         "reference", "--json", "{T}/nowhere/c.json"], "--json"),
        ("fmu-build-out-is-a-file", ["fmu", "build", "--out", "{T}/robot.toml"], "--out"),
        ("fmu-build-out-parent-missing", ["fmu", "build", "--out", "{T}/nowhere/fmus"], "--out"),
        ("plot-out-is-a-file", ["plot", "{T}/files/rec_ok.csv", "--out", "{T}/robot.toml"], "--out"),
        ("plot-out-parent-missing", ["plot", "{T}/files/rec_ok.csv", "--out", "{T}/nowhere/figs"], "--out"),
        ("fmu-build-out-not-writable", ["fmu", "build", "--out", "/proc"], ("--out", "not writable")),
        ("record-not-writable", RUN + ["--record", "/proc/runs"], ("--record", "not writable")),
        ("json-not-writable", RUN + ["--json", "/proc/out.json"], ("--json", "not writable"))):
    case(f"out.{cid}", argv, *frag) if isinstance(frag, tuple) else case(f"out.{cid}", argv, frag)

# -- 5. flags that do nothing for the plant or mode; files that do not exist -------------------
for cid, argv, frag in (
        ("link-config-on-reference", RUN + ["--link-config", "{T}/can/can.toml"], "--link-config"),
        ("link-config-on-fmu", RUN[:2] + ["--plant", "fmu", "--link-config", "{T}/can/can.toml"],
         "--link-config"),
        ("plant-config-on-reference", RUN + ["--plant-config", "wmr_plant_fmi3"], "--plant-config"),
        ("rt-priority-without-realtime", RUN + ["--rt-priority", "10"], "--rt-priority"),
        ("cpu-without-realtime", RUN + ["--cpu", "0"], "--cpu"),
        ("spin-margin-without-realtime", RUN + ["--spin-margin-us", "100"], "--spin-margin-us"),
        ("watchdog-without-realtime", RUN + ["--watchdog-ms", "50"], "--watchdog-ms"),
        ("robot-id-without-telemetry", RUN + ["--robot-id", "r2"], "--robot-id"),
        ("telemetry-every-without-telemetry", RUN + ["--telemetry-every", "5"], "--telemetry-every"),
        ("telemetry-listen-without-telemetry", RUN + ["--telemetry-listen", "tcp/127.0.0.1:7999"],
         "--telemetry-listen"),
        ("telemetry-config-without-telemetry", RUN + ["--telemetry-config", "{T}/zenoh/session.json5"],
         "--telemetry-config"),
        ("robot-id-not-a-key", RUN + ["--telemetry", "--robot-id", "a/b"], "robot_id"),
        ("link-config-missing", RUN[:2] + ["--plant", "can", "--link-config", "{T}/nope.toml"], "nope.toml"),
        ("zenoh-link-config-not-a-session-file", RUN[:2] + ["--plant", "zenoh", "--link-config",
                                                           "{T}/can/can.toml"], "zenoh.session_config"),
        ("zenoh-link-config-bad-json5", RUN[:2] + ["--plant", "zenoh", "--link-config",
                                                  "{T}/files/bad.json5"], "bad.json5"),
        ("telemetry-listen-garbage", RUN + ["--telemetry", "--telemetry-listen", "garbage"], "garbage"),
        ("telemetry-listen-not-loopback", RUN + ["--telemetry", "--telemetry-listen", "tcp/10.1.2.3:7447"],
         "not loopback"),
        ("plant-config-missing", RUN[:2] + ["--plant", "fmu", "--plant-config", "{T}/nope.toml"], "nope.toml"),
        ("robot-missing", RUN + ["--robot", "{T}/nope.toml"], "nope.toml"),
        ("controllers-missing", RUN + ["--controllers", "{T}/nope.toml"], "nope.toml"),
        ("unknown-controller", RUN + ["--controller", "lqr"], "lqr"),
        ("controllers-list-empty", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference",
                                    "--controllers-list", ""], "--controllers-list"),
        ("controllers-list-commas", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference",
                                     "--controllers-list", ",,"], "--controllers-list"),
        ("controllers-list-twice", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference",
                                    "--controllers-list", "pid,pid"], "--controllers-list"),
        ("controllers-list-unknown", ["compare", "{T}/scenarios/case1.toml", "--plant", "reference",
                                      "--controllers-list", "pid,lqr"], "lqr"),
        ("scenario-twice", ["compare", "{T}/scenarios/case1.toml", "{T}/scenarios/case1.toml",
                            "--plant", "reference"], "case1"),
        ("scenario-unknown-name", ["run", "no_such_scenario", "--plant", "reference"],
         "no_such_scenario")):
    case(f"flag.{cid}", argv, frag)


# -- the tree the cases break ----------------------------------------------------------------
FOREIGN_DBC = 'VERSION ""\n\nBU_: A B\n\nBO_ 256 Other: 8 A\n SG_ speed : 0|16@1+ (0.1,0) [0|6553.5] "km/h" B\n'


def _write_kind(path: Path, kind: str, good: str = "") -> None:
    if kind == "missing":
        return
    if kind == "folder":
        path.mkdir(parents=True)
        return
    data = {"binary": b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)), "latin1": "name = \"caf\xe9\"\n".encode("latin-1"),
            "empty": b"", "blank": b"  \n\t\n", "badtoml": b"name = \n[[",
            "unreadable": good.encode() or b"x = 1\n", "badheader": b"1,2,3\n4,5,6\n",
            "ragged": b"t_s,x_m\n0.0,1.0\n1.0\n", "words": b"t_s,x_m\n0.0,one\n",
            "ok": b"t_s,ref_x_m,ref_y_m,x_m,y_m\n0.0,0,0,0,0\n"}[kind]
    path.write_bytes(data)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    t = tmp_path_factory.mktemp("catalogue") / "configs"
    shutil.copytree(CONFIGS, t, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    (t / "bad").mkdir()
    (t / "files").mkdir()
    (t / "out").mkdir()
    for cid, (src, old, new, written) in EDITS.items():
        text = (t / src).read_text()
        assert old in text, (cid, old)
        (t / written).write_text(text.replace(old, new, 1))
    can_dir = t / "can"
    (can_dir / "foreign.dbc").write_text(FOREIGN_DBC)
    (can_dir / "binary.dbc").write_bytes(bytes(range(256)) * 4)
    (can_dir / "folder.dbc").mkdir()
    (can_dir / "empty.dbc").write_bytes(b"")
    for cid, kind in PREP.items():
        target = cid.split(".")[1]
        if target == "telemetry-config":
            _write_kind(t / "files" / f"tele_{kind}.json5", kind)
        elif target == "recording":
            _write_kind(t / "files" / f"rec_{kind}.csv", kind)
        else:
            _write_kind(t / "files" / f"{target}_{kind}.toml", kind,
                        good=(t / "robot.toml").read_text())
    _write_kind(t / "files" / "rec_ok.csv", "ok")
    (t / "files" / "bad.json5").write_text("{ mode: peer, listen: [[[ }")
    _broken_fmus(t / "fmus_bad")
    return t


def _broken_fmus(d: Path) -> None:
    """Each way an FMU can be unusable, made from our own FMI 2.0 plant FMU."""
    import zipfile

    from wmr_hil.seam.fmubuild import ensure_fmu
    good = ensure_fmu("2.0")
    d.mkdir()
    (d / "folder.fmu").mkdir()
    (d / "text.fmu").write_text("this is not an FMU\n")
    (d / "empty.fmu").write_bytes(b"")
    raw = good.read_bytes()
    (d / "truncated.fmu").write_bytes(raw[: len(raw) // 2])
    with zipfile.ZipFile(good) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    md = members["modelDescription.xml"].decode()

    def write(name: str, files: dict[str, bytes]) -> None:
        with zipfile.ZipFile(d / name, "w") as zf:
            for n, b in files.items():
                zf.writestr(n, b)

    write("no-model-description.fmu", {k: v for k, v in members.items() if k != "modelDescription.xml"})
    fmi1 = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="1.0" '
            'modelName="wmr_plant" modelIdentifier="wmr_plant" guid="{0}" '
            'numberOfContinuousStates="0" numberOfEventIndicators="0">\n<ModelVariables/>\n'
            '<Implementation><CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone>'
            '</Implementation>\n</fmiModelDescription>\n')
    write("fmi1.fmu", dict(members, **{"modelDescription.xml": fmi1.encode()}))
    me = md.replace("<CoSimulation", "<ModelExchange").replace("</CoSimulation>", "</ModelExchange>")
    write("model-exchange-only.fmu", dict(members, **{"modelDescription.xml": me.encode()}))
    write("wrong-platform.fmu", {k.replace("binaries/linux64/", "binaries/win64/").replace(".so", ".dll"): v
                                 for k, v in members.items()})
    write("bad-binary.fmu", {k: (b"\x7fELF garbage" if k.startswith("binaries/") else v)
                             for k, v in members.items()})


@pytest.fixture
def unreadable(monkeypatch):
    """As root nothing is unreadable: make open() refuse the files named '*unreadable*'
    (the same PermissionError a real unreadable file gives; a real one is tested below)."""
    real = open

    def guarded(file, *a, **k):
        if "unreadable" in os.fspath(file):
            raise PermissionError(13, "Permission denied", os.fspath(file))
        return real(file, *a, **k)

    monkeypatch.setattr(inputs, "open", guarded, raising=False)


@pytest.mark.fmu  # the tree's broken FMUs are made from the built one
@pytest.mark.parametrize("cid,argv,frags", CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_naming_it(tree, unreadable, cid, argv, frags):
    args = [a.replace("{T}", str(tree)) for a in argv]
    code, out, err = run_cli(*args)
    assert code == 2, (cid, code, out[-500:], err[-1500:])
    assert "Traceback" not in err and "Traceback" not in out
    for f in frags:
        assert f in err, (cid, f, err[-1500:])


def test_the_catalogue_is_large_enough():
    cats = {c[0].split(".")[0].split("-")[0] for c in CASES}
    assert len(CASES) >= 200, len(CASES)
    assert {"num", "robot", "controllers", "scenario", "can", "bus", "fmu", "file", "out",
            "flag", "bridge"} <= cats, cats


# -- real processes: nothing reaches stderr as a traceback -----------------------------------
REAL = [
    ["run", "{T}/files/scenario_binary.toml"],
    ["run", "case1", "--duration", "nan"],
    ["run", "case1", "--robot", "{T}/files/robot_folder.toml"],
    ["run", "case1", "--plant", "reference", "--json", "{T}/nowhere/x.json"],
    ["bridge", "zenoh", "--robot-json", '{"mass_kg": "heavy"}'],
    ["bridge", "can", "--initial-json", "[]"],
]


@pytest.mark.parametrize("argv", REAL, ids=["binary-scenario", "nan-duration", "folder-robot",
                                            "json-parent", "zenoh-node-json", "can-node-json"])
@pytest.mark.fmu  # the tree (see above)
def test_real_process_bad_input_has_no_traceback(tree, argv):
    args = [a.replace("{T}", str(tree)) for a in argv]
    p = subprocess.run([sys.executable, "-m", "wmr_hil.cli", *args], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.strip(), p.stderr


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                    reason="needs root to drop to an unprivileged user with setpriv")
@pytest.mark.parametrize("where", ["unreadable-file", "unsearchable-folder"])
def test_a_really_unreadable_file_as_an_unprivileged_user(tmp_path, where):
    """As user nobody: a file it may not read, and a file in a folder it may not enter."""
    import tempfile
    base = Path(tempfile.mkdtemp(prefix="wmr-unreadable-", dir="/tmp"))
    try:
        base.chmod(0o755)
        inner = base / "inner"
        inner.mkdir()
        f = inner / "secret.toml"
        f.write_text((CONFIGS / "scenarios" / "case1.toml").read_text())
        (f if where == "unreadable-file" else inner).chmod(0o000 if where == "unreadable-file" else 0o700)
        if where == "unreadable-file":
            inner.chmod(0o755)
        p = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                            sys.executable, "-m", "wmr_hil.cli", "validate", str(f)],
                           capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, HOME=str(base)))
    finally:
        shutil.rmtree(base, ignore_errors=True)
    assert p.returncode == 2, p.stderr
    assert "permission denied" in p.stderr and "secret.toml" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.fmu
def test_a_binary_that_does_not_load_leaves_the_working_folder_alone(tree):
    """fmpy changes into the FMU's binary folder to load it and stays there when the load
    fails (a folder deleted right after): the process must keep its own working folder."""
    cwd = os.getcwd()
    code, _, err = run_cli("run", str(tree / "scenarios/case1.toml"), "--plant", "fmu",
                           "--plant-config", str(tree / "plants/bad_bad-binary.toml"))
    assert code == 2 and "cannot load" in err
    assert os.getcwd() == cwd
