"""The ``fmu`` link: any FMI 2.0 / 3.0 co-simulation FMU as a lockstep plant.

A *plant mapping* (TOML) says which FMU variables carry our signals, with units and wheel
naming made explicit (``fmu_value = scale * ours + offset`` for what we send,
``ours = scale * fmu_value + offset`` for what we read)::

    [fmu]
    path = "builtin:wmr_plant"     # or a file path, relative to this mapping file ($VARS expand)
    fmi_version = "2.0"            # optional; checked against the FMU ("builtin:" builds it)
    communication_step_s = 0.001   # optional; exchange(dt) does round(dt/step) doSteps

    [commands]                     # required: tau_left_nm, tau_right_nm (FMU inputs)
    tau_left_nm  = { variable = "tau_left_Nm" }
    tau_right_nm = "tau_right_Nm"  # a bare string is { variable = ..., scale = 1, offset = 0 }

    [measurements]                 # required: x_m, y_m, theta_rad and either v_mps+omega_radps
    x_m = { variable = "x_m" }     # or wheel_left_radps+wheel_right_radps; the missing pair is
    ...                            # derived (v = r(wl+wr)/2, omega = r(wl-wr)/(2R), wl = (v+R omega)/r)

    [plant_channels]               # optional: delta_mass_kg, delta_inertia_kgm2, v_loss_frac,
    v_loss_frac = { variable = "v_loss_frac" }    # omega_loss_frac (FMU inputs)

    [parameters]                   # optional: FMU parameter = number | "robot.<field>" |
    mass_kg = "robot.mass_kg"      # "initial.<field>" | "link.rk4_step_s" |
                                   # { value = ..., scale = ..., offset = ... }

All names are checked against the FMU's model description when the link is made, every
problem reported at once (:class:`FmuMappingError`). Value references are resolved then;
:meth:`FmuLink.exchange` calls the FMU's C functions directly on preallocated ctypes
arrays, so nothing per step is allocated that need not be. See ``configs/plants/README.md``.

Modules: :mod:`.mapping` (the mapping file), :mod:`.archive` (the FMU file and its
binary), :mod:`.variables` (mapping against the model description), :mod:`.calls` (FMI
callbacks and ctypes prototypes), :mod:`.link` (:class:`FmuLink`: lifecycle) and
:mod:`.exchange` (its per-tick path).
"""

from .archive import (FmuInfo, check_binary, describe_plant_config, fmu_description, inspect_fmu,
                      load_slave)
from .link import FmuLink
from .mapping import (
    BUILTIN_MODELS,
    BUILTIN_PREFIX,
    COMMAND_SIGNALS,
    DEFAULT_PLANT_CONFIG,
    MEASUREMENT_SIGNALS,
    PLANTS_DIR,
    SECTION_KEYS,
    FmuMappingError,
    LinkSettings,
    ParamValue,
    PlantMapping,
    Scaled,
    load_mapping,
    resolve_plant_config,
)
from .variables import MappedVariables, lookup_variables

__all__ = [
    "BUILTIN_MODELS", "BUILTIN_PREFIX", "COMMAND_SIGNALS", "DEFAULT_PLANT_CONFIG",
    "MEASUREMENT_SIGNALS", "PLANTS_DIR", "SECTION_KEYS", "FmuInfo", "FmuLink",
    "describe_plant_config", "fmu_description",
    "FmuMappingError", "LinkSettings", "MappedVariables", "ParamValue", "PlantMapping",
    "Scaled", "check_binary", "inspect_fmu", "load_mapping", "load_slave",
    "lookup_variables", "resolve_plant_config",
]
