"""Fuzzing with hypothesis: every config loader, the zenoh decoder and node, the CAN frame
handlers of both ends. Each raises only its documented error type (ConfigError for a
config, MalformedPayload for a zenoh payload; a frame handler never raises), never
anything else. Example counts are bounded (profile ``wmr-ci``; ``HYPOTHESIS_PROFILE=
wmr-long`` for a longer local run); no deadline, for a shared, noisy machine."""

from __future__ import annotations

import json
import math
import os
import string
import tempfile
import tomllib
import uuid
from pathlib import Path
from typing import Any

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from conftest import CONFIGS  # noqa: E402
from wmr_hil.exceptions import ConfigError  # noqa: E402

settings.register_profile("wmr-ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.function_scoped_fixture])
settings.register_profile("wmr-long", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.function_scoped_fixture])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "wmr-ci"))

# -- TOML values and documents -------------------------------------------------------------

KEYS = st.text(alphabet=string.ascii_letters + string.digits + "_", min_size=1, max_size=12)
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALARS = st.one_of(
    st.booleans(), st.integers(min_value=-2**63, max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True), TEXT,
    st.sampled_from([0, -1, 1e300, -0.0, "nan", "", "pid", "circle", "step", "virtual"]))
VALUES = st.recursive(SCALARS, lambda c: st.one_of(st.lists(c, max_size=3),
                                                   st.dictionaries(KEYS, c, max_size=3)),
                      max_leaves=6)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # JSON's string escapes are TOML's
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"


def to_toml(doc: dict[str, Any]) -> str:
    """A small TOML writer: scalars and inline values first, then tables, arrays of tables."""
    out, tables = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out.append(f'\n[["{k}"]]\n' + "\n".join(f'"{a}" = {_toml_value(b)}' for a, b in x.items()))
        else:
            out.insert(0, f'"{k}" = {_toml_value(v)}')
    for k, v in tables:
        out.append(f'\n["{k}"]\n' + "\n".join(f'"{a}" = {_toml_value(b)}' for a, b in v.items()))
    return "\n".join(out) + "\n"


def mutate(base: dict[str, Any]):
    """A strategy: the base document with some values replaced, removed or added, at the
    top level, in tables and in arrays of tables."""
    paths = []
    for k, v in base.items():
        paths.append((k,))
        if isinstance(v, dict):
            paths += [(k, a) for a in v]
            paths += [(k, a, b) for a, w in v.items() if isinstance(w, dict) for b in w]
        if isinstance(v, list):
            paths += [(k, i, a) for i, x in enumerate(v) if isinstance(x, dict) for a in x]
    edit = st.tuples(st.sampled_from(paths), st.sampled_from(["set", "del", "add"]), VALUES, KEYS)

    def apply(edits):
        import copy
        doc = copy.deepcopy(base)
        for path, op, value, key in edits:
            parent = doc
            try:
                for p in path[:-1]:
                    parent = parent[p]
                if op == "set":
                    parent[path[-1]] = value
                elif op == "del":
                    del parent[path[-1]]
                elif isinstance(parent, dict):
                    parent[key] = value
            except (KeyError, IndexError, TypeError):
                pass
        return doc
    return st.lists(edit, min_size=1, max_size=4).map(apply)


def _base(rel: str) -> dict[str, Any]:
    return tomllib.loads((CONFIGS / rel).read_text())


def _write(tmp: str, name: str, text: str | bytes) -> Path:
    p = Path(tmp) / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


def _only_config_error(fn) -> None:
    try:
        fn()
    except ConfigError:
        pass  # documented: names the field, the value, what was expected


# -- config loaders --------------------------------------------------------------------------

@given(mutate(_base("scenarios/case2.toml")))
def test_scenario_loader_raises_only_config_error(doc):
    from wmr_hil.config.scenario import load_scenario
    with tempfile.TemporaryDirectory() as tmp:
        p = _write(tmp, "s.toml", to_toml(doc))
        _only_config_error(lambda: load_scenario(p, CONFIGS / "robot.toml", CONFIGS / "controllers.toml"))


@given(mutate(_base("robot.toml")))
def test_robot_loader_raises_only_config_error(doc):
    from wmr_hil.config.scenario import load_robot
    with tempfile.TemporaryDirectory() as tmp:
        _only_config_error(lambda: load_robot(_write(tmp, "r.toml", to_toml(doc))))


