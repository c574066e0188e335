"""Every command of README.md's command block, run as written on small inputs, so no
documented command can end in a traceback.

How a README line becomes commands (and nothing else is changed):
- the ``# comment`` is dropped; ``A | B`` between two commands runs both;
- an optional ``[...]`` is taken (its options run too), a choice ``a|b|c`` runs its first;
- the command runs in a scratch folder holding ``configs/`` as the repository has it, except
  that ``configs/scenarios`` holds short copies (1 s, faults from 0.5 s) of the scenarios the
  block names (case1, case2, case2_lidar): ``configs/scenarios/*.toml`` is what a shell
  expands there, and the name ``case2`` is that short file;
- the placeholders are made real: ``my_plant.toml`` (a copy of the FMI 3.0 mapping),
  ``my_bench.toml`` (the simulated CiA 402 bench), ``tcp://HOST:8786`` (a dask scheduler on
  127.0.0.1 started here), ``DIR``; the campaigns ``smoke`` and ``observer_sweep`` are
  two-run copies of smoke; ``--duration 10`` on the wall clock is 0.5 s; the detection-delay
  study runs one size on the short case 2.

Each command must exit 0 with no traceback on stderr."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SHORT = ("case1", "case2", "case2_lidar")


def readme_command_lines(text: str) -> list[str]:
    """The lines of the first ``sh`` block after the ``## Commands`` heading."""
    body = text.split("\n## Commands", 1)[1]
    block = body.split("```sh\n", 1)[1].split("\n```", 1)[0]
    return [ln for ln in block.splitlines() if ln.strip()]


def expand(line: str) -> list[str]:
    """A README line -> the command lines it documents (see the module docstring)."""
    line = re.sub(r"\s+#\s.*$", "", line).strip()
    while "[" in line:  # innermost optional group first
        line = re.sub(r"\[([^\[\]]*)\]", r"\1", line)
    out = []
    for cmd in line.split(" | "):
        cmd = re.sub(r"(\S+)", lambda m: m.group(1).split("|")[0] if "|" in m.group(1) else m.group(1),
                     cmd)
        out.append(cmd.strip())
    return out


def shorten(text: str) -> str:
    """A scenario's text, 1 s long: evaluation from 0.2 s, faults from 0.5 s."""
    text = re.sub(r"(?m)^duration_s\s*=.*$", "duration_s = 1.0", text)
    sections = re.split(r"(?m)^(\[\[?[^\]]+\]\]?)\s*$", text)
    out = [sections[0]]
    for head, body in zip(sections[1::2], sections[2::2]):
        if head == "[evaluation]":
            body = re.sub(r"(?m)^start_s\s*=.*$", "start_s = 0.2", body)
        elif head == "[[faults]]":
            body = re.sub(r"(?m)^start_s\s*=.*$", "start_s = 0.5", body)
            body = re.sub(r"(?m)^end_s\s*=.*$", "end_s = 0.9", body)
        out += [head, body]
    return "".join(out)


def tiny_campaign(name: str) -> str:
    text = (ROOT / "configs/campaigns/smoke.toml").read_text(encoding="utf-8")
    text = re.sub(r'(?m)^name = "smoke"', f'name = "{name}"', text)
    text = re.sub(r"= \[1\.5, 2\.0\]", "= [1.5]", text)
    return re.sub(r"(?m)^n = \d+", "n = 1", text)


