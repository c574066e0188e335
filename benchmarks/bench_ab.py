"""Before/after: bench_core and bench_fmu_closed_loop of two checkouts, in alternating rounds.

    .venv/bin/python benchmarks/bench_ab.py --base-dir ../base --base-python ../base/.venv/bin/python \
        [--rounds 3] [--fmi 2.0 3.0] [--steps 20000]

Each round runs both benchmarks once in each checkout (this one, with this interpreter,
and the base, with its own), the order swapped every round so that a drift of the
machine's load falls on both sides alike. Printed per figure: the median over rounds of
each side and this / base (above 1: this checkout is slower). The base needs its own
virtual environment (an editable install of the base checkout), so that each side imports
its own code. Figures: bench_core's per-tick medians of controller.update (pid, ipid, ftc)
and its whole case 2 runs (best of --repeat 1 per round), bench_fmu_closed_loop's
closed-loop per-step medians (pid, ftc; and the plain paths) for each FMI version.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

_TICK = re.compile(r"^controller (\w+)\s+([\d.]+)\s+([\d.]+)\s*$")
_WHOLE = re.compile(r"^(pid|ipid|ftc)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s*$")


def _load() -> str:
    try:
        return f"load {os.getloadavg()[0]:.2f}"
    except OSError:
        return "load ?"


def core(root: Path, python: str) -> dict[str, float]:
    """bench_core's figures of one checkout (us per tick, s per whole run)."""
    out = subprocess.run([python, str(root / "benchmarks" / "bench_core.py"), "--repeat", "1"],
                         cwd=root, capture_output=True, text=True, timeout=900, check=True).stdout
    figs: dict[str, float] = {}
    for line in out.splitlines():
        if m := _TICK.match(line.strip()):
            figs[f"core tick {m.group(1)} [us]"] = float(m.group(2))
        elif m := _WHOLE.match(line.strip()):
            figs[f"core case2 run {m.group(1)} [s]"] = float(m.group(2))
    if not figs:
        raise SystemExit(f"bench_ab: no figures in bench_core's output of {root}:\n{out}")
    return figs


def fmu(root: Path, python: str, fmi: list[str], steps: int) -> dict[str, float]:
    """bench_fmu_closed_loop's per-step medians of one checkout (us per step)."""
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "out.json"
        subprocess.run([python, str(root / "benchmarks" / "bench_fmu_closed_loop.py"), "--rounds", "1",
                        "--no-record", "--steps", str(steps), "--fmi", *fmi, "--json", str(js)],
                       cwd=root, capture_output=True, text=True, timeout=1800, check=True)
        data = json.loads(js.read_text())
    figs: dict[str, float] = {}
    for version, d in data.items():
        for part in ("pid", "ftc", "pid_plain", "ftc_plain", "fmpy"):
            if part in d["rounds"]:
                figs[f"fmu {version} {part} [us/step]"] = statistics.median(d["rounds"][part])
    return figs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base-dir", required=True, type=Path, help="the other checkout (the 'before')")
    ap.add_argument("--base-python", required=True, help="its interpreter (its own venv)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds (1..20, default 3)")
    ap.add_argument("--fmi", nargs="+", default=["2.0", "3.0"], choices=("2.0", "3.0"))
    ap.add_argument("--steps", type=int, default=20000, help="FMU steps per run (1000..40000)")
    ap.add_argument("--skip-fmu", action="store_true", help="bench_core only")
    args = ap.parse_args(argv)
    if not 1 <= args.rounds <= 20:
        ap.error(f"--rounds: must be within 1..20, got {args.rounds}")
    if not 1000 <= args.steps <= 40000:
        ap.error(f"--steps: must be within 1000..40000, got {args.steps}")
    base = args.base_dir.resolve()
    if not (base / "benchmarks" / "bench_core.py").is_file():
        ap.error(f"--base-dir: {base} has no benchmarks/bench_core.py")
    sides = {"this": (HERE, sys.executable), "base": (base, args.base_python)}
    figs: dict[str, dict[str, list[float]]] = {"this": {}, "base": {}}
    print(f"before: {_load()}")
    for r in range(args.rounds):
        order = ("this", "base") if r % 2 == 0 else ("base", "this")
        for side in order:
            root, py = sides[side]
            got = core(root, py)
            if not args.skip_fmu:
                got |= fmu(root, py, args.fmi, args.steps)
            for k, v in got.items():
                figs[side].setdefault(k, []).append(v)
        print(f"round {r + 1}/{args.rounds} done ({_load()})", flush=True)
    print(f"after: {_load()}\n")
    print(f"{'figure (median of rounds)':<36}{'base':>10}{'this':>10}{'this/base':>11}")
    worst = 0.0
    for k in figs["base"]:
        if k not in figs["this"]:
            continue
        b, t = statistics.median(figs["base"][k]), statistics.median(figs["this"][k])
        ratio = t / b if b else float("nan")
        if "[us" in k and "fmpy" not in k:
            worst = max(worst, ratio)
        print(f"{k:<36}{b:>10.3f}{t:>10.3f}{ratio:>11.3f}")
    print(f"\nworst per-tick ratio (this/base): {worst:.3f} (aim <= 1.05)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
