"""Campaign throughput: runs per minute on dask with 1 and 2 workers, beside the same runs
in a plain sequential loop in this process, measured in the same run; and an FMU
instance kept per worker against a new instance per run.

A fixed slice of configs/campaigns/observer_sweep.toml (the first ``--runs`` variants:
pid, ipid and ftc over the first fault sizes, 14 s of scenario each), on the reference
plant and on the project's FMU. For each plant:

- ``sequential``: ``run_variant`` in a loop here (the baseline: no dask, no results folder);
- ``1 worker`` / ``2 workers``: ``run_campaign`` on an embedded LocalCluster, rows written
  to a results folder as in real use. ``runs/min`` counts from the first submission to
  the last row (the cluster's start is shown apart; it is paid once per campaign);
- per-run overhead at 1 worker: (campaign time per run - the run's own time in its
  worker) / the run's own time, and against the sequential loop's time per run.
  Aims (issue 22): 2 workers >= 1.85x the sequential loop, overhead <= 3 %.

Scheduler cost per task: no-op tasks on the same embedded cluster (1 worker), submitted
as the campaign submits its batches (two in flight); the time per task is what one
scheduler round trip costs. From it and the measured run time and batch size, the
extrapolation to 16 and 64 workers: the scheduler, one thread, keeps up while
W x cost_per_task < batch x run_time; beyond, throughput is capped at
batch x run_time / cost_per_task workers' worth.

FMU reuse: the slice on the FMU in a sequential loop twice, one kept instance reset
between runs against a new instance (archive extracted, library loaded, instantiated) for
every run; per-run time and link set-up time.

    .venv/bin/python benchmarks/bench_campaign.py [--runs 18] [--rounds 3]

Bounded: --rounds (3) alternating rounds of the three modes over --runs (18) runs on each
plant, then 3 x 2 FMU loops; about 3 minutes on an idle 2-core machine, more when it is
loaded. The machine's load is printed before and after.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wmr_hil.campaign.execute import run_campaign  # noqa: E402
from wmr_hil.campaign.store import read_rows  # noqa: E402
from wmr_hil.campaign.task import TIMING_COLUMNS, LinkPool, run_variant  # noqa: E402
from wmr_hil.campaign.variants import load_campaign  # noqa: E402

SWEEP = ROOT / "configs" / "campaigns" / "observer_sweep.toml"


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().strip()
    except OSError:
        return "?"


def campaign_for(plant: str, runs: int, tmp: Path):
    """observer_sweep on ``plant``, cut to its first ``runs`` variants."""
    text = SWEEP.read_text().replace('plants = ["reference"]', f'plants = ["{plant}"]').replace(
        '"scenarios/observer_sweep_base.toml"', f'"{SWEEP.parent / "scenarios" / "observer_sweep_base.toml"}"')
    p = tmp / f"sweep_{plant}.toml"
    p.write_text(text)
    c = load_campaign(p)
    c.variants = c.variants[:runs]
    return c


def sequential(c, reuse: bool = True) -> tuple[float, list[dict]]:
    pool = LinkPool(reuse=reuse)
    t0 = time.perf_counter()
    rows = [run_variant(v, pool) for v in c.variants]
    dt = time.perf_counter() - t0
    pool.close()
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows if r["status"] != "ok"]
    return dt, rows


def on_cluster(c, workers: int, tmp: Path) -> tuple[object, list[dict]]:
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp / f"{c.variants[0]['plant']}_{workers}w"
    o = run_campaign(c, out, workers=workers, progress=False, dashboard=False,
                     stream=open("/dev/null", "w"))
    rows = read_rows(out)
    assert o.complete and len(rows) == len(c.variants) and all(r["status"] == "ok" for r in rows)
    return o, rows


def extrapolate(cost_s: float, run_s: float, batches: list[float]) -> str:
    """Workers' worth of throughput the one-threaded scheduler allows, per batch size."""
    lines = []
    for w in (2, 16, 64):
        for b in dict.fromkeys(batches):
            u = w * cost_s / (b * run_s)  # the scheduler's busy fraction
            eff = min(w, b * run_s / cost_s)
            lines.append(f"  {w:>2} workers, {b:>4.1f} run(s) per task: scheduler busy {min(u, 1) * 100:5.1f} % "
                         f"-> at most {eff:5.1f} workers' worth ({eff / w * 100:5.1f} % of linear)")
    return "\n".join(lines)


