"""What a simulated node serves: plant factories, and plant-channel bit masks on the wire."""

from __future__ import annotations

from typing import Any, Callable

from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.seam.link import Link
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import PLANT_CHANNELS

#: ``served_plant`` of a node this link did not start: it cannot know what plant is behind it
EXTERNAL_NODE = "external node"


def channel_mask(channels: frozenset[str] | set[str]) -> int:
    return sum(1 << i for i, c in enumerate(PLANT_CHANNELS) if c in channels)


def channels_of(mask: int) -> frozenset[str]:
    return frozenset(c for i, c in enumerate(PLANT_CHANNELS) if mask >> i & 1)


def make_plant_factory(plant: str, robot: RobotParams, initial: InitialState,
                       plant_config: Any = None, rk4_step_s: float = 1e-3) -> Callable[[], Link]:
    """A factory of the plant link a node serves: ``fmu`` (wmr_hil.bridges.fmu) or ``reference``."""
    if plant == "reference":
        from wmr_hil.seam.reference import ReferencePlantLink
        return lambda: ReferencePlantLink(robot, initial, rk4_step_s)
    if plant == "fmu":
        from ..fmu import FmuLink
        return lambda: FmuLink(robot, initial, plant_config=plant_config, rk4_step_s=rk4_step_s)
    raise LinkInitializationError(f"link.plant: must be one of fmu, reference, got {plant!r}")


def served_plant(node: str, plant: str, plant_config: Any = None) -> dict[str, Any]:
    """What the node (or drives) behind the bus serve, for the table header, the JSON and the
    recording: a node this link starts serves ``plant`` with ``plant_config``, so its FMU
    (path, model name, FMI version, GUID / instantiation token) is read from that plant
    config's model description; an external node's plant cannot be known from here."""
    if node == "external":
        return {"served_plant": EXTERNAL_NODE,
                "plant_note": "external node: not started by this link, which cannot know the "
                              "plant (or FMU) behind it"}
    if plant != "fmu":
        return {"served_plant": plant}
    from ..fmu import describe_plant_config
    return {"served_plant": "fmu", **describe_plant_config(plant_config)}