@given(mutate(_base("controllers.toml")))
def test_controllers_loader_raises_only_config_error(doc):
    from wmr_hil.config.scenario import load_controllers
    from wmr_hil.control.params import RobotParams
    with tempfile.TemporaryDirectory() as tmp:
        _only_config_error(lambda: load_controllers(_write(tmp, "c.toml", to_toml(doc)), RobotParams()))


@given(mutate(_base("plants/wmr_plant_fmi2.toml")))
def test_plant_mapping_loader_raises_only_config_error(doc):
    from wmr_hil.bridges.fmu import load_mapping
    _only_config_error(lambda: load_mapping(doc))
    with tempfile.TemporaryDirectory() as tmp:
        _only_config_error(lambda: load_mapping(_write(tmp, "m.toml", to_toml(doc))))


@given(mutate(_base("can/can.toml")))
def test_can_settings_loader_raises_only_config_error(doc):
    pytest.importorskip("can")
    from wmr_hil.bridges.can import load_settings
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "wmr.dbc").write_text((CONFIGS / "can" / "wmr.dbc").read_text())
        _only_config_error(lambda: load_settings(_write(tmp, "can.toml", to_toml(doc))))


def _campaign_base() -> dict[str, Any]:
    return _base("campaigns/smoke.toml")


@pytest.mark.skipif(not (CONFIGS / "campaigns" / "smoke.toml").exists(), reason="no campaigns yet")
@given(mutate(_campaign_base()) if (CONFIGS / "campaigns" / "smoke.toml").exists() else st.just({}))
def test_campaign_loader_raises_only_config_error(doc):
    pytest.importorskip("distributed")
    from wmr_hil.campaign.variants import load_campaign
    with tempfile.TemporaryDirectory() as tmp:
        _only_config_error(lambda: load_campaign(_write(tmp, "c.toml", to_toml(doc))))


LOADERS = ["scenario", "robot", "controllers", "mapping", "can"]


