import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
SCENARIOS = CONFIGS / "scenarios"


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