def scratch(tmp: Path) -> None:
    cfg = tmp / "configs"
    cfg.mkdir()
    for p in (ROOT / "configs").glob("*.toml"):
        shutil.copy(p, cfg / p.name)
    for d in ("plants", "can", "zenoh"):
        shutil.copytree(ROOT / "configs" / d, cfg / d)
    (cfg / "scenarios").mkdir()
    for n in SHORT:
        src = (ROOT / "configs/scenarios" / f"{n}.toml").read_text(encoding="utf-8")
        (cfg / "scenarios" / f"{n}.toml").write_text(shorten(src), encoding="utf-8")
    camp = tmp / "campaigns"
    shutil.copytree(ROOT / "configs/campaigns/scenarios", camp / "scenarios")
    for n in ("smoke", "observer_sweep"):
        (camp / f"{n}.toml").write_text(tiny_campaign(n), encoding="utf-8")
    shutil.copy(ROOT / "configs/plants/wmr_plant_fmi3.toml", tmp / "my_plant.toml")
    bench = (ROOT / "configs/can/cia402.toml").read_text(encoding="utf-8")
    (tmp / "my_bench.toml").write_text(bench.replace('"drives/', '"configs/can/drives/'),
                                       encoding="utf-8")


def argv_of(cmd: str, tmp: Path, scheduler: str) -> list[str]:
    words = shlex.split(cmd)
    exe = Path(sys.executable).parent / "wmr-hil"
    head = [str(exe)] if exe.exists() else [sys.executable, "-m", "wmr_hil.cli"]
    out: list[str] = []
    for i, w in enumerate(words):
        prev = words[i - 1] if i else ""
        if i == 0 and w == "wmr-hil":
            out += head
        elif i == 0 and w == "python":
            out.append(sys.executable)
        elif "*" in w:
            out += sorted(str(p.relative_to(tmp)) for p in tmp.glob(w))
        elif w == "case2" and prev in ("compare", "run"):
            out.append("configs/scenarios/case2.toml")
        elif w in ("smoke", "observer_sweep") and prev == "campaign":
            out.append(f"campaigns/{w}.toml")
        elif w.startswith("tcp://HOST"):
            out.append(scheduler)
        elif prev == "--duration":
            out.append("0.5")
        else:
            out.append(w)
    if words[:3] == ["python", "-m", "wmr_hil.cli.studies"]:
        out += ["--scenario", "configs/scenarios/case2.toml", "--sizes", "0.3"]
    return out


def test_expand_takes_options_and_first_choices():
    assert expand("wmr-hil run x.toml [--record runs/ [--format csv|mcap|both]]  # c") == \
        ["wmr-hil run x.toml --record runs/ --format csv"]
    assert expand("wmr-hil bridge can --help | wmr-hil bridge zenoh --help") == \
        ["wmr-hil bridge can --help", "wmr-hil bridge zenoh --help"]
    short = shorten((ROOT / "configs/scenarios/case2.toml").read_text(encoding="utf-8"))
    import tomllib
    doc = tomllib.loads(short)
    assert doc["duration_s"] == 1.0 and doc["evaluation"]["start_s"] == 0.2
    assert [f["start_s"] for f in doc["faults"]] == [0.5, 0.5]


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_every_readme_command_runs(tmp_path):
    from distributed import LocalCluster

    lines = readme_command_lines(README.read_text(encoding="utf-8"))
    assert len(lines) >= 20, lines
    scratch(tmp_path)
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    failures = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                      host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      scheduler_kwargs={"dashboard": False}) as cluster:
        for line in lines:
            for cmd in expand(line):
                argv = argv_of(cmd, tmp_path, cluster.scheduler_address)
                t0 = time.monotonic()
                p = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                                   timeout=240)
                print(f"{time.monotonic() - t0:6.1f} s  {cmd}")
                # on the wall clock a loaded host may be too slow for 1 kHz: the run checks,
                # stops at zero torque and says so (exit 1), which is what it must do
                too_slow = ("--realtime" in argv and p.returncode == 1
                            and "host too slow for the period" in p.stderr)
                if (p.returncode != 0 and not too_slow) or "Traceback" in p.stderr:
                    failures.append(f"{cmd}\n  as {shlex.join(argv[1:])}\n  exit {p.returncode}\n"
                                    f"{p.stdout[-800:]}\n{p.stderr[-2000:]}")
    assert not failures, "\n\n".join(failures)