def _noop(i):
    return i


def scheduler_cost(c, n: int = 200) -> float:
    """Median per-task time [s] of no-op tasks on an embedded 1-worker cluster with the
    campaign's settings, two in flight as the campaign keeps them."""
    from distributed import wait

    from wmr_hil.campaign.execute import _start_cluster

    cluster, client = _start_cluster(c, 1, None, False, 1)
    try:
        client.wait_for_workers(1, timeout=60)
        client.gather(client.map(_noop, range(10), pure=False))  # warm
        per = []
        for _ in range(3):
            t0 = time.perf_counter()
            futs = []
            for i in range(n):
                futs.append(client.submit(_noop, i, pure=False))
                if len(futs) >= 2:
                    wait(futs[:1])
                    futs = futs[1:]
            wait(futs)
            per.append((time.perf_counter() - t0) / n)
        return statistics.median(per)
    finally:
        client.close()
        cluster.close()


def instance_cost(c, reuse: bool, times: int) -> float:
    """Median time to get a started FMU link and shut it down again [s]: make (extract,
    load, instantiate) or re-arm, start (reset, parameters, initialise), shutdown."""
    from wmr_hil.campaign.variants import build_scenario

    sc = build_scenario(c.variants[0])
    pool = LinkPool(reuse=reuse)
    out = []
    for _ in range(times):
        t0 = time.perf_counter()
        link = pool.factory("fmu", robot=sc.robot, initial=sc.initial, dt_s=sc.dt_s,
                            rk4_step_s=sc.rk4_step_s)
        link.start()
        link.shutdown()
        out.append(time.perf_counter() - t0)
    pool.close()
    return statistics.median(out[1:] if reuse else out)


