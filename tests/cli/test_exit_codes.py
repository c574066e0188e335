"""The exit-code mechanism: one bad-input base (exit 2), every other stop exit 1."""

import pytest

from wmr_hil.cli import main as cli
from wmr_hil.exceptions import (BadInputError, ConfigError, LinkConfigError,
                                LinkInitializationError, LinkOperationError, RunStopped)


@pytest.mark.parametrize("exc, code", [
    (ConfigError("robot.mass_kg: must be > 0, got -1"), 2),
    (LinkConfigError("fmu.path: 'x.fmu' is not an FMU"), 2),
    (BadInputError("--duration: must be > 0, got -1"), 2),
    (LinkInitializationError("can: no heartbeat"), 1),
    (LinkOperationError("can: bus-off", t_s=1.0), 1),
    (RunStopped("stopped by SIGTERM", t_s=2.0), 1),
])
def test_main_maps_the_family_to_exit_codes(monkeypatch, capsys, exc, code):
    def boom(args):
        raise exc
    monkeypatch.setattr(cli, "cmd_scenarios", boom)
    assert cli.main(["scenarios"]) == code
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(exc) in err and "Traceback" not in err


def test_link_config_error_is_still_a_link_initialization_error():
    assert issubclass(LinkConfigError, LinkInitializationError)
    assert issubclass(ConfigError, BadInputError) and issubclass(ConfigError, ValueError)
