"""Bus load: worst-case bits of classic CAN frames and the load a control schedule puts on the bus."""

from __future__ import annotations

from typing import Any


def frame_bits_worst_case(dlc: int) -> int:
    """Worst-case bits on the wire of one classic CAN data frame with an 11-bit id.

    ``47 + 8 dlc`` bits of frame (SOF, id, control, data, CRC, delimiters, ACK, EOF, and
    the 3-bit interframe space) plus the worst-case stuff bits ``floor((34 + 8 dlc - 1)/4)``
    over the 34 + 8 dlc stuffable bits: Davis, Burns, Bril, Lukkien, "Controller Area
    Network (CAN) schedulability analysis: Refuted, revisited and revised", Real-Time
    Systems 35(3), 2007, sec. 3 (g = 34 for 11-bit ids). 8 bytes -> 135 bits.
    """
    if not 0 <= dlc <= 8:
        raise ValueError(f"dlc: must be 0..8 for classic CAN, got {dlc!r}")
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def profile_load(schedule: dict[str, Any], rate_hz: float, bitrate_bps: int,
                 warn: float = 0.70, refuse: float = 1.00) -> dict[str, Any]:
    """The load a profile's schedule (:meth:`DriveProfile.schedule`) puts on the bus.

    ``per_tick`` frames every tick, ``periodic`` frames at their own rate (heartbeats),
    ``on_change`` frames (plant faults: a simulated plant only) in ``load_with_plant_faults``
    as the worst case of every tick. The verdict (``status``: ok / warn / refuse) is on the
    nominal ``load``.
    """
    per_tick = [(n, d, frame_bits_worst_case(d)) for n, d in schedule.get("per_tick", ())]
    periodic = [(n, d, hz, frame_bits_worst_case(d)) for n, d, hz in schedule.get("periodic", ())]
    pf = [(n, d, frame_bits_worst_case(d)) for n, d in schedule.get("on_change", ())]
    bits_tick = sum(b for _, _, b in per_tick)
    bits_s = bits_tick * rate_hz + sum(b * hz for _, _, hz, b in periodic)
    pf_bits_s = sum(b for _, _, b in pf) * rate_hz
    load = bits_s / bitrate_bps
    status = "refuse" if load > refuse else "warn" if load > warn else "ok"
    out = {
        "rate_hz": rate_hz, "bitrate_bps": bitrate_bps,
        "frames_per_tick": [{"name": n, "dlc": d, "bits_worst_case": b} for n, d, b in per_tick],
        "bits_per_tick": bits_tick,
        "periodic": [{"name": n, "dlc": d, "hz": hz, "bits_worst_case": b} for n, d, hz, b in periodic],
        "bits_per_s": bits_s, "load": load, "load_percent": 100.0 * load,
        "plant_fault_frames": [{"name": n, "dlc": d, "bits_worst_case": b} for n, d, b in pf],
        "load_with_plant_faults": (bits_s + pf_bits_s) / bitrate_bps,
        "warn_above": warn, "refuse_above": refuse, "status": status,
    }
    if periodic:  # the wmr layout's name for its one periodic frame
        n, d, hz, b = periodic[0]
        out["heartbeat"] = {"name": n, "hz": hz, "bits_worst_case": b}
    return out


def load_text(d: dict[str, Any]) -> str:
    per = " + periodic" if d.get("periodic") else ""
    return (f"{d['bits_per_tick']} bit/tick x {d['rate_hz']:g} Hz{per} = "
            f"{d['bits_per_s']:.0f} bit/s on {d['bitrate_bps']} bit/s: {d['load_percent']:.1f} % "
            f"(worst-case stuffing; {100 * d['load_with_plant_faults']:.1f} % with plant-fault "
            f"frames every tick)")