def fmu_reuse(c, n: int, rounds: int = 3) -> None:
    """Kept-and-reset against new-per-run, in alternating rounds (host noise falls on both)."""
    per = {False: [], True: []}
    rows = {}
    for _ in range(rounds):
        for reuse in (False, True):
            t, rows[reuse] = sequential(c, reuse=reuse)
            per[reuse].append(t / n)
    skip = TIMING_COLUMNS  # when, where, how long: all else must be equal
    same = all({k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}
               for a, b in zip(rows[False], rows[True]))
    new, kept = statistics.median(per[False]) * 1e3, statistics.median(per[True]) * 1e3
    i_new, i_kept = instance_cost(c, False, 15) * 1e3, instance_cost(c, True, 16) * 1e3
    print(f"\nFMU instance per run ({rounds} alternating rounds of {n} runs, median):")
    print(f"  whole run: new instance {new:.1f} ms, kept and reset {kept:.1f} ms "
          f"(difference {new - kept:+.1f} ms, {(new - kept) / new * 100:+.1f} %); rows identical: {same}")
    print(f"  the instance alone (make or re-arm + start + shutdown, median of 15): new {i_new:.2f} ms, "
          f"kept and reset {i_kept:.3f} ms -> {i_new / i_kept:.0f}x; saves {i_new - i_kept:.2f} ms per run "
          f"= {(i_new - i_kept) / new * 100:.1f} % of a 14 s run, "
          f"{(i_new - i_kept) / (new * 3 / 14) * 100:.1f} % of a 3 s (smoke) run")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=18, help="variants of observer_sweep (3 to 60)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of each mode (1 to 5)")
    args = ap.parse_args()
    n = max(3, min(60, args.runs))
    rounds = max(1, min(5, args.rounds))
    print(f"load before: {loadavg()}")
    results = []
    tasks: dict = {}
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as d:
        tmp = Path(d)
        for plant in ("reference", "fmu"):
            c = campaign_for(plant, n, tmp)
            run_variant(c.variants[0], LinkPool())  # warm-up: imports, the FMU build cache
            got: dict[str, list] = {}
            for r in range(rounds):  # alternating, so the host's load falls on every mode
                t_seq, rows = sequential(c)
                got.setdefault("sequential", []).append(
                    (t_seq, None, t_seq, statistics.fmean(x["wall_s"] for x in rows),
                     statistics.fmean(x["cpu_s"] for x in rows)))
                for w in (1, 2):
                    o, rows = on_cluster(c, w, tmp / f"r{r}")
                    got.setdefault(f"{w} worker{'s' if w > 1 else ''}", []).append(
                        (o.elapsed_s, o.cluster_start_s, o.running_s,
                         statistics.fmean(x["wall_s"] for x in rows), statistics.fmean(x["cpu_s"] for x in rows)))
                    tasks.setdefault(plant, {}).setdefault(w, []).append(o.tasks)
            for mode, vals in got.items():  # the round with the median running time
                total, start, running, own, cpu = sorted(vals, key=lambda v: v[2])[len(vals) // 2]
                results.append((plant, mode, n, total, start, running, own, cpu))
        print(f"\nobserver_sweep, first {n} runs (14 s of scenario each), the median of {rounds} "
              "alternating rounds; runs/min from the first submission to the last row\n")
        print(f"{'plant':<10} {'mode':<11} {'runs':>4} {'total [s]':>9} {'cluster [s]':>11} "
              f"{'running [s]':>11} {'runs/min':>8} {'x seq':>6} {'own run [ms]':>12} {'cpu [ms]':>8} {'overhead/run':>13}")
        base = {}
        aims = []
        run_s: dict = {}
        cpu_seq = {}
        for plant, mode, runs, total, start, running, own, cpu in results:
            rate = runs / running * 60
            if mode == "sequential":
                base[plant] = rate
            per = running / runs
            over = "" if mode != "1 worker" else f"{(per - own) / own * 100:+.1f} % ({(per - own) * 1e3:+.0f} ms)"
            print(f"{plant:<10} {mode:<11} {runs:>4} {total:>9.2f} {'-' if start is None else f'{start:.2f}':>11} "
                  f"{running:>11.2f} {rate:>8.1f} {rate / base[plant]:>6.2f} {own * 1e3:>12.1f} {cpu * 1e3:>8.1f} "
                  f"{over:>13}")
            if mode == "sequential":
                cpu_seq[plant] = cpu
            else:
                aims.append(f"{plant}: {mode}: a run's CPU time in its worker process (the run and the "
                            f"worker's own threads meanwhile) {(cpu - cpu_seq[plant]) / cpu_seq[plant] * 100:+.1f} % "
                            f"against the sequential loop's (a measure the host's load does not stretch)")
            if mode == "2 workers":
                x = rate / base[plant]
                aims.append(f"{plant}: 2 workers {x:.2f}x the sequential loop (aim >= 1.85x: "
                            f"{'met' if x >= 1.85 else 'missed'}); tasks for {runs} runs: "
                            f"{tasks[plant][2]} (1 worker: {tasks[plant][1]})")
            if mode == "1 worker":
                seq_per = runs / base[plant] * 60 / runs
                o1, o2 = (per - own) / own * 100, (per - seq_per) / seq_per * 100
                aims.append(f"{plant}: per-run overhead at 1 worker {o1:+.1f} % of the run's own time in "
                            f"its worker, {o2:+.1f} % against the sequential loop's run (aim <= 3 %: "
                            f"{'met' if max(o1, o2) <= 3 else 'missed'})")
                run_s[plant] = seq_per
        print("\n" + "\n".join(aims))
        cost = scheduler_cost(campaign_for("reference", n, tmp))
        rs = run_s["reference"]
        batch = n / statistics.median(tasks["reference"][2])
        print(f"\nscheduler cost per task (no-op tasks, 1 worker, two in flight, median of 3 x 200): "
              f"{cost * 1e3:.2f} ms; a run here {rs * 1e3:.0f} ms; this slice's tasks carried {batch:.1f} "
              f"runs on average (a long campaign's: up to batch_target_s / run time = "
              f"{min(64, round(2.0 / rs))}); extrapolated:")
        print(extrapolate(cost, rs, [1.0, batch, float(min(64, max(1, round(2.0 / rs))))]))
        c = campaign_for("fmu", n, tmp)
        fmu_reuse(c, n, rounds)
    print(f"\nload after: {loadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
