"""The paper's figure set, drawn from recordings with matplotlib (one PNG each), for a
control engineer to read at a glance. Every time plot marks the evaluation start (grey),
the fault onset (black, dotted) and each controller's detection (its colour, dashed).

- ``*_trajectory.png``: left, all paths on the reference (drawn on top, black dashed),
  start and onset marked on each path; right, a zoom on the reference around the fault
  (onset to onset + 2 s), scaled to the controllers' errors there, so they come apart
- ``*_errors.png``: |x|, |y| and |heading| errors and the position error, on log scales from
  the evaluation start (the initial transient, metres, would flatten the after-fault
  differences, micrometres to millimetres, into flat lines)
- ``*_commands.png``: the velocity commands v and omega (Fig. 6, 10)
- ``*_torques.png``: each wheel's torque, commanded (solid) and applied after actuator and
  bus faults (dotted)
- ``*_fault_estimates.png``: the observer's estimates against the injected faults and the
  estimation error (log), only when a recording has an observer and an injected fault
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wmr_hil.config.inputs import path_inside, safe_name
from wmr_hil.run.recording import load_recording

#: line styles cycled with the colours, so controllers stay apart in grey print too
STYLES = ("-", "--", "-.", ":")
FLOOR = 1e-12  # log scale: an exact zero is drawn at the floor


def _label(meta: dict, path: Path) -> str:
    c = meta.get("controller", {}).get("name")
    p = meta.get("plant", {}).get("link")
    return f"{c} ({p})" if c else path.stem


def _eval_start(meta: dict) -> float:
    ev = meta.get("scenario", {}).get("evaluation") or {}
    return float(ev.get("start_s", 0.0) or 0.0)


def _onset(meta: dict) -> float | None:
    obs = (meta.get("result") or {}).get("observer") or {}
    if obs.get("fault_onset_s") is not None:
        return float(obs["fault_onset_s"])
    starts = [f.get("start_s", 0.0) for f in meta.get("scenario", {}).get("faults") or []]
    return float(min(starts)) if starts else None


def _detection(meta: dict) -> float | None:
    obs = (meta.get("result") or {}).get("observer") or {}
    d = obs.get("fault_detection_time_s")
    return float(d) if d is not None else None


def _true(c: dict, name: str) -> np.ndarray:
    """The true pose's column (what the metrics score), else the measured one."""
    true, measured = {"x": ("x_true_m", "x_m"), "y": ("y_true_m", "y_m"),
                      "theta": ("theta_true_rad", "theta_rad")}[name]
    return c[true] if true in c else c[measured]


def mark_times(ax, runs: list, eval_start_s: float | None, onset_s: float | None,
               colors: list | None = None, legend: bool = True) -> None:
    """The evaluation start, the fault onset and each run's detection, as vertical lines."""
    if eval_start_s is not None:
        ax.axvline(eval_start_s, color="0.6", lw=1.0, label=f"evaluation start {eval_start_s:g} s")
    if onset_s is not None:
        ax.axvline(onset_s, color="k", ls=":", lw=1.0, label=f"fault onset {onset_s:g} s")
    for k, (label, meta, _) in enumerate(runs):
        d = _detection(meta)
        if d is not None:
            ax.axvline(d, color=(colors or [None] * len(runs))[k], ls="--", lw=0.8, alpha=0.8,
                       label=f"detected by {label.split(' ')[0]} at {d:.3f} s")


def position_error_panel(ax, runs: list, eval_start_s: float, onset_s: float | None,
                         colors: list | None = None) -> None:
    """|position error| of each run (label, meta, columns) from ``eval_start_s`` on, log y;
    the true pose where the recording has it (what the metrics score)."""
    for k, (label, _, c) in enumerate(runs):
        t = c["t_s"]
        keep = t >= eval_start_s
        e = np.hypot(c["ref_x_m"][keep] - _true(c, "x")[keep], c["ref_y_m"][keep] - _true(c, "y")[keep])
        ax.plot(t[keep], np.maximum(e, FLOOR), label=label, ls=STYLES[k % len(STYLES)],
                color=colors[k] if colors else None, lw=1.0)
    if onset_s is not None and onset_s >= eval_start_s:
        ax.axvline(onset_s, color="k", ls=":", lw=1.0, label=f"fault onset {onset_s:g} s")
    for k, (label, meta, _) in enumerate(runs):
        d = _detection(meta)
        if d is not None and d >= eval_start_s:
            ax.axvline(d, color=colors[k] if colors else "C3", ls="--", lw=0.8,
                       label=f"detected by {label.split(' ')[0]} at {d:.3f} s")
    ax.set_yscale("log")
    t_end = max((float(c["t_s"][-1]) for _, _, c in runs if len(c["t_s"])), default=eval_start_s + 1)
    ax.set_xlim(eval_start_s, max(t_end, eval_start_s + 1e-3))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(f"position error from the evaluation start ({eval_start_s:g} s), log scale")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2)