@given(st.sampled_from(LOADERS), st.one_of(
    st.binary(max_size=300), st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=300),
    mutate(_base("robot.toml")).map(lambda d: to_toml(d)[: len(to_toml(d)) // 2])))
def test_every_loader_takes_any_file_content(which, content):
    """Raw bytes and text (binary, non-UTF-8, half TOML, empty): still only ConfigError."""
    from wmr_hil.config.scenario import load_controllers, load_robot, load_scenario
    from wmr_hil.control.params import RobotParams
    with tempfile.TemporaryDirectory() as tmp:
        p = _write(tmp, "x.toml", content)
        fn = {"scenario": lambda: load_scenario(p), "robot": lambda: load_robot(p),
              "controllers": lambda: load_controllers(p, RobotParams())}.get(which)
        if which == "mapping":
            from wmr_hil.bridges.fmu import load_mapping
            fn = lambda: load_mapping(p)  # noqa: E731
        elif which == "can":
            from wmr_hil.bridges.can import load_settings
            fn = lambda: load_settings(p)  # noqa: E731
        _only_config_error(fn)


# -- zenoh: the decoder and the node's handlers ------------------------------------------------

zb = None


def _zenoh():
    global zb
    pytest.importorskip("zenoh")
    from wmr_hil.bridges import zenoh as z
    zb = z
    return z


HEADERS = st.tuples(st.sampled_from([1, 2, 3]), st.integers(0, 9), st.integers(0, 2**64 - 1),
                    st.sampled_from([0, 1, 7, 2**64 - 1]))


@given(st.one_of(st.binary(max_size=120),
                 st.tuples(HEADERS, st.binary(max_size=80)).map(
                     lambda hb: _zenoh().wire._HDR.pack(*hb[0]) + hb[1])))
def test_zenoh_decode_raises_only_malformed_payload(buf):
    z = _zenoh()
    try:
        typ, seq, body = z.decode(buf)
    except z.MalformedPayload:
        return
    assert typ in z.TYPE_NAMES and 0 <= seq < 2**64
    assert z.wire.state_seq(buf) in (-1, seq)


class _Pub:
    def __init__(self):
        self.sent: list[bytes] = []

    def put(self, b):
        self.sent.append(bytes(b))


class _Sample:
    """What the node's handlers read of a zenoh Sample: ``payload.to_bytes()``."""

    def __init__(self, b: bytes):
        self.payload = self
        self._b = b

    def to_bytes(self) -> bytes:
        return self._b


_sample = _Sample


@pytest.fixture(scope="module")
def zenoh_node():
    z = _zenoh()
    node = z.ZenohPlantNode(plant="reference", listen=["tcp/127.0.0.1:0"], connect=[])
    node._pub_state = _Pub()  # handlers called directly: no session needed
    return node


def _message(z, kind: str, seq: int, session: int, f: float, mode: str) -> bytes:
    return {"start": lambda: z.encode_start(seq, mode, abs(f) or 1e-3, session),
            "sync": lambda: z.encode_sync(seq, f, f, -f, (), session),
            "sync_faults": lambda: z.encode_sync(seq, 1e-3, f, f, [("v_loss_frac", f)], session),
            "cmd": lambda: z.encode_cmd(seq, f, -f, (), session),
            "stop": lambda: z.encode_stop(seq, session),
            "faults": lambda: z.encode_faults(seq, [("delta_mass_kg", f)], session)}[kind]()


@given(st.lists(st.tuples(
    st.sampled_from(["start", "sync", "sync_faults", "cmd", "stop", "faults", "junk"]),
    st.integers(0, 2**64 - 1), st.sampled_from([0, 11, 22, 2**64 - 1]),
    st.floats(allow_nan=True, allow_infinity=True, width=64), st.sampled_from(["lockstep", "wall"]),
    st.binary(max_size=60), st.sampled_from(["sync", "cmd", "faults"])), max_size=25))
def test_zenoh_node_takes_any_message_sequence(zenoh_node, msgs):
    """Any sequence of well-formed, foreign, far-sequenced, non-finite and garbage
    messages on any key: the handlers never raise, only the owner's session is obeyed."""
    z = _zenoh()
    node = zenoh_node
    node._halt()
    node.owner, node._owner_bytes = None, b""
    handler = {"sync": node._on_sync, "cmd": node._on_cmd, "faults": node._on_faults}
    starts: set[int] = set()
    for kind, seq, session, f, mode, junk, key in msgs:
        buf = junk if kind == "junk" else _message(z, kind, seq, session, f, mode)
        if kind == "start" and session:
            starts.add(session)
        handler[key](_sample(buf))
        assert node.owner is None or node.owner in starts
    node._halt()


# -- CAN: both ends' frame handlers ------------------------------------------------------------

FRAMES = st.builds(
    lambda fid, ext, data, rtr, err: dict(arbitration_id=fid if not ext else fid | 0x1000_0000,
                                          is_extended_id=ext, data=data, is_remote_frame=rtr,
                                          is_error_frame=err),
    st.one_of(st.sampled_from([0x80, 0x181, 0x182, 0x201, 0x281, 0x282, 0x301, 0x381, 0x401,
                               0x481, 0x501, 0x581, 0x601, 0x701, 0x7FF]), st.integers(0, 0x7FF)),
    st.booleans(), st.binary(max_size=8), st.booleans(), st.sampled_from([False] * 9 + [True]))


@pytest.fixture(scope="module")
def can_ends():
    can = pytest.importorskip("can")
    from wmr_hil.bridges.can import CanDriveNode, CanLink, make_plant_factory
    from wmr_hil.control.params import InitialState, RobotParams
    ch = f"wmr-fuzz-{uuid.uuid4().hex[:8]}"
    link = CanLink(RobotParams(), InitialState(), 1e-3, interface="virtual", channel=ch,
                   plant="reference")
    node = CanDriveNode(make_plant_factory("reference", RobotParams(), InitialState()),
                        interface="virtual", channel=ch + "-node")
    yield can, link, node
    node.stop()
    link.shutdown()


@given(st.lists(FRAMES, max_size=40))
def test_can_frame_handlers_never_raise(can_ends, frames):
    """Random frames into the controller end (the profile's on_frame) and the drive node
    (its frame handler): counted, a bus fault flagged at most, never an exception."""
    can, link, node = can_ends
    for kw in frames:
        msg = can.Message(**kw)
        assert link._on_frame(msg) in (True, False)
        node._handle(msg)
    link._error = None  # a twin flagged by chance: the next example starts clean


# -- the drive profiles of issue 15 (CiA 402, ODrive): configs, decoders, both ends -----------

PROFILE_CONFIGS = [n for n in ("cia402", "odrive") if (CONFIGS / "can" / f"{n}.toml").exists()]


@pytest.mark.skipif(not PROFILE_CONFIGS, reason="no drive profiles yet")
@pytest.mark.parametrize("profile", PROFILE_CONFIGS)
def test_drive_profile_configs_raise_only_config_error(profile, tmp_path_factory):
    """A link config of each drive profile, mutated (its own sections included), read
    beside copies of the DBC and EDS files it names: only ConfigError."""
    pytest.importorskip("can")
    import shutil

    from wmr_hil.bridges.can import load_settings
    d = tmp_path_factory.mktemp(f"fuzz-{profile}")
    shutil.copytree(CONFIGS / "can", d / "can")

    @given(mutate(_base(f"can/{profile}.toml")))
    def check(doc):
        p = d / "can" / "fuzzed.toml"
        p.write_text(to_toml(doc))
        _only_config_error(lambda: load_settings(p))

    check()


def _decoders():
    out = []
    try:
        from wmr_hil.bridges.can.odrive import proto as op
        out += [("odrive heartbeat 0.5", lambda b: op.decode_heartbeat(b, "0.5")),
                ("odrive heartbeat 0.6", lambda b: op.decode_heartbeat(b, "0.6")),
                ("odrive encoder estimates", op.decode_encoder_estimates),
                ("odrive torque", op.decode_torque),
                ("odrive u32", lambda b: op.decode_u32(b, "x")),
                ("odrive controller mode", op.decode_controller_mode),
                ("odrive get error", op.decode_get_error)]
        from wmr_hil.bridges.can.cia402 import objects as co
        from wmr_hil.bridges.can.cia402.profile import decode_tpdo1
        out += [("cia402 emcy", co.decode_emcy), ("cia402 tpdo1", decode_tpdo1)]
    except ImportError:
        pass
    return out


DECODERS = _decoders()


@pytest.mark.skipif(not DECODERS, reason="no drive profiles yet")
@given(st.sampled_from(DECODERS) if DECODERS else st.nothing(), st.binary(max_size=9))
def test_drive_frame_decoders_raise_only_value_error(dec, data):
    """The documented error of every payload decoder of the drive profiles is ValueError."""
    _, fn = dec
    try:
        fn(data)
    except ValueError:
        pass


@pytest.fixture(scope="module", params=PROFILE_CONFIGS or ["none"])
def drive_ends(request):
    """A link of the profile with its simulated drives on a virtual bus (reference plant)."""
    if request.param == "none":
        pytest.skip("no drive profiles yet")
    can = pytest.importorskip("can")
    if request.param == "cia402":
        pytest.importorskip("canopen")
    from wmr_hil.bridges.can import CanLink
    from wmr_hil.control.params import InitialState, RobotParams
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the bus-load warning of the profile
        link = CanLink(RobotParams(), InitialState(), 1e-3, node="thread", plant="reference",
                       link_config=CONFIGS / "can" / f"{request.param}.toml",
                       channel=f"wmr-fuzz-{uuid.uuid4().hex[:8]}")
    link.start()
    yield can, link
    link.shutdown()


FRAME_IDS = st.integers(0, 0x7FF)


@given(st.lists(st.tuples(FRAME_IDS, st.binary(max_size=8), st.booleans()), max_size=30))
def test_drive_profile_frame_handlers_never_raise(drive_ends, frames):
    """Random frames (ids across the whole 11-bit range, so every drive's own ids too) into
    the controller end's frame handler, and into the simulated drives' handlers (whose
    documented error, counted by the bench, is ValueError)."""
    can, link = drive_ends
    bench = link._node.bench  # the simulated drives' dispatcher (SimBench)
    assert bench.handlers
    for fid, data, remote in frames:
        msg = can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                          is_remote_frame=remote)
        assert link._on_frame(msg) in (True, False)
        h = (bench.remote_handlers if remote else bench.handlers).get(fid)
        if h is not None:
            try:
                h(msg)
            except ValueError:
                pass
    link._error = None  # a fault flagged by chance: the next example starts clean
