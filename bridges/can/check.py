"""``wmr-hil validate`` on a CAN link config (``can.toml``) or a DBC file: loaded and
checked as the link would, without opening a bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .settings import load_settings


def check_link_config(path: str | Path) -> dict[str, Any]:
    """Check a CAN link config, or a DBC for the ``wmr`` protocol; raises on a problem."""
    p = Path(path)
    if p.suffix.lower() == ".dbc":
        from .protocol import Protocol

        odrive = _odrive_dbc(p)
        if odrive is not None:
            return odrive

        proto = Protocol(p)
        return {"kind": "CAN database (wmr protocol)", "warnings": [], "lines": [
            f"{len(proto.db.messages)} messages; the protocol's {len(proto.msg)} are present"]}
    s = load_settings(p)
    head = (f"profile {s.profile}, interface {s.interface} channel '{s.channel}' at "
            f"{s.bitrate} bit/s, mode {s.mode}, node {s.node}, plant {s.plant}")
    cfg = s.profile_config
    if cfg is not None:  # a real-drive profile: its wheels and its pose source
        wheels = ", ".join(f"{w.name} node {w.node_id} (direction {w.direction:+d}, gear {w.gear_ratio:g})"
                           for w in cfg.wheels.values())
        if cfg.pose.source == "can":
            pose = f"pose from localisation node {cfg.pose.localisation_node_id}"
        else:
            from .profiles import profile_class
            inp = profile_class(s.profile).resolve_odometry_input(cfg)
            plural = {"position": "positions", "velocity": "velocities"}[inp]
            pose = (f"pose from odometry on the state estimator, from the drives' {plural} "
                    f"(pose.odometry_input = {cfg.pose.odometry_input})")
        lines = [f"{head}, {wheels}; {pose}"]
    else:
        lines = [f"{head}, drive node {s.drive_node_id}, localisation node {s.localisation_node_id}"]
    if s.profile == "wmr":
        from .protocol import Protocol

        proto = Protocol(s.dbc, s.drive_node_id, s.localisation_node_id)
        lines.append(f"  bus.dbc {s.dbc}: the protocol's {len(proto.msg)} messages present, "
                     f"frame ids " + ", ".join(f"{n} 0x{f:X}" for n, f in proto.frame_id.items()))
    return {"kind": "CAN link config", "lines": lines, "warnings": []}


def _odrive_dbc(p: Path) -> dict[str, Any] | None:
    """An ODrive CAN Simple DBC (it has Set_Input_Torque): its layouts against the profile's."""
    import cantools

    from . import odrive_proto as op
    try:
        db = cantools.database.load_file(str(p))
    except Exception:
        return None  # not for us: the wmr check says what is wrong
    names = {m.name: m for m in db.messages}
    if "Set_Input_Torque" not in names:
        return None
    want = {"Heartbeat": op.HEARTBEAT, "Set_Axis_State": op.SET_AXIS_STATE,
            "Get_Encoder_Estimates": op.GET_ENCODER_ESTIMATES, "Set_Controller_Mode": op.SET_CONTROLLER_MODE,
            "Set_Input_Torque": op.SET_INPUT_TORQUE, "Clear_Errors": op.CLEAR_ERRORS}
    from wmr_hil.exceptions import LinkConfigError
    bad = [f"{n} (expected cmd id 0x{i:03X})" for n, i in want.items()
           if n not in names or names[n].frame_id & 0x1F != i]
    if bad:
        raise LinkConfigError(f"{p}: an ODrive CAN Simple DBC lacks or misplaces {', '.join(bad)}")
    fw = "0.6" if "Get_Torques" in names else "0.5"
    return {"kind": f"CAN database (ODrive CAN Simple, firmware {fw} layout)", "warnings": [],
            "lines": [f"{len(db.messages)} messages; the profile's {len(want)} at their cmd ids"]}
