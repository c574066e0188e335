import os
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
def shared_dir(tmp_path_factory):
    """A folder every xdist worker of this session sees (the session's own without xdist)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def computed_once(shared_dir: Path, name: str, compute):
    """``compute()`` once per test session, whichever xdist worker asks first; the others
    wait for it (a file lock) and read its pickled result."""
    import fcntl
    import pickle

    done = shared_dir / f"{name}.pickle"
    with open(shared_dir / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if done.is_file():
            return pickle.loads(done.read_bytes())
        value = compute()
        tmp = done.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(value))
        tmp.replace(done)
        return value


@pytest.fixture(scope="session")
def case2_runs(case2, shared_dir):
    """pid, ipid and ftc on case 2 (reference plant), recorded; computed once per session."""
    def compute():
        from wmr_hil.run.runner import run_scenario
        rec = shared_dir / "case2_rec"
        rec.mkdir()
        runs = {n: run_scenario(case2, n, "reference", record_dir=rec) for n in ("pid", "ipid", "ftc")}
        for r in runs.values():
            r.extra["record_dir"] = rec
        return runs
    return computed_once(shared_dir, "case2_runs", compute)