def _log_error_panel(ax, runs, eval_start_s, key, ylabel, colors) -> None:
    for k, (label, _, c) in enumerate(runs):
        t = c["t_s"]
        keep = t >= eval_start_s
        if key == "theta":
            e = (c["ref_theta_rad"] - _true(c, "theta") + np.pi) % (2 * np.pi) - np.pi
        else:
            e = c[f"ref_{key}_m"] - _true(c, key)
        ax.plot(t[keep], np.maximum(np.abs(e[keep]), FLOOR), ls=STYLES[k % len(STYLES)],
                color=colors[k], lw=1.0, label=label)
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)


def plot_recordings(paths: list[str | Path], out_dir: str | Path, prefix: str | None = None) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for p in paths:
        meta, cols = load_recording(p)
        runs.append((_label(meta, Path(p)), meta, cols))
    if not runs:
        raise ValueError("plot: no recordings given")
    if prefix is None:
        prefix = runs[0][1].get("scenario", {}).get("name", "run")
    title = prefix
    prefix = safe_name(prefix, "plot prefix")  # a scenario's name, made safe for a file name
    colors = [f"C{k % 10}" for k in range(len(runs))]
    start, onset = _eval_start(runs[0][1]), _onset(runs[0][1])
    written: list[Path] = []

    def save(fig, name: str) -> None:
        path = path_inside(out, f"{prefix}_{name}.png", "plot")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    def style(k: int) -> dict:
        return {"color": colors[k], "ls": STYLES[k % len(STYLES)], "lw": 1.1}

    # trajectories (Fig. 8, 12): overview and a zoom at the fault
    c0 = runs[0][2]
    zoom = onset is not None and float(c0["t_s"][-1]) > onset
    fig, axs = plt.subplots(1, 2 if zoom else 1, figsize=(12 if zoom else 6.5, 6), squeeze=False)
    ax = axs[0][0]
    for k, (label, _, c) in enumerate(runs):
        ax.plot(_true(c, "x"), _true(c, "y"), label=label, **style(k))
    ax.plot(c0["ref_x_m"], c0["ref_y_m"], "k--", lw=1.6, label="reference", zorder=10)
    ax.plot(c0["ref_x_m"][0], c0["ref_y_m"][0], "ks", ms=7, label="reference start", zorder=11)
    for k, (_, _, c) in enumerate(runs):
        ax.plot(_true(c, "x")[0], _true(c, "y")[0], "o", color=colors[k], ms=6, zorder=11)
    if onset is not None:
        i = int(np.searchsorted(c0["t_s"], onset))
        if i < len(c0["t_s"]):
            ax.plot(c0["ref_x_m"][i], c0["ref_y_m"][i], "kX", ms=9, zorder=12,
                    label=f"reference at the fault onset ({onset:g} s)")
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{title}: trajectory tracking (true pose)"); ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    if zoom:  # where each one is at one instant after the fault, around the reference's point
        ax = axs[0][1]
        tc = min(onset + 1.0, float(c0["t_s"][-1]))
        ic = int(np.searchsorted(c0["t_s"], tc))
        ic = min(ic, len(c0["t_s"]) - 1)
        rx, ry = c0["ref_x_m"][ic], c0["ref_y_m"][ic]
        err = 0.0
        for k, (label, _, c) in enumerate(runs):
            j = min(int(np.searchsorted(c["t_s"], tc)), len(c["t_s"]) - 1)
            s = (c["t_s"] >= tc - 0.4) & (c["t_s"] <= tc + 0.4)
            x, y = _true(c, "x"), _true(c, "y")
            e = float(np.hypot(rx - x[j], ry - y[j]))
            err = max(err, e)
            ax.plot(x[s], y[s], **style(k))
            ax.plot(x[j], y[j], "o", color=colors[k], ms=7, label=f"{label}: {e * 1e3:.2f} mm off")
        sel = (c0["t_s"] >= tc - 0.4) & (c0["t_s"] <= tc + 0.4)
        ax.plot(c0["ref_x_m"][sel], c0["ref_y_m"][sel], "k--", lw=1.6, label="reference", zorder=10)
        ax.plot(rx, ry, "kX", ms=10, zorder=12, label=f"reference at {tc:g} s")
        half = max(1.3 * err, 2e-3)
        ax.set_xlim(rx - half, rx + half)
        ax.set_ylim(ry - half, ry + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
        ax.set_title(f"zoom: each robot at t = {tc:g} s ({tc - onset:g} s after the onset),\n"
                     f"±{half * 1e3:.0f} mm around the reference point", fontsize=10)
        ax.grid(True, alpha=0.3); ax.legend(fontsize="small")
    save(fig, "trajectory")

    # errors (Fig. 7, 9), log scales from the evaluation start
    fig, axs = plt.subplots(4, 1, figsize=(9, 11), sharex=True,
                            gridspec_kw={"height_ratios": [1, 1, 1, 1.4]})
    _log_error_panel(axs[0], runs, start, "x", "|x error| [m]", colors)
    _log_error_panel(axs[1], runs, start, "y", "|y error| [m]", colors)
    _log_error_panel(axs[2], runs, start, "theta", "|heading error| [rad]", colors)
    for a in axs[:3]:
        mark_times(a, runs, None, onset, colors)
    axs[0].set_title(f"{title}: tracking errors of the true pose, log scale from the evaluation "
                     f"start ({start:g} s)")
    axs[0].legend(fontsize="x-small", ncol=3)
    position_error_panel(axs[3], runs, start, onset, colors)
    save(fig, "errors")

    # commands (Fig. 6, 10)
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, (label, _, c) in enumerate(runs):
        axs[0].plot(c["t_s"], c["v_ref_mps"], label=label, **style(k))
        axs[1].plot(c["t_s"], c["omega_ref_radps"], label=label, **style(k))
    axs[0].set_ylabel("v command [m/s]"); axs[1].set_ylabel("ω command [rad/s]")
    for a in axs:
        mark_times(a, runs, start, onset, colors)
        a.grid(True, alpha=0.3)
    axs[0].legend(fontsize="x-small", ncol=3); axs[-1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: velocity commands to the inner loop")
    save(fig, "commands")

    # torques, commanded and applied
    fig, axs = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for k, (label, _, c) in enumerate(runs):
        for a, side in zip(axs, ("left", "right")):
            a.plot(c["t_s"], c[f"tau_{side}_nm"], color=colors[k], lw=1.0, label=f"{label} commanded")
            a.plot(c["t_s"], c[f"tau_{side}_applied_nm"], color=colors[k], lw=1.0, ls=":",
                   label=f"{label} applied")
    for a, side in zip(axs, ("left", "right")):
        vals = np.concatenate([c[f"tau_{side}{sfx}_nm"][c["t_s"] >= start] for _, _, c in runs
                               for sfx in ("", "_applied")])
        if vals.size and np.all(np.isfinite(vals)):  # the range from the evaluation start:
            lo, hi = np.percentile(vals, (0.5, 99.5))  # start-up and the onset's spike run off
            pad = 0.15 * max(hi - lo, 1e-3)
            a.set_ylim(lo - pad, hi + pad)
        a.set_ylabel(f"{side} wheel torque [N m]")
        mark_times(a, runs, start, onset, colors)
        a.grid(True, alpha=0.3)
    axs[0].legend(fontsize="x-small", ncol=3); axs[-1].set_xlabel("t [s]")
    axs[0].set_title(f"{title}: wheel torques, commanded (solid) and applied (dotted)\ny: 0.5-99.5 % "
                     f"of the values from the evaluation start ({start:g} s); short spikes run off",
                     fontsize=10)
    save(fig, "torques")

    # fault estimates (Fig. 11) and their error
    with_obs = [(k, r) for k, r in enumerate(runs) if r[1].get("controller", {}).get("observer")
                and (np.any(r[2]["dv_true_mps"] != 0) or np.any(r[2]["domega_true_radps"] != 0))]
    if with_obs:
        fig, axs = plt.subplots(4, 1, figsize=(9, 10), sharex=True,
                                gridspec_kw={"height_ratios": [1.3, 1, 1.3, 1]})
        c = with_obs[0][1][2]
        axs[0].plot(c["t_s"], c["dv_true_mps"], "k-", lw=2.2, alpha=0.35, label="injected Δv")
        axs[2].plot(c["t_s"], c["domega_true_radps"], "k-", lw=2.2, alpha=0.35, label="injected Δω")
        obs_runs = [r for _, r in with_obs]
        for k, (label, _, c) in with_obs:
            axs[0].plot(c["t_s"], c["dv_hat_mps"], label=f"Δv̂, {label}", **style(k))
            axs[2].plot(c["t_s"], c["domega_hat_radps"], label=f"Δω̂, {label}", **style(k))
            keep = c["t_s"] >= start
            axs[1].plot(c["t_s"][keep], np.maximum(np.abs(c["dv_hat_mps"] - c["dv_true_mps"])[keep], FLOOR),
                        label=label, **style(k))
            axs[3].plot(c["t_s"][keep], np.maximum(np.abs(c["domega_hat_radps"] - c["domega_true_radps"])[keep],
                                                   FLOOR), label=label, **style(k))
        axs[0].set_ylabel("Δv [m/s]"); axs[1].set_ylabel("|Δv̂ − Δv| [m/s]")
        axs[2].set_ylabel("Δω [rad/s]"); axs[3].set_ylabel("|Δω̂ − Δω| [rad/s]")
        for a in (axs[1], axs[3]):
            a.set_yscale("log")
        for a in axs:
            mark_times(a, obs_runs, start, onset, [colors[k] for k, _ in with_obs])
            a.grid(True, which="both", alpha=0.3)
        axs[0].legend(fontsize="x-small", ncol=2); axs[2].legend(fontsize="x-small", ncol=2)
        axs[-1].set_xlabel("t [s]")
        axs[0].set_title(f"{title}: fault estimation against the injected fault, and its error "
                         "(log, from the evaluation start)")
        save(fig, "fault_estimates")
    return written
