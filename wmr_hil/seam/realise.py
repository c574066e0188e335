"""Realising a scenario on the plant at hand (docs/faults.md, "Realising a scenario").

Each plant channel a scenario uses (in ``[[model_error]]`` or ``[[faults]]``) is

- **native**: the plant offers it as an input (an FMU input mapped under
  ``[plant_channels]``, the reference plant, a node that serves it);
- **emulated** at the interface: the mass and inertia changes of eq. (10), as a scaling of
  the torques the plant receives. With ``S = tau_l + tau_r`` and ``D = tau_l - tau_r``,
  eq. (9)-(10) read ``v' = S / (r (m + dm))`` and ``omega' = R D / (r (I + dI))``; a plant
  of mass ``m`` and inertia ``I`` given ``S' = S m/(m + dm)`` and ``D' = D I/(I + dI)``
  moves exactly as the heavier one would. Exact for the paper's rigid-body model with the
  robot file's ``m`` and ``I``; an approximation for other dynamics (friction, motor lag);
- **refused**: the velocity losses (``v_loss_frac``, ``omega_loss_frac``, eq. 11) are a
  fault inside the plant, between the wheels and the pose; nothing at the interface can
  produce them. A scenario that needs one on a plant without the input does not run
  (:class:`~wmr_hil.exceptions.UnsupportedChannelError`, exit 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable

from wmr_hil.exceptions import UnsupportedChannelError
from wmr_hil.control.params import RobotParams

NATIVE, EMULATED = "native", "emulated"

#: emulable channel -> (robot field of the nominal value, symbol, what it scales)
EMULABLE: dict[str, tuple[str, str, str]] = {
    "delta_mass_kg": ("mass_kg", "m", "torque sum tau_l + tau_r"),
    "delta_inertia_kgm2": ("inertia_kgm2", "I", "torque difference tau_l - tau_r"),
}
_UNITS = {"mass_kg": "kg", "inertia_kgm2": "kg m^2"}
_WHAT = {
    "delta_mass_kg": "the time-varying mass of eq. 10",
    "delta_inertia_kgm2": "the time-varying inertia of eq. 10",
    "v_loss_frac": "the paper's velocity loss Δv of eq. 11",
    "omega_loss_frac": "the paper's yaw-rate loss Δω of eq. 11",
}


@dataclass(frozen=True)
class ChannelRealisation:
    channel: str
    how: str                      # "native" | "emulated"
    declared_in: tuple[str, ...]  # e.g. ("model_error[0]",), ("faults[1]",)
    detail: str                   # how it reaches the plant
    exact: bool | None = None     # emulated only: True, False, or None (not known)
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        d = {"how": self.how, "declared_in": list(self.declared_in), "detail": self.detail}
        if self.how == EMULATED:
            d["exact"] = self.exact
            d["note"] = self.note
        return d

    def line(self) -> str:
        head = f"{self.channel} ({', '.join(self.declared_in)}): {self.how}: {self.detail}"
        return head + (f"; {self.note}" if self.note else "")


@dataclass(frozen=True)
class Realisation:
    """How every plant channel of a scenario is realised on one plant."""

    plant: str
    channels: dict[str, ChannelRealisation] = field(default_factory=dict)

    def how(self, channel: str) -> str | None:
        c = self.channels.get(channel)
        return None if c is None else c.how

    @property
    def emulated(self) -> list[str]:
        return [c for c, r in self.channels.items() if r.how == EMULATED]

    @property
    def native(self) -> list[str]:
        return [c for c, r in self.channels.items() if r.how == NATIVE]

    def as_dict(self) -> dict[str, Any]:
        return {c: r.as_dict() for c, r in self.channels.items()}

    def lines(self) -> list[str]:
        return [r.line() for r in self.channels.values()]


def _plant_name(link: Any) -> str:
    d = link.describe()
    fmu = d.get("fmu") or {}
    if fmu.get("model_name"):
        return f"plant '{d.get('link', link.name)}' ({fmu['model_name']}, {fmu.get('path')})"
    return f"plant '{d.get('link', link.name)}'"


def _emulation(channel: str, link: Any, robot: RobotParams) -> ChannelRealisation:
    fieldname, sym, scales = EMULABLE[channel]
    nominal = getattr(robot, fieldname)
    delta = "dm" if sym == "m" else "dI"
    detail = (f"emulated at the interface: {scales} scaled by {sym}/({sym} + {delta}), "
              f"{sym} = {nominal:g} {_UNITS[fieldname]} (robot.{fieldname})")
    known = fieldname in link.robot_fields()
    if not getattr(robot, "frictionless", True):
        exact, note = False, ("an approximation: the robot has wheel friction or motor lag, "
                              "which the scaling does not carry (exact only for eq. 9-10)")
    elif not known:
        exact, note = False, (f"an approximation unless the plant's own {sym} is robot.{fieldname}: "
                              f"no plant parameter is set from robot.{fieldname}")
    elif link.rigid_body:
        exact, note = True, "exact: the plant is the paper's rigid-body model (eq. 9-10)"
    else:
        exact, note = None, ("exact if the plant is the paper's rigid-body model (eq. 9-10); "
                             "an approximation for other dynamics (friction, motor lag, slip)")
    return ChannelRealisation(channel, EMULATED, (), detail, exact, note)


def realise(specs: Iterable[Any], link: Any, robot: RobotParams,
            scenario: str | None = None) -> Realisation:
    """Decide, for every plant channel the fault specs use, how ``link`` realises it.
    Raises :class:`UnsupportedChannelError` (bad input, exit 2) naming every channel that
    cannot be realised, where it is declared, the plant and what would make it run."""
    where: dict[str, list[str]] = {}
    for f in specs:
        if f.category == "plant":
            where.setdefault(f.channel, []).append(f.where)
    out: dict[str, ChannelRealisation] = {}
    refused: list[str] = []
    offered = set(link.plant_channels)
    for ch, decl in where.items():
        if ch in offered:
            out[ch] = ChannelRealisation(ch, NATIVE, tuple(decl), link.channel_detail(ch))
        elif ch in EMULABLE:
            r = _emulation(ch, link, robot)
            out[ch] = ChannelRealisation(ch, r.how, tuple(decl), r.detail, r.exact, r.note)
        else:
            kinds = []
            for g in sorted({d.split("[")[0] for d in decl}):
                kinds.append("a fault in [[faults]]" if g == "faults" else f"model error in [[{g}]]")
            refused.append(
                f"{', '.join(decl)}: {ch} ({_WHAT.get(ch, 'a plant channel')}; {' and '.join(kinds)}) "
                f"cannot be realised on {_plant_name(link)}: it acts inside the plant, between "
                f"the wheels and the pose, so it cannot be emulated at the interface; to run it, "
                f"{link.channel_fix(ch)}")
    if refused:
        offer = ", ".join(sorted(offered)) or "none"
        raise UnsupportedChannelError(
            f"scenario {scenario + ' ' if scenario else ''}cannot run on this plant (it offers plant channels: " + offer + "):\n  "
            + "\n  ".join(refused))
    return Realisation(link.name, out)
