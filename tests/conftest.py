import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
SCENARIOS = CONFIGS / "scenarios"

# Test modules that share helpers import each other by name (test_can_link, test_zenoh_link,
# test_drives_link, ...; pytest's default "prepend" import mode keeps basenames unique): every
# test folder is on sys.path, so that holds whichever folder or file is run, and in any order.
for _folder in sorted({p.parent for p in (ROOT / "tests").rglob("test_*.py")}):
    if str(_folder) not in sys.path:
        sys.path.append(str(_folder))

#: the time limit of a slow-tier test that sets none of its own (pyproject.toml's `timeout`,
#: 120 s, is the default tier's); a test that needs more says so with @pytest.mark.timeout(N)
SLOW_TIMEOUT_S = 600


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("slow") is not None and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))


@pytest.fixture(scope="session")
def case1():
    from wmr_hil.config.scenario import load_scenario
    return load_scenario(SCENARIOS / "case1.toml")


@pytest.fixture(scope="session")
def case2():
    from wmr_hil.config.scenario import load_scenario
    return load_scenario(SCENARIOS / "case2.toml")


def run_cli(*args: str):
    """Run the console entry point in-process; returns (exit code, stdout, stderr)."""
    import contextlib
    import io

    from wmr_hil.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse errors
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="session")
def case2_runs(case2, tmp_path_factory):
    """pid, ipid and ftc on case 2 (reference plant), recorded."""
    from wmr_hil.run.runner import run_scenario
    rec = tmp_path_factory.mktemp("case2_rec")
    runs = {n: run_scenario(case2, n, "reference", record_dir=rec) for n in ("pid", "ipid", "ftc")}
    for r in runs.values():
        r.extra["record_dir"] = rec
    return runs
