"""The campaign file: what to run, validated like every other config.

::

    [campaign]
    name = "observer_sweep"
    scenarios = ["case2"]                  # packaged names, or paths relative to this file
    controllers = ["pid", "ipid", "ftc"]
    plants = ["reference"]                 # any link: reference, fmu, can, zenoh, ...
    repeats = 1                            # each variant N times, seed + 0 .. N-1
    metrics = ["rmse_position_after_fault_m", "detection_delay_s"]   # default: all

    [set]                                  # every run
    duration_s = 12.0

    [grid]                                 # the cartesian product of these
    "faults[1].value" = [0.1, 0.2, 0.3]
    "faults[0].start_s, faults[1].start_s" = [6.0, 8.0]   # one axis, several fields
    "gains.k_fo" = [100.0, 200.0]          # a field of the run's controller
    seed = [1, 2, 3]

    [sample]                               # n seeded random points (crossed with the grid)
    n = 20
    seed = 7
    [sample.params]
    "faults[1].value" = { uniform = [0.05, 0.4] }   # uniform, loguniform, integers, choice

    [plant_options.fmu]
    plant_config = "wmr_plant_fmi3"

    [report]
    fault_size = "faults[1].value"
    success_map = ["faults[1].value", "faults[1].start_s"]
    success_metric = "rmse_position_after_fault_m"
    success_max = 0.02

Every problem is reported at once (:class:`~wmr_hil.exceptions.ConfigError`), naming the
field, the value and what was expected.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from wmr_hil.config.scenario import ControllerModel
from wmr_hil.campaign.paths import parse_path

#: strict: a count is a TOML integer, not a string ("3") nor a float (3.0)
_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, populate_by_name=True,
                     strict=True)
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
#: the prefix of a target that is a field of the run's controller (controllers.toml)
GAINS = "gains"


class CampaignSection(BaseModel):
    model_config = _STRICT
    name: str
    description: str = ""
    scenarios: Annotated[list[str], Field(min_length=1)]
    controllers: Annotated[list[str], Field(min_length=1)]
    plants: Annotated[list[str], Field(min_length=1)] = ["reference"]
    repeats: Annotated[int, Field(ge=1, le=100_000)] = 1
    #: run metrics to keep in the rows (default: every scalar the run reports)
    metrics: list[str] | None = None
    #: robot / controllers files for every scenario (default: as each scenario finds them)
    robot: str | None = None
    controllers_file: str | None = None
    #: results format: parquet part files (pyarrow) or one CSV file
    format: Literal["parquet", "csv"] = "parquet"
    #: an embedded cluster retries a run whose worker died this many times, then records it
    #: as crashed (dask's distributed.scheduler.allowed-failures); an external cluster
    #: uses its scheduler's own setting
    allowed_failures: Annotated[int, Field(ge=0, le=10)] = 1
    #: keep one plant instance per worker and reset it between runs (plants that can:
    #: the FMU link); false makes a new one for every run
    reuse_instances: bool = True
    #: a campaign of more runs than this is refused (counted, not enumerated)
    max_runs: Annotated[int, Field(ge=1, le=10**9)] = 100_000
    #: a run's wall-time limit: run_timeout_factor x its scenario's duration_s +
    #: run_timeout_margin_s; a run over it is stopped (zero torque) and its row says timeout
    run_timeout_factor: Annotated[float, Field(gt=0, le=1e6)] = 10.0
    run_timeout_margin_s: Annotated[float, Field(ge=0, le=86_400)] = 60.0
    #: a task still running this long past its runs' limits did not stop itself (a hang in
    #: a plant's own code): it is cancelled and its worker restarted [s]
    run_timeout_grace_s: Annotated[float, Field(ge=0, le=86_400)] = 30.0
    #: runs wait while no worker is connected, or none runs a task, at most this long [s];
    #: then the campaign ends (exit 1, every finished row kept: --resume goes on)
    idle_timeout_s: Annotated[float, Field(gt=0, le=86_400)] = 120.0
    #: the embedded cluster's workers must have joined within this [s]
    worker_start_timeout_s: Annotated[float, Field(gt=0, le=3600)] = 60.0
    #: runs are sent in batches of about this much measured run time per task [s]
    #: (one scheduler round trip per batch instead of per run); 0: one run per task
    batch_target_s: Annotated[float, Field(ge=0, le=3600)] = 2.0

    @model_validator(mode="after")
    def _names(self) -> "CampaignSection":
        problems = []
        if not NAME_RE.match(self.name):
            problems.append(f"must be 1-64 letters, digits, '_', '-' or '.', starting with a "
                            f"letter or digit (it names the results folder), got {self.name!r}")
        if problems:
            raise ValueError("; ".join(problems))
        return self


class Distribution(BaseModel):
    """Exactly one of: ``uniform = [lo, hi]``, ``loguniform = [lo, hi]`` (lo > 0),
    ``integers = [lo, hi]`` (both included), ``choice = [a, b, ...]``."""

    model_config = _STRICT
    uniform: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    loguniform: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    integers: Annotated[list[int], Field(min_length=2, max_length=2)] | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _one(self) -> "Distribution":
        given = [k for k in ("uniform", "loguniform", "integers", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform = [lo, hi], loguniform = [lo, hi], "
                             f"integers = [lo, hi], choice = [...]; got {', '.join(given) or 'none'}")
        lo_hi = self.uniform or self.loguniform or self.integers
        if lo_hi is not None and not lo_hi[0] <= lo_hi[1]:
            raise ValueError(f"{given[0]}: must be [lo, hi] with lo <= hi, got {lo_hi}")
        if self.loguniform is not None and self.loguniform[0] <= 0:
            raise ValueError(f"loguniform: lo must be > 0, got {self.loguniform}")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in ("uniform", "loguniform", "integers", "choice") if getattr(self, k) is not None)


class SampleSection(BaseModel):
    model_config = _STRICT
    n: Annotated[int, Field(ge=1, le=1_000_000)]
    seed: int
    params: Annotated[dict[str, Distribution], Field(min_length=1)]


class ReportSection(BaseModel):
    model_config = _STRICT
    #: the swept field plotted as "fault size" (default: the first swept number)
    fault_size: str | None = None
    #: the two swept fields of the success map (default: the first two swept numbers)
    success_map: Annotated[list[str], Field(min_length=2, max_length=2)] | None = None
    #: a run succeeds when it completed and success_metric <= success_max (no bound:
    #: completing is success)
    success_metric: str = "rmse_position_after_fault_m"
    success_max: Annotated[float, Field(gt=0)] | None = None


class CampaignFile(BaseModel):
    model_config = _STRICT
    campaign: CampaignSection
    fixed: dict[str, Any] = Field(default_factory=dict, alias="set")
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] = Field(default_factory=dict)
    sample: SampleSection | None = None
    plant_options: dict[str, dict[str, Any]] = Field(default_factory=dict)
    report: ReportSection = ReportSection()


class Target:
    """What one key of ``[set]``, ``[grid]`` or ``[sample.params]`` sets: one or more
    scenario paths (``faults[0].value``) or controller fields (``gains.k_fo``)."""

    def __init__(self, key: str):
        self.key = key
        self.fields: list[str] = []  # normalised, as row columns
        self.scenario: list[tuple[str, tuple]] = []
        self.gains: list[str] = []
        problems = []
        for text in (t.strip() for t in key.split(",")):
            try:
                parts = parse_path(text)
            except ValueError as exc:
                problems.append(str(exc))
                continue
            if parts[0] == GAINS:
                if len(parts) != 2 or not isinstance(parts[1], str):
                    problems.append(f"{text!r}: a controller field is gains.<field>, e.g. gains.k_fo")
                elif parts[1] not in ControllerModel.model_fields:
                    problems.append(f"{text!r}: controllers have no field '{parts[1]}'; their fields are: "
                                    f"{', '.join(ControllerModel.model_fields)}")
                else:
                    self.gains.append(parts[1])
                    self.fields.append(f"{GAINS}.{parts[1]}")
                continue
            if parts[0] in ("controller", "plant", "scenario"):
                problems.append(f"{text!r}: {parts[0]}s are listed in [campaign] {parts[0]}s = [...], "
                                "not swept as fields")
                continue
            from wmr_hil.campaign.paths import format_path
            self.scenario.append((format_path(parts), parts))
            self.fields.append(format_path(parts))
        if len(set(self.fields)) != len(self.fields):
            problems.append(f"{key!r}: names a field twice")
        self.problems = problems


def load_campaign_file(raw: dict[str, Any]) -> tuple[CampaignFile | None, list[str]]:
    """Validate the file's shape: the model and every problem. A bad entry is reported
    and left out, so that the rest of the file is still checked (None: nothing usable)."""
    import copy

    from wmr_hil.config.scenario import _problems

    problems: list[str] = []
    data = copy.deepcopy(raw)
    for _ in range(8):
        try:
            return CampaignFile.model_validate(data), problems
        except ValidationError as exc:
            found = [q.replace("Value error, ", "") for q in _problems(exc)]
            problems += [q.replace("fixed.", "set.", 1) if q.startswith("fixed.") else q
                         for q in found if q not in problems]
            pruned = False
            for e in exc.errors():
                loc = e["loc"]
                top = "set" if loc and loc[0] == "fixed" else loc[0] if loc else None
                sec = data.get(top) if top is not None else None
                if len(loc) >= 2 and isinstance(sec, dict) and loc[1] in sec and e["type"] != "missing":
                    # the bad entry goes (a sample param: its own entry)
                    if loc[1] == "params" and len(loc) >= 3 and isinstance(sec["params"], dict):
                        sec["params"].pop(loc[2], None)
                        if not sec["params"]:
                            data.pop(top, None)
                    else:
                        sec.pop(loc[1])
                    pruned = True
                elif top in data and top != "campaign":
                    data.pop(top)
                    pruned = True
            if not pruned:
                return None, problems
    return None, problems
